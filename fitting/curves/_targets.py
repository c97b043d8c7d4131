"""Target curves: a fruit's mass or volume over time, read from CSV and validated.

A target CSV has a header naming one time column and one value column, units
in the name, and optionally a per-point uncertainty column, in the value's unit
(``sigma``) or in its own (``sigma_g``, ``sigma_kg``, ``sigma_ml``, ...)::

    # comments start with '#'
    time_days,mass_g,sigma
    0,152.1,0.3
    2.5,150.9,0.3
    ...

Times may be irregular and sparse; they must be non-negative and strictly
increasing. Values are stored in SI (seconds; kg or m^3).
"""

from __future__ import annotations

import csv
import dataclasses
import os
from pathlib import Path

import numpy as np
from jaxtyping import Float
from wither_jax import WitherInputError, atomic_write

TIME_UNITS = {"time_s": 1.0, "time_min": 60.0, "time_h": 3600.0, "time_days": 86400.0}
VALUE_UNITS = {
    "mass_kg": ("mass_kg", 1.0),
    "mass_g": ("mass_kg", 1e-3),
    "volume_m3": ("volume_m3", 1.0),
    "volume_ml": ("volume_m3", 1e-6),
    "volume_cm3": ("volume_m3", 1e-6),
}
SIGMA_COLUMNS = ("sigma", "uncertainty", "std")
#: Uncertainty columns with their own unit (``sigma_g`` beside ``mass_g`` or ``mass_kg``): name -> (quantity, factor to SI).
SIGMA_UNITS = {f"sigma_{col.split('_', 1)[1]}": unit for col, unit in VALUE_UNITS.items()}
QUANTITIES = ("mass_kg", "volume_m3")


@dataclasses.dataclass(frozen=True)
class CurveTarget:
    """A measured curve, in SI units.

    Attributes:
        times_s: (n,) observation times, s (non-negative, strictly increasing).
        values: (n,) observed mass (kg) or volume (m^3).
        quantity: ``"mass_kg"`` or ``"volume_m3"`` (the `wither_jax.Observables` field).
        sigma: (n,) one-standard-deviation uncertainty per point (same unit), or None.
        source: where it came from (a path or a description).
        value_column: the column name as given (its unit is used to write results back).
    """

    times_s: Float[np.ndarray, " n"]
    values: Float[np.ndarray, " n"]
    quantity: str
    sigma: Float[np.ndarray, " n"] | None = None
    source: str = "<array>"
    value_column: str | None = None

    @property
    def n(self) -> int:
        """Number of points."""
        return int(self.times_s.shape[0])

    @property
    def value_unit(self) -> tuple[str, float]:
        """(column name, factor from SI to that unit) used to write values back."""
        col = self.value_column or self.quantity
        return col, 1.0 / VALUE_UNITS[col][1]


def _fail(source: str, msg: str):
    raise WitherInputError(f"{source}: {msg}")


def curve_target(times_s, values, quantity: str, sigma=None, *, source: str = "<array>", value_column: str | None = None) -> CurveTarget:
    """Build a validated `CurveTarget` from arrays (SI units).

    Arguments:
        times_s: (n,) times, s.
        values: (n,) values in kg (``mass_kg``) or m^3 (``volume_m3``).
        quantity: ``"mass_kg"`` or ``"volume_m3"``.
        sigma: optional (n,) positive uncertainties (same unit as ``values``).
        source: a name for error messages.
        value_column: the unit column to report values in (default ``quantity``).

    Returns:
        The `CurveTarget`.

    Raises:
        WitherInputError: NaN/inf, negative or non-increasing times, fewer than
            two points, non-positive values or uncertainties, mismatched lengths.
    """
    if quantity not in QUANTITIES:
        _fail(source, f"unknown quantity {quantity!r}; choose one of {', '.join(QUANTITIES)}")
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    y = np.asarray(values, dtype=np.float64).reshape(-1)
    if t.shape != y.shape:
        _fail(source, f"times and values differ in length ({t.size} vs {y.size})")
    if t.size < 2:
        _fail(source, f"a curve needs at least two points, got {t.size}")
    for name, a in (("time", t), ("value", y)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            _fail(source, f"{name} is NaN or infinite at row {bad[0] + 1}")
    if np.any(t < 0):
        _fail(source, f"times must be non-negative (row {np.flatnonzero(t < 0)[0] + 1})")
    dec = np.flatnonzero(np.diff(t) <= 0)
    if dec.size:
        _fail(source, f"times must be strictly increasing (rows {dec[0] + 1} and {dec[0] + 2})")
    if np.any(y <= 0):
        _fail(source, f"values must be positive (row {np.flatnonzero(y <= 0)[0] + 1})")
    s = None
    if sigma is not None:
        s = np.asarray(sigma, dtype=np.float64).reshape(-1)
        if s.shape != y.shape:
            _fail(source, f"sigma and values differ in length ({s.size} vs {y.size})")
        bad = np.flatnonzero(~np.isfinite(s) | (s <= 0))
        if bad.size:
            _fail(source, f"uncertainty must be a positive finite number (row {bad[0] + 1})")
    for a in (t, y) + ((s,) if s is not None else ()):
        a.setflags(write=False)
    return CurveTarget(times_s=t, values=y, quantity=quantity, sigma=s, source=source, value_column=value_column)


def load_curve(path: str | os.PathLike) -> CurveTarget:
    """Read a target curve CSV (see the module docstring for the format).

    Arguments:
        path: the CSV file.

    Returns:
        The `CurveTarget` in SI units.

    Raises:
        WitherInputError: a missing file, a missing/unknown/duplicated column, a
            non-numeric or NaN cell, bad times, or a single point.
    """
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise WitherInputError(f"target curve not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise WitherInputError(f"cannot read target curve {path}: {e}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        _fail(src, "empty file (expected a header such as 'time_days,mass_g')")
    rows = list(csv.reader(lines))
    header = [h.strip().lower() for h in rows[0]]
    time_cols = [h for h in header if h in TIME_UNITS]
    value_cols = [h for h in header if h in VALUE_UNITS]
    sigma_cols = [h for h in header if h in SIGMA_COLUMNS or h in SIGMA_UNITS]
    unknown = [h for h in header if h not in TIME_UNITS and h not in VALUE_UNITS and h not in sigma_cols]
    if unknown:
        _fail(src, f"unknown column {unknown[0]!r}; use one of {', '.join(TIME_UNITS)}, one of {', '.join(VALUE_UNITS)}, and optionally "
                   f"{'/'.join(SIGMA_COLUMNS)} (in the value's unit) or one of {', '.join(SIGMA_UNITS)}")
    if len(set(header)) != len(header):
        _fail(src, "a column name appears twice")
    if len(time_cols) != 1:
        _fail(src, f"need exactly one time column ({', '.join(TIME_UNITS)}), found {len(time_cols) or 'none'}")
    if len(value_cols) != 1:
        _fail(src, f"need exactly one value column ({', '.join(VALUE_UNITS)}), found {len(value_cols) or 'none'}")
    if len(sigma_cols) > 1:
        _fail(src, "more than one uncertainty column")
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            _fail(src, f"line {i} has {len(row)} fields, the header has {len(header)}")
        try:
            data.append([float(c) for c in row])
        except ValueError:
            _fail(src, f"line {i} has a non-numeric field: {','.join(row)}")
    if not data:
        _fail(src, "no data rows")
    arr = np.asarray(data, dtype=np.float64)
    for j, name in enumerate(header):
        bad = np.flatnonzero(~np.isfinite(arr[:, j]))
        if bad.size:
            _fail(src, f"{name} is NaN or infinite in data row {bad[0] + 1}")
    tcol, vcol = time_cols[0], value_cols[0]
    quantity, factor = VALUE_UNITS[vcol]
    times = arr[:, header.index(tcol)] * TIME_UNITS[tcol]
    values = arr[:, header.index(vcol)] * factor
    sigma = None
    if sigma_cols:
        scol = sigma_cols[0]
        s_quantity, s_factor = SIGMA_UNITS.get(scol, (quantity, factor))
        if s_quantity != quantity:
            _fail(src, f"{scol} is an uncertainty of {s_quantity.split('_')[0]}, but the values ({vcol}) are {quantity.split('_')[0]}")
        sigma = arr[:, header.index(scol)] * s_factor
    return curve_target(times, values, quantity, sigma, source=src, value_column=vcol)


def write_curve(path: str | os.PathLike, target: CurveTarget, *, time_column: str = "time_days", comment: str | None = None) -> None:
    """Write a `CurveTarget` as CSV, in its own value unit (atomically).

    Arguments:
        path: the CSV file.
        target: the curve.
        time_column: one of `TIME_UNITS` (default ``time_days``).
        comment: optional text written as leading ``#`` lines.
    """
    if time_column not in TIME_UNITS:
        raise WitherInputError(f"unknown time column {time_column!r}")
    col, to_unit = target.value_unit
    path = Path(path)
    lines = [f"# {c}" for c in (comment.splitlines() if comment else [])]
    lines.append(",".join([time_column, col] + (["sigma"] if target.sigma is not None else [])))
    for i in range(target.n):
        fields = [repr(float(target.times_s[i] / TIME_UNITS[time_column])), repr(float(target.values[i] * to_unit))]
        if target.sigma is not None:
            fields.append(repr(float(target.sigma[i] * to_unit)))
        lines.append(",".join(fields))
    atomic_write(path, "\n".join(lines) + "\n")

