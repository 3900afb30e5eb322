"""``dualarm-fuzzy-surface``: control surfaces of the PD and PI parts (MATLAB ``gensurf``
equivalent).

Evaluates the controller's Mamdani system on a grid of normalized inputs and writes the surface as
JSON (format below, for other tools to check) and as a PNG (3-D surface with colorbar)::

    dualarm-fuzzy-surface --out results/surfaces            # both parts, JSON + PNG each
    dualarm-fuzzy-surface --part pi --grid 81 --range 1.5 --json pi.json --png pi.png

JSON::

    {"universe": {"min": -1.0, "max": 1.0, "points": N},
     "inputs": [{"name": "e", "terms": [{"label": "NB", "center": c, "sigma": s}, ...]},
                {"name": "de", "terms": [...]}],
     "output": {"name": "u", "terms": [... 7 terms]},
     "rules": {"<e label>": {"<de label>": "<output label>", ...}, ...},
     "operators": {"and": "min", "implication": "min", "aggregation": "max", "defuzzification":
     "centroid"},
     "grid": {"e": [...], "de": [...]},
     "surface": [[...], ...],          # surface[i][j] = u_N at e_N = grid.e[i], de_N = grid.de[j]
     "part": "pd" | "pi",
     "scaling": {...}}                 # the part's scaling factors (physical u = SF_out * u_N)

Grid values are normalized inputs (e_N, de_N); ``--range`` above 1 shows the saturation (inputs are
clipped to [-1, 1]). Both parts use the same rule table and membership functions (the paper's
Fig. 5, Table 1), so their normalized surfaces are identical; they differ in the scaling factors.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.param_files import params_dir

from .fuzzy import INPUT_LABELS, UNIVERSE, FuzzySystem
from .params import ControllerParams

PARTS = ("pd", "pi")


def default_params_files() -> list[Path]:
    """``params/robot.yaml`` and ``params/controllers.yaml`` of the project."""
    d = params_dir()
    return [d / "robot.yaml", d / "controllers.yaml"]


def scaling_of(params: ControllerParams, part: str) -> dict:
    """The part's scaling factors, named as in the paper and in controllers.yaml."""
    if part == "pd":
        return {
            "SF1_1_rad": params.pd_sf_e,
            "SF2_s_rad": params.pd_sf_de,
            "SFu_N_m": params.pd_sf_u,
        }
    if part == "pi":
        return {
            "SF3_1_rad": params.pi_sf_e,
            "SF4_s_rad": params.pi_sf_de,
            "SFdu_N_m": params.pi_sf_du,
        }
    raise ValueError(f"part = {part!r}: expected pd or pi")


def _terms(terms) -> list[dict]:
    return [{"label": t.label, "center": t.center, "sigma": t.sigma} for t in terms]


def surface_data(
    params: ControllerParams, part: str = "pd", grid: int = 41, range_: float = 1.0
) -> dict:
    """The JSON document of one part's surface on a ``grid`` x ``grid`` grid over [-range_,
    range_]^2."""
    if grid < 2:
        raise ValueError(f"grid = {grid}: need at least 2 points")
    if not range_ > 0:
        raise ValueError(f"range = {range_}: must be > 0")
    fs: FuzzySystem = params.fuzzy_system()
    g = np.linspace(-range_, range_, grid)
    surf = fs.evaluate(g[:, None], g[None, :])
    return {
        "universe": {"min": UNIVERSE[0], "max": UNIVERSE[1], "points": fs.universe_points},
        "inputs": [
            {"name": "e", "terms": _terms(fs.input_terms)},
            {"name": "de", "terms": _terms(fs.input_terms)},
        ],
        "output": {"name": "u", "terms": _terms(fs.output_terms)},
        "rules": {
            INPUT_LABELS[i]: {INPUT_LABELS[j]: fs.rules[i][j] for j in range(5)} for i in range(5)
        },
        "operators": {
            "and": "min",
            "implication": "min",
            "aggregation": "max",
            "defuzzification": "centroid",
        },
        "grid": {"e": [float(x) for x in g], "de": [float(x) for x in g]},
        "surface": [[float(v) for v in row] for row in surf],
        "part": part,
        "scaling": scaling_of(params, part),
    }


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


def write_json(data: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(data, indent=1) + "\n")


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
