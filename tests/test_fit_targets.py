"""Target CSVs, parameter names and spaces, skin patches: fast checks, no rollouts."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import wither_jax as wj

import fitting
from wither_jax import WitherInputError

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False


def _write(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_units_sigma_comments_and_irregular_times(tmp_path):
    t = fitting.load_curve(_write(tmp_path, "# a comment\ntime_h,volume_ml,sigma\n0,200,0.5\n1.5,199,0.5\n30,190,1\n"))
    assert t.quantity == "volume_m3" and t.n == 3
    np.testing.assert_allclose(t.times_s, [0, 5400, 108000])
    np.testing.assert_allclose(t.values, [200e-6, 199e-6, 190e-6])
    np.testing.assert_allclose(t.sigma, [0.5e-6, 0.5e-6, 1e-6])
    t = fitting.load_curve(_write(tmp_path, "TIME_S,mass_kg\n10,0.15\n20,0.149\n"))
    assert t.quantity == "mass_kg" and t.sigma is None and t.times_s[0] == 10
    t = fitting.load_curve(_write(tmp_path, "mass_g,time_days,uncertainty\n150,0,1\n149,2,1\n"))
    np.testing.assert_allclose(t.values, [0.15, 0.149])
    np.testing.assert_allclose(t.sigma, [1e-3, 1e-3])


def test_write_then_read_round_trip(tmp_path):
    t = fitting.curve_target([0, 86400, 3 * 86400], [0.15, 0.149, 0.147], "mass_kg", [1e-3] * 3, value_column="mass_g")
    fitting.curves.write_curve(tmp_path / "r.csv", t, comment="made here")
    back = fitting.load_curve(tmp_path / "r.csv")
    np.testing.assert_allclose(back.values, t.values)
    np.testing.assert_allclose(back.sigma, t.sigma)
    np.testing.assert_allclose(back.times_s, t.times_s)
    assert (tmp_path / "r.csv").read_text().splitlines()[1] == "time_days,mass_g,sigma"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("time_days,mass_g\n0,100\n1,nan\n", "NaN"),
        ("time_days,mass_g\n0,100\n1,inf\n", "NaN or infinite"),
        ("time_days,mass_g,sigma\n0,100,1\n1,99,0\n", "uncertainty"),
        ("time_days,mass_g,volume_ml\n0,1,1\n1,1,1\n", "exactly one value column"),
        ("time_days,time_s,mass_g\n0,0,1\n1,1,1\n", "exactly one time column"),
        ("time_days,mass_g\n0,100\n1,-5\n", "positive"),
        ("time_days,mass_g\n", "no data rows"),
        ("", "empty file"),
        ("time_days,mass_g\n0,100,3\n", "fields"),
        ("time_days,mass_g\n1,100\n0.5,99\n", "strictly increasing"),
    ],
)
def test_bad_curves(tmp_path, text, expected):
    with pytest.raises(WitherInputError, match=expected):
        fitting.load_curve(_write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(WitherInputError, match="not found"):
        fitting.load_curve(tmp_path / "nope.csv")


@pytest.fixture(scope="module")
def model():
    from pathlib import Path

    return wj.load_model(Path(__file__).resolve().parents[1] / "data_synthetic" / "meshes" / "sphere_r35mm_1k.node")


def test_parameter_names():
    assert fitting.parse_parameter_names("ks, diffusivity") == ("ks", "diffusivity")
    assert set(fitting.FIT_PARAMETERS) == {"ks", "rate", "diffusivity", "shrinkage", "temperature", "rh", "loss_multiplier"}
    with pytest.raises(WitherInputError, match="unknown parameter 'D'"):
        fitting.parse_parameter_names("ks,D")
    with pytest.raises(WitherInputError, match="at least one"):
        fitting.parse_parameter_names(" , ")


def test_parameter_space_maps_log_and_linear(model):
    fruit = wj.load_fruit("apple")
    params = wj.make_params(model, fruit, dtype="float64")
    space = fitting.ParameterSpace.create("ks,shrinkage,rh", params)
    assert space.size == 3 and list(space.is_log()) == [True, False, False]
    x = jnp.array([np.log(2.0), 0.5, -1.0])
    p = space.apply(params, x)
    assert float(p.ks) == pytest.approx(2 * fruit.ks)
    assert float(p.shrinkage) == pytest.approx(float(params.shrinkage) + 0.05)
    assert float(p.rh) == pytest.approx(0.5)
    np.testing.assert_allclose(space.to_x(space.values(x)), x, atol=1e-12)
    # Bounds clip: rh cannot leave [0, 1].
    assert float(space.apply(params, jnp.array([0.0, 0.0, 100.0])).rh) == 1.0
    assert space.at_bounds(np.array([0.0, 0.0, 100.0])) == ["rh"]
    with pytest.raises(WitherInputError, match="no effect in physical mode"):
        fitting.ParameterSpace.create("rate", params)
    starts = fitting.solvers.latin_hypercube_starts(space, 8, seed=3)
    lo, hi = space.start_box()
    assert starts.shape == (8, 3) and np.all(starts >= lo) and np.all(starts <= hi)
    # A Latin hypercube puts one start in each of the 8 strata of every axis.
    strata = np.floor((starts - lo) / (hi - lo) * 8).astype(int)
    assert all(sorted(strata[:, j]) == list(range(8)) for j in range(3))


def test_patches_seeded_adjacent_and_smooth(model):
    a = fitting.make_patches(model, 32, seed=1)
    b = fitting.make_patches(model, 32, seed=1)
    assert a.n_patches == 32 and a.face_patch.shape == (model.n_faces,)
    np.testing.assert_array_equal(a.face_patch, b.face_patch)
    assert set(np.asarray(a.face_patch).tolist()) == set(range(32))  # no empty patch
    assert a.adjacency.shape[0] >= 32 and np.all(a.adjacency[:, 0] < a.adjacency[:, 1])
    skin = np.asarray(wj.face_areas(jnp.asarray(model.rest_nodes), jnp.asarray(model.boundary_faces)))
    np.testing.assert_allclose(a.area.sum(), skin.sum(), rtol=1e-9)
    m = jnp.arange(32.0)
    np.testing.assert_array_equal(fitting.parameters.patch_to_faces(a, m), np.asarray(a.face_patch, float))
    assert float(jnp.sum(fitting.parameters.smoothness_residuals(a, jnp.zeros(32) + 0.3, 1.0) ** 2)) == 0.0
    assert float(jnp.sum(fitting.parameters.smoothness_residuals(a, m, 1.0) ** 2)) > 0.0
    with pytest.raises(WitherInputError, match="patches"):
        fitting.make_patches(model, 0)
    params = wj.make_params(model, wj.load_fruit("apple"), dtype="float64")
    space = fitting.ParameterSpace.create("loss_multiplier", params, a)
    p = space.apply(params, jnp.log(m + 1.0))
    np.testing.assert_allclose(p.loss_multiplier, np.asarray(a.face_patch) + 1.0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_column_scales_leave_rounding_sized_columns_alone(dtype):
    """A column far below the largest (an unidentified parameter's, made of rounding) keeps scale
    1; a small but real one is scaled. The floor is sqrt(eps) of the Jacobian's dtype."""
    rng = np.random.default_rng(0)
    big = rng.standard_normal(31) * 10.0
    eps = np.finfo(dtype).eps
    noise = big * 1e-2 * np.sqrt(eps) + 1e-3 * np.sqrt(eps) * rng.standard_normal(31)  # ~1e-2 of the floor
    real = big * 1e2 * np.sqrt(eps)  # 100x the floor
    d = fitting.solvers.column_scales(np.stack([big, noise, real, np.zeros(31)], axis=1).astype(dtype))
    norm = lambda v: np.linalg.norm(v.astype(dtype).astype(np.float64))  # noqa: E731
    np.testing.assert_allclose(d, [norm(big), 1.0, norm(real), 1.0], rtol=1e-6)


def test_fit_csvs_hold_plain_numbers_that_read_back(tmp_path):
    """The fit's CSV writers share one table writer: NumPy float32/64 columns come out as plain
    numbers (not ``np.float32(...)``) that read back to the same float64 values."""
    curve = {"time_s": np.array([0.0, 43200.0, 86400.0], np.float32),
             "volume_m3": np.array([1e-4, 9.9e-5, 9.8e-5], np.float32), "mass_kg": np.array([0.1, 0.099, 0.0981])}
    fitting.curves.write_silhouette_curve(tmp_path / "c.csv", curve)
    text = (tmp_path / "c.csv").read_text()
    assert text.startswith("time_days,volume_m3,mass_kg\n") and "np." not in text
    back = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, np.stack([np.asarray(curve["time_s"], np.float64) / 86400.0,
                                                  np.asarray(curve["volume_m3"], np.float64), curve["mass_kg"]], axis=1))


class _ToySpace(eqx.Module):
    start: jax.Array
    names: tuple = eqx.field(static=True, default=("a", "b"))
    size: int = eqx.field(static=True, default=2)


class _NoisyLine(eqx.Module):
    """Linear least squares plus a rounding-like wobble that the Jacobian does not see."""

    space: _ToySpace
    a: jax.Array
    b: jax.Array
    amp: float = eqx.field(static=True)

    def residuals(self, x, data):
        wobble = self.amp * jnp.sin(1e6 * (x[0] + 2.0 * x[1]) + jnp.arange(self.b.shape[0]))
        return self.a @ x - self.b + jax.lax.stop_gradient(wobble)


@pytest.mark.parametrize("amp", [0.0, 1e-9])
def test_levenberg_marquardt_stops_where_the_loss_is_flat(amp, monkeypatch):
    # Near its minimum a rollout's loss is rounding noise: a trial step that cannot lower it
    # is rejected and shrunk, trial after trial (each a rollout and its Jacobian), until the
    # step is below rtol. The solver stops at the first trial whose predicted and actual
    # reductions are both below rtol of the loss, at the same minimum.
    import optimistix as optx

    from fitting.solvers import _solve

    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((12, 2)), rng.standard_normal(12)
    best = np.linalg.lstsq(a, b, rcond=None)[0]
    objective = _NoisyLine(_ToySpace(jnp.zeros(2)), jnp.asarray(a), jnp.asarray(b), amp)
    kw = dict(method="lm", x0=np.array([3.0, -2.0]), scale_columns=False)
    flat = _solve.solve(objective, None, **kw)
    monkeypatch.setattr(_solve, "_solver", lambda m, rtol, atol, normal: optx.LevenbergMarquardt(rtol=rtol, atol=atol))
    plain = _solve.solve(objective, None, **kw)
    assert flat.converged and plain.converged
    # float64, rtol 1e-7: |x - best| 4e-9 (no wobble) and 2.7e-6 (the wobble's own minimum, as plain LM's)
    assert np.abs(flat.x - best).max() < (1e-8 if amp == 0 else 5e-6)
    assert abs(flat.loss - plain.loss) <= 1e-7 * plain.loss
    if amp:  # measured: 6 against 24 steps
        assert flat.num_steps + 10 <= plain.num_steps, (flat.num_steps, plain.num_steps)
    else:  # no wobble: a step or two fewer, never more
        assert flat.num_steps <= plain.num_steps


@pytest.mark.parametrize("method, normal", [("lm", False), ("lm", True), ("gauss-newton", False),
                                            ("gauss-newton", True), ("bfgs", False)])
def test_every_method_reaches_the_least_squares_minimum(method, normal):
    # Least squares runs the solver's loop alone, calling the objective back from the host;
    # BFGS keeps the gradient inside its program: both reach the linear problem's minimum,
    # least squares by QR or by the normal equations alike.
    from fitting.solvers import _solve

    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((12, 2)), rng.standard_normal(12)
    objective = _NoisyLine(_ToySpace(jnp.zeros(2)), jnp.asarray(a), jnp.asarray(b), 0.0)
    res = _solve.solve(objective, None, method=method, x0=np.array([3.0, -2.0]), scale_columns=False,
                       normal_equations=normal)
    if method != "bfgs":  # the step's solver is the one asked for
        import lineax as lx

        assert isinstance(_solve._solver(method, 1e-7, 1e-7, normal).descent.linear_solver, lx.Normal) == normal
    assert res.converged and res.method == method
    np.testing.assert_allclose(res.x, np.linalg.lstsq(a, b, rcond=None)[0], atol=1e-7)
