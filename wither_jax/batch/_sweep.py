"""Sweep files: a TOML description of many runs, expanded to one row of values per run.

A sweep file looks like::

    method = "lhs"              # "grid", "random" or "lhs" (Latin hypercube)
    samples = 64                # random / lhs: runs per fruit
    seed = 0
    fruit = ["apple", "plum"]   # always a grid axis (outermost)
    mode = "physical"
    days = 30                   # or: steps = 720
    dt = 3600.0
    save_every = 24

    [parameters]
    ks = [10.0, 16.5, 25.0]                               # values (lhs/random: choices)
    temperature = { min = 5.0, max = 25.0, num = 3 }      # grid: num points
    diffusivity = { min = 1e-10, max = 1e-9, log = true } # lhs/random: log-uniform
    loss_multiplier = 1.5                                 # a fixed value

Everything is validated here, before any mesh is loaded or anything computed;
every problem is one `WitherInputError` line naming the key.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np

from .._bounds import MAX_STEPS, steps_to_reach
from .._params import SECONDS_PER_DAY
from .._errors import WitherInputError
from .._toml_files import read_toml
from .._fruits import Fruit, load_fruit
from .._parameter_table import PARAMETERS as TABLE
from .._params import CONTRACTIONS, MODES

METHODS = ("grid", "random", "lhs")
#: Swept parameters, in the order of the grid axes: sweep key -> its row of `wither_jax.PARAMETERS`
#: (defaults and bounds; a sweep's ``loss_multiplier`` is one value over the whole skin).
SWEPT_PARAMETERS = {
    name: TABLE[row]
    for name, row in (("ks", "ks"), ("rate", "rate"), ("diffusivity", "diffusivity"), ("shrinkage", "shrinkage"),
                      ("temperature", "temperature"), ("rh", "rh"), ("loss_multiplier", "loss_multiplier"))
}
_TOP_KEYS = {
    "method", "samples", "seed", "fruit", "fruits_file", "mesh", "scale", "mode", "contraction",
    "days", "steps", "dt", "save_every", "dtype", "vpl", "phi_min", "chunk", "memory_gb", "parameters",
}
_RANGE_KEYS = {"min", "max", "num", "log"}


@dataclasses.dataclass(frozen=True, eq=False)
class Sweep:
    """An expanded, validated sweep: one entry per run in every column.

    Attributes:
        method: ``"grid"``, ``"random"`` or ``"lhs"``.
        fruits: the `Fruit` of each fruit name used.
        fruit: (R,) fruit name of each run (runs are grouped by fruit).
        values: parameter name -> (R,) float64 values; ``shrinkage`` is NaN
            where it takes the fruit's default; ``ks`` likewise.
        swept: names of the parameters that vary.
        mode, contraction: the water-loss law and contraction of every run.
        n_steps, save_every, dt, vpl, phi_min, dtype: shared run settings.
        seed: base seed (run ``i`` of the random mode uses ``seed + i``).
        mesh, scale: optional mesh file (absolute) and coordinate scale.
        fruits_file: optional extra fruits file (absolute).
        chunk, memory_gb: chunking defaults from the file (None: automatic).
        digest: a hash of everything that defines the runs (for resuming).
    """

    method: str
    fruits: dict
    fruit: np.ndarray
    values: dict
    swept: tuple
    mode: str
    contraction: str
    n_steps: int
    save_every: int
    dt: float
    vpl: float
    phi_min: float
    dtype: str
    seed: int
    mesh: str | None
    scale: float | None
    fruits_file: str | None
    chunk: int | None
    memory_gb: float | None
    digest: str

    @property
    def n_runs(self) -> int:
        """Number of runs."""
        return len(self.fruit)

    def run_seed(self, run_id):
        """Seed of the random mode's key for run ``run_id``."""
        return self.seed + np.asarray(run_id)


def _number(where: str, v, *, integer: bool = False, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise WitherInputError(f"{where} must be a number, got {v!r}")
    if integer and not (isinstance(v, int) or float(v).is_integer()):
        raise WitherInputError(f"{where} must be a whole number, got {v!r}")
    if not math.isfinite(v):
        raise WitherInputError(f"{where} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise WitherInputError(f"{where} must be positive, got {v!r}")
    return int(v) if integer else float(v)


def _check_bounds(name: str, values: np.ndarray, phi_min: float) -> None:
    """The table's bounds (checked at the extremes; the values are finite numbers by now)."""
    for v in (values.min(), values.max()):
        why = SWEPT_PARAMETERS[name].problem(v, phi_min)
        if why is not None:
            raise WitherInputError(f"parameters.{name} {why}")


def _setting(table: dict, name: str) -> float:
    """A shared run setting (``dt``, ``vpl``, ``phi_min``) within the table's bounds, its default if absent."""
    return TABLE[name].check(_number(name, table.get(name, TABLE[name].default)))


def _axis(name: str, spec, method: str) -> tuple[str, np.ndarray | tuple]:
    """One parameter's spec as ("fixed", values) / ("list", values) / ("range", (lo, hi, num, log))."""
    where = f"parameters.{name}"
    if isinstance(spec, list):
        if not spec:
            raise WitherInputError(f"{where} is an empty list")
        return "list", np.array([_number(f"{where}[{i}]", v) for i, v in enumerate(spec)])
    if isinstance(spec, dict):
        unknown = set(spec) - _RANGE_KEYS
        if unknown:
            raise WitherInputError(f"{where} has unknown keys {sorted(unknown)}; a range takes {sorted(_RANGE_KEYS)}")
        for k in ("min", "max"):
            if k not in spec:
                raise WitherInputError(f"{where} is missing '{k}'")
        lo, hi = _number(f"{where}.min", spec["min"]), _number(f"{where}.max", spec["max"])
        if hi < lo:
            raise WitherInputError(f"{where} is an empty range (min {lo:g} > max {hi:g})")
        log = spec.get("log", False)
        if not isinstance(log, bool):
            raise WitherInputError(f"{where}.log must be true or false, got {log!r}")
        if log and lo <= 0:
            raise WitherInputError(f"{where}: a log range needs min > 0, got {lo:g}")
        if method == "grid":
            if "num" not in spec:
                raise WitherInputError(f"{where}: a grid range needs 'num' (number of points)")
            num = _number(f"{where}.num", spec["num"], integer=True)
            if num < 1:
                raise WitherInputError(f"{where} is an empty range (num = {num})")
        elif "num" in spec:
            raise WitherInputError(f"{where}.num is for grid sweeps; {method} sweeps draw 'samples' values")
        else:
            num = 0
        return "range", (lo, hi, num, log)
    return "fixed", np.array([_number(where, spec)])


def _range_points(lo, hi, num, log) -> np.ndarray:
    if log:
        return np.geomspace(lo, hi, num)
    return np.linspace(lo, hi, num)


def _unit_samples(method: str, n: int, dims: int, rng: np.random.Generator) -> np.ndarray:
    """(n, dims) points in [0, 1): independent uniforms, or a Latin hypercube."""
    if method == "random":
        return rng.random((n, dims))
    strata = np.stack([rng.permutation(n) for _ in range(dims)], axis=1) if dims else np.zeros((n, 0))
    return (strata + rng.random((n, dims))) / n


def _expand(method: str, axes: dict, samples: int | None, seed: int) -> dict[str, np.ndarray]:
    """Parameter name -> values for one fruit's runs."""
    names = [n for n in SWEPT_PARAMETERS if n in axes]
    if method == "grid":
        points = [axes[n][1] if axes[n][0] != "range" else _range_points(*axes[n][1]) for n in names]
        grid = list(itertools.product(*points)) if names else [()]
        return {n: np.array([g[i] for g in grid], np.float64) for i, n in enumerate(names)}
    varying = [n for n in names if not (axes[n][0] == "fixed" or (axes[n][0] == "list" and len(axes[n][1]) == 1))]
    u = _unit_samples(method, samples, len(varying), np.random.default_rng(seed))
    out = {}
    for n in names:
        kind, spec = axes[n]
        if n not in varying:
            out[n] = np.full(samples, spec[0], np.float64)
            continue
        col = u[:, varying.index(n)]
        if kind == "list":
            out[n] = spec[np.minimum((col * len(spec)).astype(int), len(spec) - 1)]
        else:
            lo, hi, _, log = spec
            out[n] = np.exp(np.log(lo) + col * (np.log(hi) - np.log(lo))) if log else lo + col * (hi - lo)
    return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file.

    Arguments:
        path: the ``.toml`` file (relative ``mesh``/``fruits_file`` paths are
            taken from its folder).

    Returns:
        The expanded `Sweep`.
    """
    path = Path(path)
    table = read_toml(path, "sweep file")
    return parse_sweep(table, base_dir=path.parent)


def parse_sweep(table: dict, base_dir: str | Path = ".") -> Sweep:
    """Validate a sweep given as a dict (the parsed TOML); see `load_sweep`."""
    unknown = set(table) - _TOP_KEYS
    if unknown:
        raise WitherInputError(f"sweep has unknown keys {sorted(unknown)}; known: {', '.join(sorted(_TOP_KEYS))}")
    method = table.get("method", "grid")
    if method not in METHODS:
        raise WitherInputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    mode = table.get("mode", "physical")
    if mode not in MODES:
        raise WitherInputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    contraction = table.get("contraction", "shape")
    if contraction not in CONTRACTIONS:
        raise WitherInputError(f"contraction must be one of {', '.join(CONTRACTIONS)}, got {contraction!r}")
    dtype = table.get("dtype", "float32")
    if dtype not in ("float32", "float64"):
        raise WitherInputError(f"dtype must be 'float32' or 'float64', got {dtype!r}")
    samples = table.get("samples")
    if method == "grid":
        if samples is not None:
            raise WitherInputError("samples is for random/lhs sweeps; a grid's size is the product of its axes")
    else:
        if samples is None:
            raise WitherInputError(f"a {method} sweep needs 'samples' (runs per fruit)")
        samples = _number("samples", samples, integer=True)
        if samples < 1:
            raise WitherInputError(f"samples must be at least 1, got {samples}")
    seed = _number("seed", table.get("seed", 0), integer=True)
    if seed < 0:
        raise WitherInputError(f"seed must not be negative, got {seed}")
    dt = _setting(table, "dt")
    vpl = _setting(table, "vpl")
    phi_min = _setting(table, "phi_min")
    if "days" in table and "steps" in table:
        raise WitherInputError("give either days or steps, not both")
    if "steps" in table:
        n_steps = _number("steps", table["steps"], integer=True, positive=True)
        if n_steps > MAX_STEPS:
            raise WitherInputError(f"steps must be at most {MAX_STEPS} (what a run holds), got {n_steps}")
    else:
        days = _number("days", table.get("days", 30.0), positive=True)
        steps_to_reach(days * SECONDS_PER_DAY, dt, "days")
        n_steps = max(1, round(days * SECONDS_PER_DAY / dt))
    save_every = _number("save_every", table.get("save_every", max(1, n_steps // 30)), integer=True, positive=True)
    chunk = table.get("chunk")
    if chunk is not None:
        chunk = _number("chunk", chunk, integer=True)
        if chunk < 0:
            raise WitherInputError(f"chunk must not be negative (0 = no chunking), got {chunk}")
    memory_gb = table.get("memory_gb")
    if memory_gb is not None:
        memory_gb = _number("memory_gb", memory_gb, positive=True)
    scale = table.get("scale")
    if scale is not None:
        scale = _number("scale", scale, positive=True)
    base_dir = Path(base_dir)
    mesh = fruits_file = None
    if table.get("mesh") is not None:
        mesh = str((base_dir / str(table["mesh"])).resolve())
    if table.get("fruits_file") is not None:
        fruits_file = str((base_dir / str(table["fruits_file"])).resolve())

    names = table.get("fruit", "apple")
    names = [names] if isinstance(names, str) else names
    if not isinstance(names, list) or not names:
        raise WitherInputError("fruit must be a fruit name or a non-empty list of names")
    if any(not isinstance(n, str) for n in names) or len(set(names)) != len(names):
        raise WitherInputError(f"fruit must list distinct fruit names, got {names!r}")
    fruits: dict[str, Fruit] = {n: load_fruit(n, fruits_file) for n in names}

    params = table.get("parameters", {})
    if not isinstance(params, dict):
        raise WitherInputError("[parameters] must be a table")
    unknown = set(params) - set(SWEPT_PARAMETERS)
    if unknown:
        raise WitherInputError(f"[parameters] has unknown keys {sorted(unknown)}; known: {', '.join(SWEPT_PARAMETERS)}")
    if mode == "physical" and "rate" in params:
        raise WitherInputError("parameters.rate is the loss rate of the constant/random modes; physical mode uses ks")
    if mode != "physical" and "ks" in params:
        raise WitherInputError(f"parameters.ks only acts in physical mode; {mode} mode uses rate")
    axes = {n: _axis(n, params[n], method) for n in SWEPT_PARAMETERS if n in params}
    # The count before the values are drawn (a 1e12-point grid must not be built to be refused).
    planned = samples if method != "grid" else math.prod(len(a[1]) if a[0] != "range" else a[1][2] for a in axes.values())
    if planned * len(names) > 10_000_000:
        raise WitherInputError(f"sweep has {planned * len(names)} runs; split it into sweeps of at most 10 million")
    per_fruit = _expand(method, axes, samples, seed)
    r = len(next(iter(per_fruit.values()))) if per_fruit else 1
    n_runs = r * len(names)
    if n_runs > 10_000_000:
        raise WitherInputError(f"sweep has {n_runs} runs; split it into sweeps of at most 10 million")
    values = {}
    for n in SWEPT_PARAMETERS:
        if n in per_fruit:
            values[n] = np.tile(per_fruit[n], len(names))
        else:
            default = SWEPT_PARAMETERS[n].default_for()  # None: the fruit's (ks, shrinkage)
            values[n] = np.full(n_runs, np.nan if default is None else default)
    fruit = np.repeat(np.array(names), r)
    for name, fruit_obj in fruits.items():
        sel = fruit == name
        for n in ("ks", "shrinkage"):
            if np.isnan(values[n][sel]).any():
                values[n][sel] = SWEPT_PARAMETERS[n].default_for(fruit_obj, mode)
    for n in SWEPT_PARAMETERS:
        _check_bounds(n, values[n], phi_min)
    if mode != "physical":
        worst = float(np.max(values["rate"] * values["loss_multiplier"])) * dt
        if worst >= 1.0:
            raise WitherInputError(f"rate*loss_multiplier*dt reaches {worst:g}; it must stay below 1 (use a smaller dt)")
    swept = tuple(n for n in SWEPT_PARAMETERS if np.unique(values[n]).size > 1)
    settings = dict(method=method, mode=mode, contraction=contraction, n_steps=n_steps, save_every=save_every, dt=dt,
                    vpl=vpl, phi_min=phi_min, dtype=dtype, seed=seed, mesh=mesh, scale=scale, fruits_file=fruits_file)
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    digest.update(json.dumps({n: f.__dict__ for n, f in fruits.items()}, sort_keys=True).encode())
    digest.update(fruit.astype("U").tobytes())
    for n in SWEPT_PARAMETERS:
        digest.update(values[n].tobytes())
    return Sweep(fruits=fruits, fruit=fruit, values=values, swept=swept, chunk=chunk, memory_gb=memory_gb,
                 digest=digest.hexdigest()[:16], **settings)
