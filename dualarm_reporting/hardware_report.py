"""``report_hardware.md`` of a hardware run: tracking, the relay's rate statistics, the command
latency.

Written by ``dualarm-run --engine hardware`` from its ``metrics.json`` document, with one figure
per
controller: the histogram of the command latency (state arrival at the bridge -> vector sent) from
the bridge's diagnostics, ``figures/latency_<controller>.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from .markdown import table


def _f(x, scale: float = 1.0, fmt: str = ".3g") -> str:
    return "–" if x is None else format(x * scale, fmt)


def latency_figure(hist: Mapping, dt_s: float, path: Path, title: str) -> Path | None:
    """Bar chart of a bridge latency histogram (ms), with dt marked."""
    if not hist or not sum(hist.get("counts", [])):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = [e * 1e3 for e in hist["edges_s"]]
    counts = hist["counts"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(
        edges[:-1],
        counts,
        width=[b - a for a, b in zip(edges, edges[1:])],
        align="edge",
        color="#3b75af",
    )
    ax.axvline(dt_s * 1e3, color="#c03d3e", lw=1.2, label=f"dt = {dt_s * 1e3:g} ms")
    last = max((i for i, c in enumerate(counts) if c), default=0)
    ax.set_xlim(0, max(edges[min(last + 2, len(edges) - 1)], 2.5 * dt_s * 1e3))
    ax.set_xlabel("command latency: state at the bridge -> vector sent (ms)")
    ax.set_ylabel("vectors")
    ax.set_title(
        title + (f" ({hist['over']} above {edges[-1]:g} ms)" if hist.get("over") else ""),
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_hardware_report(out: Path, doc: Mapping) -> Path:
    out = Path(out)
    lines = [
        f"# Hardware run: {doc['scenario']}, dt {doc['dt']:g} s, t_end {doc['t_end']:g} s",
        "",
    ]
    for c, m in doc["runs"].items():
        r, b = m.get("relay") or {}, m.get("bridge") or {}
        lines += [f"## {c} ({'composed' if m.get('composed') else 'separate processes'})", ""]
        if m.get("max_abs_error_rad"):
            e = m["max_abs_error_rad"]
            lines += table(
                [""] + [f"joint {i + 1}" for i in range(4)],
                [
                    ["max |e| approach (rad)"] + [_f(x) for x in e["approach"]],
                    ["max |e| transport (rad)"] + [_f(x) for x in e["transport"]],
                    ["|e(t_end)| (rad)"] + [_f(x) for x in m["final_abs_error_rad"]],
                    ["max |u| (N m)"] + [_f(x) for x in m["max_abs_torque_Nm"]],
                ],
            )
            lines += [
                "",
                f"States in the bag: {m['rows']} of {m['steps']}; answered by all four "
                "controllers: "
                f"{100 * m['answered_fraction']:.1f} %.",
                "",
            ]
        lines += ["Relay (the robot's rate, measured on its stamps):", ""]
        lines += table(
            (
                "accepted",
                "forwarded",
                "not forwarded",
                "period mean / jitter / max (ms)",
                "outside tolerance",
                "drift (s)",
                "vectors per state",
            ),
            [
                (
                    r.get("accepted"),
                    r.get("published"),
                    r.get("not_forwarded"),
                    f"{_f(r.get('period_mean_s'), 1e3, '.4f')} / "
                    f"{_f(r.get('period_jitter_s'), 1e3, '.4f')} / "
                    f"{_f(r.get('period_max_s'), 1e3, '.3f')}",
                    r.get("periods_outside_tolerance"),
                    _f(r.get("drift_s"), 1, ".4f"),
                    _f(r.get("vectors_per_state"), 1, ".3f"),
                )
            ],
        )
        lines += [
            "",
            "Bridge (command latency: the state's arrival at the bridge -> its vector sent):",
            "",
        ]
        lines += table(
            (
                "vectors",
                "complete / filled",
                "dropped (expired, superseded)",
                "latency p50 / p99 / max (ms)",
                "lag p99 (steps)",
                "watchdog trips",
                "safe commands",
            ),
            [
                (
                    b.get("sent"),
                    f"{b.get('complete')} / {b.get('filled')}",
                    f"{b.get('expired_dropped')}, {b.get('superseded')}",
                    f"{_f(b.get('latency_p50_s'), 1e3, '.3f')} / "
                    f"{_f(b.get('latency_p99_s'), 1e3, '.3f')} / "
                    f"{_f(b.get('latency_max_s'), 1e3, '.3f')}",
                    b.get("lag_p99_steps"),
                    b.get("watchdog_trips"),
                    b.get("safe_sent"),
                )
            ],
        )
        lines.append("")
        ctrl = m.get("controllers") or {}
        if ctrl:
            lines += table(
                (
                    "controller",
                    "answered",
                    "states dropped",
                    "saturated samples",
                    "anti-windup held",
                ),
                [
                    (
                        n,
                        d.get("answered"),
                        d.get("dropped_states"),
                        d.get("saturated_samples"),
                        d.get("windup_held_samples"),
                    )
                    for n, d in ctrl.items()
                ],
            )
            lines.append("")
        fig = latency_figure(
            b.get("latency_histogram") or {},
            doc["dt"],
            out / "figures" / f"latency_{c}.png",
            f"{c}: command latency",
        )
        if fig is not None:
            lines += [f"![command latency, {c}](figures/{fig.name})", ""]
    path = out / "report_hardware.md"
    path.write_text("\n".join(lines) + "\n")
    return path
