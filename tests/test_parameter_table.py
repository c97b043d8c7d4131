"""One table of parameters (`wither_jax.PARAMETERS`): the CLI flags, `make_params`, the fit's
`ParameterSpace` and the sweep all take their defaults and bounds from it, and refuse a value
outside them in the same words."""

import dataclasses
import inspect
import math

import fitting
import numpy as np
import pytest

import wither_jax as wj
from wither_jax.batch import SWEPT_PARAMETERS as SWEPT, parse_sweep
from wither_cli import build_parser, main


@pytest.fixture(scope="module")
def apple():
    return wj.load_default_apple()


def _subparser(command):
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices[command]


def test_every_params_leaf_has_a_row():
    leaves = {f.name for f in dataclasses.fields(wj.Params)} - {"mode", "contraction", "volume_iterations"}
    assert set(wj.PARAMETERS) == leaves
    for row in wj.PARAMETERS.values():
        assert row.units and row.help and row.source and row.default_text
        assert set(row.modes) <= set(wj.MODES)


@pytest.mark.parametrize("command", ["simulate", "fit"])
def test_every_flag_default_and_help_comes_from_the_table(command):
    actions = {a.dest: a for a in _subparser(command)._actions}
    rows = [r for r in wj.PARAMETERS.values() if r.flag is not None]
    assert {r.name for r in rows} == {"ks", "rate", "diffusivity", "shrinkage", "temperature", "rh", "vpl", "phi_min", "dt"}
    for row in rows:
        a = actions[row.name]
        assert a.option_strings == [row.flag]
        assert a.type is float and a.default == row.default_for() and a.help == row.flag_help()
        assert row.default_text in a.help and row.bounds_text() in a.help
    assert actions["ks"].default is None and "the fruit's" in actions["ks"].help
    assert actions["shrinkage"].default is None and "1/(1 - phi_min)" in actions["shrinkage"].help


def test_make_params_and_sweep_defaults_are_the_tables(apple):
    model, fruit = apple
    sig = inspect.signature(wj.make_params).parameters
    for name, row in wj.PARAMETERS.items():
        if name in sig and not callable(row.default) and name != "loss_multiplier":  # (F,): None = all the default
            assert sig[name].default == row.default, name
    p = wj.make_params(model, fruit)
    assert float(p.ks) == pytest.approx(fruit.ks) and float(p.shrinkage) == pytest.approx(fruit.ideal_shrinkage)
    assert float(wj.make_params(model, fruit, mode="constant").shrinkage) == 1.0
    sw = parse_sweep({"steps": 2})
    for name, row in SWEPT.items():
        assert float(sw.values[name][0]) == pytest.approx(row.default_for(fruit, sw.mode)), name
    assert (sw.dt, sw.vpl, sw.phi_min) == tuple(wj.PARAMETERS[n].default for n in ("dt", "vpl", "phi_min"))


# name, value, mode, phi_min: each outside its row's bounds.
OUTSIDE = [
    ("rh", 1.5, "physical", 0.1),
    ("rh", -0.1, "physical", 0.1),
    ("temperature", 80.0, "physical", 0.1),
    ("temperature", -20.0, "physical", 0.1),
    ("ks", -1.0, "physical", 0.1),
    ("diffusivity", -1e-9, "physical", 0.1),
    ("rate", -1e-6, "constant", 0.1),
    ("shrinkage", -0.1, "physical", 0.1),
    ("shrinkage", 1.2, "physical", 0.1),
    ("shrinkage", 1.0 / (1.0 - 0.1), "physical", 0.1),  # open bound: V* = 0 at the floor
    ("shrinkage", 2.0, "physical", 0.5),
]


@pytest.mark.parametrize("name, value, mode, phi_min", OUTSIDE, ids=[f"{n}={v:g}" for n, v, *_ in OUTSIDE])
def test_outside_its_bounds_is_refused_the_same_way_everywhere(apple, tmp_path, capsys, name, value, mode, phi_min):
    model, fruit = apple
    row = wj.PARAMETERS[name]
    detail = row.problem(value, phi_min)
    assert detail is not None and detail.startswith("must ")

    with pytest.raises(wj.ParameterError) as e:  # make_params, in argument words
        wj.make_params(model, fruit, mode=mode, phi_min=phi_min, **{name: value})
    assert str(e.value) == f"{name} {detail}" and e.value.subject == (name,)
    assert isinstance(e.value, wj.WitherInputError)

    out = tmp_path / "r"  # the CLI: one line about the flag, exit 2, nothing written
    code = main(["simulate", "--steps", "1", "--quiet", "--out", str(out), "--mode", mode,
                 "--phi-min", str(phi_min), f"{row.flag}={value!r}"])
    assert code == 2
    assert capsys.readouterr().err.strip() == f"error: {row.flag} {detail}"
    assert not out.exists()

    params = wj.make_params(model, fruit, mode=mode, phi_min=phi_min, dtype="float64")  # the fit's starting value
    with pytest.raises(wj.WitherInputError) as e:
        fitting.ParameterSpace.create(name, params, start={name: value})
    assert str(e.value) == f"the starting value of {name} {detail}"

    with pytest.raises(wj.WitherInputError) as e:  # the sweep
        parse_sweep({"mode": mode, "phi_min": phi_min, "steps": 2, "parameters": {name: [value]}})
    assert str(e.value) == f"parameters.{name} {detail}"


def test_run_settings_are_refused_the_same_way(apple, tmp_path, capsys):
    model, fruit = apple
    for name, value in (("dt", 0.0), ("vpl", 1.5), ("phi_min", 1.0)):
        row = wj.PARAMETERS[name]
        detail = row.problem(value)
        with pytest.raises(wj.ParameterError, match=f"^{name} {detail}$"):
            wj.make_params(model, fruit, **{name: value})
        assert main(["simulate", "--steps", "1", "--quiet", "--out", str(tmp_path / "r"), row.flag, str(value)]) == 2
        assert capsys.readouterr().err.strip() == f"error: {row.flag} {detail}"
        with pytest.raises(wj.WitherInputError, match=f"^{name} {detail}$"):
            parse_sweep({name: value, "steps": 2})
    # rate*dt, a limit of two parameters: arguments in the library, flags in the CLI.
    with pytest.raises(wj.ParameterError, match=r"^rate\*dt must be below 1") as e:
        wj.make_params(model, fruit, mode="constant", rate=1.0, dt=2.0)
    assert e.value.subject == ("rate", "dt") and "--" not in str(e.value)
    argv = ["simulate", "--steps", "1", "--quiet", "--out", str(tmp_path / "r"), "--mode", "constant", "--rate", "1", "--dt", "2"]
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == f"error: rate*dt of --rate and --dt {e.value.detail}"


def test_shrinkage_bound_keeps_the_target_volume_positive_at_the_water_floor(apple):
    """beta < 1/(1 - phi_min): V* = V0 (1 - beta (1 - phi_min)) > 0. The fit used to stop at 1.1."""
    model, fruit = apple
    row = wj.PARAMETERS["shrinkage"]
    for phi_min in (0.0, 0.1, 0.5):
        hi = 1.0 / (1.0 - phi_min)
        assert row.bounds(phi_min) == (0.0, hi) and row.upper_open
        below = hi * (1 - 1e-4)
        assert 1 - below * (1 - phi_min) > 0
        assert row.problem(below, phi_min) is None and row.problem(hi, phi_min) is not None
        params = wj.make_params(model, fruit, phi_min=phi_min, shrinkage=below, dtype="float64")  # accepted by all
        space = fitting.ParameterSpace.create("shrinkage", params)
        parse_sweep({"phi_min": phi_min, "steps": 2, "parameters": {"shrinkage": [below]}})
        # The fit's upper bound is the table's, kept just inside: a positive target volume.
        top = float(space.values(space.x_upper)[0])
        assert below <= top < hi and 1 - top * (1 - phi_min) > 0
        assert float(space.values(space.x_lower)[0]) == pytest.approx(0.0, abs=1e-12)
    # 1.105 is a valid shrinkage at phi_min 0.1 (1/(1 - 0.1) = 1.111): the fit starts there now.
    params = wj.make_params(model, fruit, shrinkage=1.105, dtype="float64")
    fitting.ParameterSpace.create("shrinkage", params)


@pytest.mark.parametrize("name", list(fitting.FIT_PARAMETERS))
def test_fit_bounds_are_the_tables(apple, name):
    model, fruit = apple
    spec = fitting.FIT_PARAMETERS[name]
    row = wj.PARAMETERS[spec.leaf]
    assert spec.row is row and row.fittable and spec.log == row.log and spec.modes == row.modes
    assert spec.unit.startswith(row.units) and spec.typical == row.fit_step
    mode = spec.modes[0]
    params = wj.make_params(model, fruit, mode=mode, dtype="float64")
    patches = fitting.make_patches(model, 4) if name == "loss_multiplier" else None
    space = fitting.ParameterSpace.create(name, params, patches=patches)
    start = np.asarray(space.start)
    lo, hi = row.fit_bounds(float(params.phi_min))
    if row.log:
        assert (lo, hi) == row.fit_range and 0 < lo < hi
        np.testing.assert_allclose(np.asarray(space.x_lower), np.log(lo / start), rtol=1e-12)
        np.testing.assert_allclose(np.asarray(space.x_upper), np.log(hi / start), rtol=1e-12)
    else:
        assert row.fit_range is None
        table_lo, table_hi = row.bounds(float(params.phi_min))
        assert lo == table_lo if not row.lower_open else table_lo < lo
        assert hi == table_hi if not row.upper_open else hi < table_hi
        np.testing.assert_allclose(np.asarray(space.values(space.x_lower)), lo, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(space.values(space.x_upper)), hi, rtol=1e-12)
    assert set(fitting.FIT_PARAMETERS[n].leaf for n in fitting.FIT_PARAMETERS) == {n for n, r in wj.PARAMETERS.items() if r.fittable}


def test_table_rows_are_consistent():
    for row in wj.PARAMETERS.values():
        lo, hi = row.bounds(0.1)
        assert lo < hi
        d = row.default_for(wj.load_fruit("apple"), "physical")
        assert row.problem(d, 0.1) is None, row.name
        if row.log:
            assert lo >= 0, row.name
        if row.fittable and row.log:
            assert row.fit_range is not None, row.name
        if not row.fittable:
            assert row.fit_range is None, row.name
    assert math.isinf(wj.PARAMETERS["shrinkage"].bounds()[1])  # without phi_min: no upper bound known
