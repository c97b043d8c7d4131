"""Plots of a run's curves (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_curve(table: dict[str, np.ndarray], path: Path, title: str = "") -> None:
    """Four panels over time: volume, water fraction, mass, skin water.

    Arguments:
        table: columns as from `curve_table`.
        path: PNG to write.
        title: figure title.
    """
    # A bare Figure on the Agg canvas: no pyplot state, no backend switch in notebooks.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = table["time_days"]
    fig = Figure(figsize=(9, 6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    panels = [
        ("volume_m3", 1e6, "volume (ml)"),
        ("water_fraction", 100.0, "water left (% of initial)"),
        ("mass_kg", 1e3, "mass (g)"),
        ("skin_water", 100.0, "skin water (% of initial)"),
    ]
    for ax, (col, factor, label) in zip(axes.ravel(), panels):
        ax.plot(t, table[col] * factor, lw=2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (days)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
