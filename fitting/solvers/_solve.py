"""Solving a fit with optimistix: least squares for few parameters, BFGS for fields.

* ``"lm"``: `optimistix.LevenbergMarquardt` with a forward-mode Jacobian
  (``options={"jac": "fwd"}``: one linearisation per step, one tangent per
  parameter -- cheaper than reverse mode through a long rollout when the
  parameters are few), which also stops when neither the undamped
  Gauss-Newton step nor the trial can change the loss by more than ``rtol``
  of it (MINPACK's ``ftol`` test, `_LevenbergMarquardt`);
* ``"gauss-newton"``: `optimistix.GaussNewton`, the same Jacobian;
* ``"bfgs"``: `optimistix.BFGS` on ``0.5 * |r|^2`` with a reverse-mode gradient,
  for many parameters (the loss-multiplier field);
* ``"auto"``: ``bfgs`` when ``loss_multiplier`` is fitted or there are more than 8
  components, else ``lm``.

Every solve runs with ``throw=False``; the result code is reported as it is
(``converged`` is true only for ``RESULTS.successful``). Multi-start draws
starts from a Latin hypercube (`scipy.stats.qmc.LatinHypercube`) over
`ParameterSpace.start_box` and keeps the best successful one.
"""

from __future__ import annotations

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from wither_jax import WitherInputError

SOLVERS = ("auto", "lm", "gauss-newton", "bfgs")


@dataclasses.dataclass
class SolveResult:
    """What a solve reached.

    Attributes:
        x: (p,) the solver's vector at the end (the best start's).
        loss: 0.5 * sum of squared residuals at ``x``.
        converged: whether the solver reported success.
        result: the optimistix result message ("successful" or the reason).
        num_steps: solver steps of the kept start.
        max_steps: the step limit.
        method: the solver used.
        wall_s: wall time of all starts, compilation included.
        starts: per start: {"x0", "x", "loss", "result", "num_steps"}.
        evaluation: the solver's own evaluation at ``x`` where it kept one, else None:
            ``residuals`` and forward-mode ``jac``, with `evaluate`'s extras for an
            objective with ``outputs``.
    """

    x: np.ndarray
    loss: float
    converged: bool
    result: str
    num_steps: int
    max_steps: int
    method: str
    wall_s: float
    starts: list
    evaluation: dict | None = None


def _result_message(code) -> str:
    for name in ("successful", "nonlinear_max_steps_reached", "nonlinear_divergence", "nonfinite"):
        if code == getattr(optx.RESULTS, name):
            return name
    return str(optx.RESULTS[code])


def _scaled_residuals(objective, z, data, d):
    # The solver may run in a wider float than the simulation (optimistix makes
    # some internal scalars in the default float): cast in and out.
    x = (z / d).astype(objective.space.start.dtype)
    return objective.residuals(x, data).astype(z.dtype)


def _residual_fn(z, args):
    objective, data, d = args
    return _scaled_residuals(objective, z, data, d)


def _value_and_jacfwd(objective, x, data):
    # An objective with ``value_and_jacobian(x, data) -> (r, J)`` gives its Jacobian itself (the rest
    # surface's, assembled view by view). Otherwise the residuals are the aux of their own Jacobian:
    # one rollout's primal with the p tangents batched beside it (``lambda z: (f(z), f(z))`` traced
    # the rollout twice; tests/test_rollout_count.py counts them).
    if hasattr(objective, "value_and_jacobian"):
        return objective.value_and_jacobian(x, data)

    def f(z):
        r = objective.residuals(z, data)
        return r, r

    jac, r = jax.jacfwd(f, has_aux=True)(x)
    return r, jac


@eqx.filter_jit
def _jacfwd_program(objective, x, data):
    return _value_and_jacfwd(objective, x, data)


def _evaluation(objective, x, data) -> dict:
    """``residuals`` and forward-mode ``jac`` at ``x`` (with `evaluate`'s extras where the
    objective has ``outputs``), from one compiled program per objective (`residuals_and_jacobian`)."""
    if hasattr(objective, "outputs"):
        return evaluate(objective, x, data, "fwd")
    r, jac = _jacfwd_program(objective, x, data)
    return dict(residuals=r, jac=jac)


def residuals_and_jacobian(objective, x, data):
    """The residuals and their forward-mode Jacobian at ``x``, from one compiled program per objective.

    For an objective with ``outputs`` (`CurveObjective`) that program is `evaluate`'s,
    so that the column scales, every solver step and the report share one compilation
    of the rollout's Jacobian; for others it is a program of the Jacobian alone, the
    solver's (the silhouette fit's report falls back on it).

    Arguments:
        objective: the objective; x: (p,) its vector; data: its data.

    Returns:
        (r, jac): (m,) and (m, p).
    """
    ev = _evaluation(objective, x, data)
    return ev["residuals"], ev["jac"]


class _Evaluations:
    """The objective's evaluations at the last few vectors, by their bytes (`_evaluation`)."""

    def __init__(self, objective, data, size: int = 4):
        self.objective, self.data, self.size, self.store = objective, data, size, {}
        self.dtype = objective.space.start.dtype

    def key(self, x) -> bytes:
        return np.asarray(x, self.dtype).tobytes()

    def __call__(self, x) -> dict:
        k = self.key(x)
        if k not in self.store:
            if len(self.store) >= self.size:
                self.store.pop(next(iter(self.store)))
            self.store[k] = _evaluation(self.objective, jnp.asarray(x, self.dtype), self.data)
        return self.store[k]

    def get(self, x) -> dict | None:
        return self.store.get(self.key(x))


def _host_residuals(evaluations: _Evaluations, d_host: np.ndarray, x_first):
    """The least-squares solver's residual function of ``z = d * x``, evaluated on the host.

    The solver's loop (small linear algebra on (m, p) matrices) is compiled on its own and
    calls the objective's one compiled Jacobian program back through `jax.pure_callback`:
    the rollout's Jacobian is compiled once, for the column scales, the solver and the
    report alike, instead of once more inside the solver's loop (on the 5k apple that was
    ~6 s of a 12 s curve fit); evaluations are kept (`_Evaluations`), so the solver's first
    step reuses the column scales' and the report the solver's last. The custom JVP hands
    the solver the whole Jacobian with the residuals: one rollout with p tangents per step.
    """
    dtype = d_host.dtype
    m, p = evaluations(x_first)["jac"].shape  # the first step's evaluation, kept for it
    shapes = (jax.ShapeDtypeStruct((m,), dtype), jax.ShapeDtypeStruct((m, p), dtype))

    device = jax.config.jax_default_device  # the caller's (usually None: the default backend's)

    def host(z):
        # A callback runs with the CPU as its default device; the compiled program is keyed
        # on that context, so restore the caller's to reuse it (and to run where it would).
        with jax.default_device(device):
            ev = evaluations(np.asarray(z) / d_host)
        return np.asarray(ev["residuals"], dtype), (np.asarray(ev["jac"], np.float64) / d_host[None, :]).astype(dtype)

    @jax.custom_jvp
    def residuals(z):
        return jax.pure_callback(host, shapes, z)[0]

    @residuals.defjvp
    def _residuals_jvp(primals, tangents):
        (z,), (tz,) = primals, tangents
        r, jac = jax.pure_callback(host, shapes, z)
        return r, jac @ tz

    return lambda z, args: residuals(z)


def _scalar_fn(z, args):
    objective, data, d, fscale = args
    r = _residual_fn(z, (objective, data, d))
    return fscale * 0.5 * jnp.sum(r * r)


# BFGS starts from the identity Hessian: its first step is the gradient itself. The
# loss is scaled so that this step is BFGS_FIRST_STEP long (in the solver's units,
# log-multipliers for the loss-multiplier field); unscaled, a small gradient gives a tiny first
# step and the relative-change test stops it where it began.
BFGS_FIRST_STEP = 0.5


@eqx.filter_jit
def _gradient_norm(x0, objective, data, d):
    return jnp.linalg.norm(jax.grad(_scalar_fn)(x0 * d, (objective, data, d, jnp.ones((), x0.dtype))))


def _host_device():
    try:
        return jax.devices("cpu")[0]
    except RuntimeError:  # no CPU backend (JAX_PLATFORMS without cpu): the default device
        return None


def _least_squares_runner(solver, evaluations: _Evaluations, d, max_steps, x_first):
    """``run(x0) -> (x, result, steps, loss)``: the least-squares solve from ``x0``, its program
    compiled once for every start (``x_first``: the first start, for the shapes)."""
    d_host = np.asarray(d)
    fn = _host_residuals(evaluations, d_host, x_first)
    cpu = _host_device()  # the solver's own program runs on the host, beside its callbacks
    program = eqx.filter_jit(lambda z: optx.least_squares(fn, solver, z, options={"jac": "fwd"}, max_steps=max_steps,
                                                          throw=False))

    def run(x0):
        sol = program(jax.device_put(np.asarray(x0) * d_host, cpu))
        # The solver's state holds the residuals at the returned (last accepted) value:
        # its loss without another rollout.
        r = np.asarray(sol.state.f_info.residual, np.float64)
        return np.asarray(sol.value) / d_host, sol.result, sol.stats["num_steps"], 0.5 * float(r @ r)

    return run


@eqx.filter_jit
def _run_minimise(solver, x0, objective, data, d, max_steps):
    g = _gradient_norm(x0, objective, data, d)
    fscale = jnp.where(g > 0, BFGS_FIRST_STEP / jnp.where(g > 0, g, 1.0), 1.0)
    sol = optx.minimise(_scalar_fn, solver, x0 * d, args=(objective, data, d, fscale), max_steps=max_steps, throw=False)
    return sol.value / d, sol.result, sol.stats["num_steps"], None


def column_scales(jac) -> np.ndarray:
    """Column norms of a Jacobian, the solver's coordinate scaling (MINPACK-style).

    LM's damping ``lambda I`` and BFGS's initial Hessian are not scale-aware;
    with ``z = d * x`` every column of the Jacobian in ``z`` has norm ~1. Columns
    that are numerically zero -- below ``sqrt(eps)`` of the largest, eps that of
    the Jacobian's dtype (float32: 3.5e-4, float64: 1.5e-8) -- keep scale 1:
    dividing by a norm made of rounding (an unidentified parameter's) would turn
    a tiny move of ``z`` into an arbitrary one of ``x``.
    """
    jac = np.asarray(jac)
    eps = np.finfo(jac.dtype if np.issubdtype(jac.dtype, np.floating) else np.float64).eps
    norms = np.linalg.norm(jac.astype(np.float64), axis=0)
    big = norms.max() if norms.size and np.isfinite(norms).all() else 0.0
    return np.where((norms > np.sqrt(eps) * big) & np.isfinite(norms) & (norms > 0), norms, 1.0)


@eqx.filter_jit
def _loss(x, objective, data):
    return _scalar_fn(x, (objective, data, jnp.ones_like(x), jnp.ones((), x.dtype)))


def pick_method(method: str, space) -> str:
    """Resolve ``"auto"`` (see the module docstring)."""
    if method not in SOLVERS:
        raise WitherInputError(f"unknown solver {method!r}; choose one of {', '.join(SOLVERS)}")
    if method != "auto":
        return method
    return "bfgs" if ("loss_multiplier" in space.names or space.size > 8) else "lm"


class _FlatState(eqx.Module):
    step_size: jax.Array
    flat: jax.Array


class _FlatAwareTrustRegion(optx.ClassicalTrustRegion):
    """`optimistix.ClassicalTrustRegion` that also flags a flat trial step: one where
    neither the linear model nor the trial can lower the loss by more than ``ftol`` of it.

    Near the minimum of a float32 rollout the loss is rounding noise at ~1e-6 of
    itself: a trial that cannot lower it is rejected, the step shrinks by 4 and is
    tried again, until the step is below ``rtol`` -- each trial a rollout and its
    Jacobian for nothing. The flag ends the solve there instead (MINPACK's
    ``ftol`` criterion); the value is the last accepted one. The model's reduction
    is that of the undamped Gauss-Newton step, ``0.5 |P r|^2`` (P the projection
    onto the Jacobian's range): a damped step's own prediction is small wherever
    the trust region is, e.g. on a plateau far from the minimum.
    """

    ftol: float = 0.0

    def init(self, y, f_info_struct):
        return _FlatState(step_size=jnp.array(1.0), flat=jnp.array(False))

    def step(self, first_step, y, y_eval, f_info, f_eval_info, state):
        step_size, accept, result, inner = super().step(first_step, y, y_eval, f_info, f_eval_info, state)
        loss = f_info.as_min()
        jac, r = f_info.jac.as_matrix(), f_info.residual
        g = jac.T @ r
        predicted = 0.5 * g @ (jnp.linalg.pinv(jac.T @ jac, hermitian=True) @ g)
        actual = loss - f_eval_info.as_min()
        flat = jnp.logical_not(first_step) & (predicted <= self.ftol * loss) & (jnp.abs(actual) <= self.ftol * loss)
        return step_size, accept, result, _FlatState(step_size=inner.step_size, flat=flat)


class _LevenbergMarquardt(optx.LevenbergMarquardt):
    """`optimistix.LevenbergMarquardt` that also stops at a flat trial step
    (`_FlatAwareTrustRegion` with ``ftol = rtol``), reported as successful."""

    def __init__(self, rtol: float, atol: float, **linear_solver):
        super().__init__(rtol=rtol, atol=atol, **linear_solver)
        self.search = _FlatAwareTrustRegion(ftol=rtol)

    def terminate(self, fn, y, args, options, state, tags):
        return state.terminate | state.search_state.flat, state.result


def _solver(method: str, rtol: float, atol: float, normal_equations: bool = False):
    # optimistix's own linear solver (QR for these least squares) unless the normal equations are asked for.
    linear = {"linear_solver": lx.Normal(lx.Cholesky())} if normal_equations else {}
    if method == "lm":
        return _LevenbergMarquardt(rtol=rtol, atol=atol, **linear)
    if method == "gauss-newton":
        return optx.GaussNewton(rtol=rtol, atol=atol, **linear)
    return optx.BFGS(rtol=rtol, atol=atol)


def default_tolerances(dtype) -> tuple[float, float]:
    """(rtol, atol) on the scaled vector and the residuals: 1e-7 in float64, 1e-4 in float32."""
    return (1e-7, 1e-7) if jnp.dtype(dtype) == jnp.float64 else (1e-4, 1e-4)


def latin_hypercube_starts(space, n: int, seed: int = 0, decades: float = 1.0) -> np.ndarray:
    """``n`` starting vectors from a seeded Latin hypercube over ``space.start_box``.

    Arguments:
        space: the `ParameterSpace`.
        n: number of starts.
        seed: the hypercube's seed.
        decades: half-width of the box of the log parameters, in decades.

    Returns:
        (n, p) starting vectors.
    """
    from scipy.stats import qmc

    lo, hi = space.start_box(decades)
    u = qmc.LatinHypercube(d=space.size, seed=seed).random(n)
    return lo + u * (hi - lo)


def solve(objective, data, *, method: str = "auto", x0=None, max_steps: int = 100, rtol: float | None = None,
          atol: float | None = None, multistart: int = 0, seed: int = 0, scale_columns: bool = True,
          normal_equations: bool = False) -> SolveResult:
    """Fit ``objective`` to ``data``.

    Arguments:
        objective: a `CurveObjective` (anything with ``space`` and ``residuals(x, data)``).
        data: its `CurveData`.
        method: ``"auto"``, ``"lm"``, ``"gauss-newton"`` or ``"bfgs"``.
        x0: starting vector (default: zeros, i.e. the run's parameter values).
        max_steps: solver step limit per start.
        rtol, atol: optimistix tolerances (default `default_tolerances`).
        multistart: number of extra starts from a Latin hypercube (0: only ``x0``).
        seed: the hypercube's seed.
        scale_columns: solve in ``z = d * x`` with ``d`` the Jacobian's column
            norms at the start (least squares only; see `column_scales`).
        normal_equations: solve each least-squares step by Cholesky on ``J^T J`` (`lineax.Normal`)
            instead of QR on ``J``: for tall Jacobians, ~3.4x cheaper (190k x 146 on 2 cores: 0.38
            against 1.28 s), at the price of squaring ``J``'s condition number (float64 problems
            whose columns are of comparable size).

    Returns:
        The `SolveResult` (never raises on non-convergence: check ``converged``).
    """
    space = objective.space
    method = pick_method(method, space)
    dtype = jnp.result_type(float)  # the solver's float: float64 where x64 is enabled
    d_rtol, d_atol = default_tolerances(space.start.dtype)
    solver = _solver(method, d_rtol if rtol is None else rtol, d_atol if atol is None else atol, normal_equations)
    if int(max_steps) < 1:
        raise WitherInputError(f"max_steps must be at least 1, got {max_steps}")
    starts = [np.zeros(space.size) if x0 is None else np.asarray(x0, np.float64)]
    if multistart:
        starts += list(latin_hypercube_starts(space, int(multistart), seed))
    t0 = time.perf_counter()
    evaluations = _Evaluations(objective, data)
    if scale_columns and method != "bfgs":
        # One Jacobian at the first start (the same compiled program as the solver's, kept for its first step).
        d = jnp.asarray(column_scales(evaluations(starts[0])["jac"]), dtype)
    else:
        d = jnp.ones(space.size, dtype)
    if method == "bfgs":
        run = lambda x0: _run_minimise(solver, x0, objective, data, d, int(max_steps))  # noqa: E731
    else:
        run = _least_squares_runner(solver, evaluations, d, int(max_steps), starts[0])
    records = []
    for s in starts:
        x, code, steps, loss = run(jnp.asarray(s, dtype))
        loss = float(_loss(x, objective, data) if loss is None else loss)
        records.append({"x0": np.asarray(s), "x": np.asarray(x), "loss": loss if np.isfinite(loss) else float("inf"),
                        "result": _result_message(code), "num_steps": int(steps)})
    wall = time.perf_counter() - t0
    ok = [r for r in records if r["result"] == "successful"]
    best = min(ok or records, key=lambda r: r["loss"])
    return SolveResult(x=best["x"], loss=best["loss"], converged=best["result"] == "successful", result=best["result"],
                       num_steps=best["num_steps"], max_steps=int(max_steps), method=method, wall_s=wall,
                       evaluation=evaluations.get(best["x"]),
                       starts=[{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in records])


def jacobian(objective, x, data, mode: str = "fwd"):
    """The residuals and their Jacobian at ``x`` (``mode``: ``"fwd"`` or ``"rev"``)."""
    out = evaluate(objective, x, data, mode)
    return out["residuals"], out["jac"]


@eqx.filter_jit
def evaluate(objective, x, data, mode):
    """Everything the report needs at ``x``, in one compiled call.

    Arguments:
        objective: the `CurveObjective`.
        x: (p,) solver vector.
        data: the `CurveData`.
        mode: ``"fwd"`` (jacfwd: one tangent per parameter) or ``"rev"`` (one
            reverse pass per residual).

    Returns:
        dict with ``residuals``, ``jac``, ``predicted`` (target times, mesh
        scale), ``scale``, ``row_times`` and ``row_values`` (scaled to the target).
        An objective with ``outputs(x, data)`` (`CurveObjective.outputs`) gives all
        of them from one rollout; otherwise ``predict`` and ``fitted_rows`` run their own.
    """
    if hasattr(objective, "outputs"):
        # One rollout: the extras are by-products of the residuals' primal.
        outputs = lambda z: objective.outputs(z, data)  # noqa: E731
        if mode == "fwd":
            jac, (r, extra) = jax.jacfwd(lambda z: (lambda o: (o[0], o))(outputs(z)), has_aux=True)(x)
        else:
            r, vjp, extra = jax.vjp(outputs, x, has_aux=True)
            jac = jax.vmap(vjp)(jnp.eye(r.shape[0], dtype=r.dtype))[0]
        return dict(residuals=r, jac=jac, **extra)
    if mode == "fwd":
        r, jac = _value_and_jacfwd(objective, x, data)
    else:
        f = lambda z: objective.residuals(z, data)  # noqa: E731
        r, vjp = jax.vjp(f, x)
        jac = jax.vmap(vjp)(jnp.eye(r.shape[0], dtype=r.dtype))[0]
    pred = objective.predict(x, data.times_s)
    t_rows, v_rows = objective.fitted_rows(x, data)
    return dict(residuals=r, jac=jac, predicted=pred, scale=objective.scale(pred, data), row_times=t_rows, row_values=v_rows)
