"""``DIR/summary.md`` of a sweep, with its PNGs: held fraction overall and per axis bin, the
distributions of the minimum friction margin and of the final error, the worst runs with their
parameters, and each metric against each axis. Reads only DIR/results.csv and DIR/sweep.json."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .results import ResultsStore, columns

#: Metrics plotted against every axis.
SCATTER_METRICS = (
    "min_friction_margin_N",
    "max_final_abs_error_rad",
    "max_transport_error_rad",
    "max_abs_torque_N_m",
    "torque_tv_N_m_per_s",
)
N_BINS = 5
N_WORST = 10


def _numbers(rows, key) -> np.ndarray:
    return np.array([math.nan if r.get(key) is None else float(r[key]) for r in rows], dtype=float)


def axis_bins(values: Sequence[Any], n_bins: int = N_BINS) -> tuple[list[str], np.ndarray]:
    """Bin labels and each value's bin index: one bin per distinct value when there are few,
    else ``n_bins`` equal-width bins."""
    distinct = sorted(set(values), key=lambda v: (isinstance(v, str), v))
    if len(distinct) <= n_bins or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct
    ):
        idx = np.array([distinct.index(v) for v in values])
        return [f"{v:g}" if isinstance(v, float) else str(v) for v in distinct], idx
    x = np.asarray(values, dtype=float)
    edges = np.linspace(x.min(), x.max(), n_bins + 1)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)
    return [
        f"[{edges[i]:.4g}, {edges[i + 1]:.4g}{']' if i == n_bins - 1 else ')'}"
        for i in range(n_bins)
    ], idx


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def build_summary(out: str | Path) -> Path:
    """Write DIR/summary.md and DIR/figures/*.png from DIR/results.csv; returns summary.md."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    meta = json.loads((out / "sweep.json").read_text())
    axes = list(meta["axes"])
    rows = sorted(
        ResultsStore(out / "results.csv", columns(axes), meta.get("axis_kinds")).rows(),
        key=lambda r: r["run_id"],
    )
    ok = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    figdir = out / "figures"
    figdir.mkdir(exist_ok=True)
    lines = [
        f"# Sweep summary: {Path(meta['spec']).name}",
        "",
        f"{meta['plant']} plant, {meta['controller']} controller, "
        f"scenario {Path(meta['scenario']).stem}; "
        f"{len(rows)} of {meta['runs']} runs finished: {len(ok)} ok, {len(failed)} failed. "
        f"Raw table: [results.csv](results.csv); each run's params file: `params/<run_id>.yaml`.",
        "",
    ]
    held = np.array([bool(r["grasp_held"]) for r in ok])
    if len(ok):
        lines += [
            f"**Grasp held in {held.sum()} of {len(ok)} runs ({100.0 * held.mean():.1f} %).** "
            "Held: grasped at t_end with no slip or release event on the way.",
            "",
        ]

    # held fraction per axis bin
    if ok:
        fig, axs = plt.subplots(1, len(axes), figsize=(3.6 * len(axes), 3.2), squeeze=False)
        lines += [
            "## Held fraction per axis bin",
            "",
            "![held fraction](figures/held_fraction.png)",
            "",
        ]
        for ax, key in zip(axs[0], axes):
            labels, idx = axis_bins([r[key] for r in ok])
            frac = [
                held[idx == i].mean() if np.any(idx == i) else np.nan for i in range(len(labels))
            ]
            cnt = [int(np.sum(idx == i)) for i in range(len(labels))]
            ax.bar(range(len(labels)), frac, color="tab:green")
            for i, (fr, c) in enumerate(zip(frac, cnt)):  # held / runs, readable at 0 % too
                held_n = int(round(fr * c)) if c else 0
                y = 0.85 if c and fr >= 0.9 else 0.02
                ax.text(i, y, f"{held_n}/{c}", ha="center", fontsize=7)
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
            ax.set_ylim(0, 1)
            ax.set_title(key, fontsize=8)
            ax.set_ylabel("held fraction")
            lines += [
                f"- `{key}`: "
                + ", ".join(
                    f"{lab}: {f * 100:.0f} % of {c}" if c else f"{lab}: –"
                    for lab, f, c in zip(labels, frac, cnt)
                )
            ]
        lines.append("")
        fig.tight_layout()
        fig.savefig(figdir / "held_fraction.png", dpi=110)
        plt.close(fig)

        # distributions
        fig, axs = plt.subplots(1, 2, figsize=(9, 3.2))
        for ax, key, unit in (
            (axs[0], "min_friction_margin_N", "N"),
            (axs[1], "max_final_abs_error_rad", "rad"),
        ):
            v = _numbers(ok, key)
            v = v[np.isfinite(v)]
            if len(v):
                ax.hist(v, bins=min(40, max(5, len(v) // 5)), color="tab:blue")
            if key == "min_friction_margin_N":
                ax.axvline(0.0, color="k", lw=0.8)
            ax.set_xlabel(f"{key} ({unit})")
            ax.set_ylabel("runs")
            if len(v):
                lines_key = (
                    f"- `{key}`: min {v.min():.4g}, median {np.median(v):.4g}, "
                    f"max {v.max():.4g} {unit}"
                    + (
                        f"; negative (the grasp cannot hold) in {int(np.sum(v < 0))} runs"
                        if key == "min_friction_margin_N"
                        else ""
                    )
                )
                lines.append(lines_key)
        fig.tight_layout()
        fig.savefig(figdir / "distributions.png", dpi=110)
        plt.close(fig)
        lines += ["", "![distributions](figures/distributions.png)", ""]

        # worst runs
        margin = _numbers(ok, "min_friction_margin_N")
        order = np.argsort(np.where(np.isfinite(margin), margin, np.inf))[:N_WORST]
        lines += [
            "## Worst runs (smallest minimum friction margin)",
            "",
            "| run | "
            + " | ".join(f"`{a}`" for a in axes)
            + " | min margin N | max final error rad "
            "| held | first slip s |",
            "| --- " * (len(axes) + 5) + "|",
        ]
        for i in order:
            r = ok[int(i)]
            lines.append(
                f"| {r['run_id']} | "
                + " | ".join(_fmt(r[a]) for a in axes)
                + f" | {_fmt(r['min_friction_margin_N'])} | {_fmt(r['max_final_abs_error_rad'])} "
                f"| {r['grasp_held']} | {_fmt(r['first_slip_t_s'])} |"
            )
        err = _numbers(ok, "max_final_abs_error_rad")
        order = np.argsort(-np.where(np.isfinite(err), err, -np.inf))[:N_WORST]
        lines += [
            "",
            "## Worst runs (largest final error)",
            "",
            "| run | "
            + " | ".join(f"`{a}`" for a in axes)
            + " | max final error rad | min margin N "
            "| held |",
            "| --- " * (len(axes) + 4) + "|",
        ]
        for i in order:
            r = ok[int(i)]
            lines.append(
                f"| {r['run_id']} | "
                + " | ".join(_fmt(r[a]) for a in axes)
                + f" | {_fmt(r['max_final_abs_error_rad'])} | {_fmt(r['min_friction_margin_N'])} "
                f"| {r['grasp_held']} |"
            )
        lines.append("")

        # scatter: each metric against each axis
        lines += ["## Metrics against axes", ""]
        for key in SCATTER_METRICS:
            y = _numbers(ok, key)
            fig, axs = plt.subplots(
                1, len(axes), figsize=(3.4 * len(axes), 3.0), squeeze=False, sharey=True
            )
            for ax, a in zip(axs[0], axes):
                xs = [r[a] for r in ok]
                if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs):
                    x = np.asarray(xs, dtype=float)
                else:
                    labels, x = axis_bins(xs)
                    ax.set_xticks(range(len(labels)), labels, fontsize=7)
                ax.scatter(x, y, s=6, c=np.where(held, "tab:green", "tab:red"), alpha=0.7, lw=0)
                ax.set_xlabel(a, fontsize=8)
            axs[0][0].set_ylabel(key, fontsize=8)
            fig.tight_layout()
            fig.savefig(figdir / f"scatter_{key}.png", dpi=100)
            plt.close(fig)
            lines += [f"![{key}](figures/scatter_{key}.png)", ""]
        lines += ["Green: grasp held; red: not held.", ""]
    if failed:
        lines += ["## Failed runs", "", "| run | status | error |", "| --- | --- | --- |"]
        for r in failed:
            lines.append(
                f"| {r['run_id']} | {r['status']} | {str(r['error']).replace('|', '/')} |"
            )
        lines.append("")
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    return path
