"""The figures of a sweep's ``summary.md`` (``dualarm_studies.sweep.summary`` computes what they
show): held fraction per axis bin, the distributions of two metrics, a metric against every
axis. matplotlib is imported on first use."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def held_fraction_figure(
    path: Path, bins: Sequence[tuple[str, Sequence[str], Sequence[float], Sequence[int]]]
) -> Path:
    """One bar panel per axis: ``bins`` holds (axis, bin labels, held fraction, runs) per axis;
    each bar is labelled held / runs."""
    plt = _pyplot()
    fig, axs = plt.subplots(1, len(bins), figsize=(3.6 * len(bins), 3.2), squeeze=False)
    for ax, (key, labels, frac, cnt) in zip(axs[0], bins):
        ax.bar(range(len(labels)), frac, color="tab:green")
        for i, (fr, c) in enumerate(zip(frac, cnt)):  # held / runs, readable at 0 % too
            held_n = int(round(fr * c)) if c else 0
            y = 0.85 if c and fr >= 0.9 else 0.02
            ax.text(i, y, f"{held_n}/{c}", ha="center", fontsize=7)
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
        ax.set_ylim(0, 1)
        ax.set_title(key, fontsize=8)
        ax.set_ylabel("held fraction")
    return _save(fig, path, 110)


def distributions_figure(path: Path, panels: Sequence[tuple[str, str, np.ndarray]]) -> Path:
    """One histogram per (metric, unit, finite values); a margin's panel marks 0 N."""
    plt = _pyplot()
    fig, axs = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.2), squeeze=False)
    for ax, (key, unit, v) in zip(axs[0], panels):
        if len(v):
            ax.hist(v, bins=min(40, max(5, len(v) // 5)), color="tab:blue")
        if key == "min_friction_margin_N":
            ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel(f"{key} ({unit})")
        ax.set_ylabel("runs")
    return _save(fig, path, 110)


def scatter_figure(
    path: Path,
    key: str,
    y: np.ndarray,
    columns: Sequence[tuple[str, np.ndarray, Sequence[str] | None]],
    held: np.ndarray,
) -> Path:
    """The metric ``key`` (values ``y``) against every axis: ``columns`` holds (axis, x, bin
    labels or None for a numeric axis); green where the grasp held, red where not."""
    plt = _pyplot()
    fig, axs = plt.subplots(
        1, len(columns), figsize=(3.4 * len(columns), 3.0), squeeze=False, sharey=True
    )
    for ax, (a, x, labels) in zip(axs[0], columns):
        if labels is not None:
            ax.set_xticks(range(len(labels)), labels, fontsize=7)
        ax.scatter(x, y, s=6, c=np.where(held, "tab:green", "tab:red"), alpha=0.7, lw=0)
        ax.set_xlabel(a, fontsize=8)
    axs[0][0].set_ylabel(key, fontsize=8)
    return _save(fig, path, 100)


def _save(fig, path: Path, dpi: int) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
