"""``dualarm-fuzzy-surface``: the control surfaces of the PD and PI parts as JSON and as PNG
(3-D surface with colorbar). The surfaces are computed by
:mod:`dualarm_fuzzy_control.surface` (its docstring: the JSON format); this module draws them
(matplotlib, Agg) and is the command::

    dualarm-fuzzy-surface --out results/surfaces            # both parts, JSON + PNG each
    dualarm-fuzzy-surface --part pi --grid 81 --range 1.5 --json pi.json --png pi.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from dualarm_fuzzy_control.params import ControllerParams
from dualarm_fuzzy_control.surface import PARTS, default_params_files, surface_data, write_json
from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.params import ParamError


def write_png(data: dict, path: str | Path) -> None:
    """Plot a surface document as a 3-D surface with colorbar (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = np.array(data["grid"]["e"])
    de = np.array(data["grid"]["de"])
    S = np.array(data["surface"])
    E, D = np.meshgrid(e, de, indexing="ij")
    part = data["part"]
    sc = ", ".join(f"{k.split('_')[0]} = {v:g}" for k, v in data["scaling"].items())
    out = "u_PD = SFu u_N" if part == "pd" else "Δu_PI = SFΔu Δu_N"
    fig = plt.figure(figsize=(7.5, 6))
    ax = fig.add_subplot(projection="3d")
    h = ax.plot_surface(E, D, S, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("e_N (normalized error)")
    ax.set_ylabel("ė_N (normalized error rate)")
    ax.set_zlabel("u_N" if part == "pd" else "Δu_N")
    ax.set_title(f"{part.upper()} part: {out}\n{sc}; {data['universe']['points']}-point centroid")
    fig.colorbar(h, ax=ax, shrink=0.6, pad=0.1, label="normalized output")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dualarm-fuzzy-surface",
        description="Write the PD/PI fuzzy control surfaces (MATLAB gensurf equivalent).",
    )
    p.add_argument(
        "--part", choices=PARTS, default="pd", help="which part (default pd); ignored with --out"
    )
    p.add_argument("--grid", type=int, default=41, help="grid points per input axis (default 41)")
    p.add_argument(
        "--range",
        type=float,
        default=1.0,
        dest="range_",
        help="grid on [-R, R] in normalized units; R > 1 shows the saturation (default 1)",
    )
    p.add_argument("--json", type=Path, help="write the surface JSON here")
    p.add_argument("--png", type=Path, help="write the surface plot here")
    p.add_argument(
        "--params",
        type=Path,
        action="append",
        help="ROS 2 parameter file (repeatable, later wins; default params/robot.yaml, "
        "params/controllers.yaml)",
    )
    p.add_argument(
        "--node",
        default=CONTROLLER_NODES[0],
        help=f"controller node whose parameters to use (default {CONTROLLER_NODES[0]})",
    )
    p.add_argument("--out", type=Path, help="write both parts: DIR/surface_{pd,pi}.{json,png}")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    if a.out is None and a.json is None and a.png is None:
        parser.error("nothing to write: give --out DIR, --json FILE and/or --png FILE")
    if a.grid < 2:
        parser.error(f"--grid {a.grid}: need at least 2 points")
    if not a.range_ > 0:
        parser.error(f"--range {a.range_}: must be > 0")
    files = a.params or default_params_files()
    try:
        params = ControllerParams.from_files(files, node=a.node)
    except ParamError as exc:
        print(f"dualarm-fuzzy-surface: {exc}", file=sys.stderr)
        return 2
    jobs: list[tuple[str, Path | None, Path | None]] = []
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
        jobs += [
            (part, a.out / f"surface_{part}.json", a.out / f"surface_{part}.png") for part in PARTS
        ]
    if a.json is not None or a.png is not None:
        jobs.append((a.part, a.json, a.png))
    for part, jpath, ppath in jobs:
        data = surface_data(params, part, a.grid, a.range_)
        for path, writer in ((jpath, write_json), (ppath, write_png)):
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                writer(data, path)
                print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
