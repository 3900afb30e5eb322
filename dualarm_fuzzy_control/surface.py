"""The control surfaces of the PD and PI parts (MATLAB ``gensurf`` equivalent): what
``dualarm-fuzzy-surface`` (``dualarm_reporting.surface_figures``, which also draws them) writes.

Evaluates the controller's Mamdani system on a grid of normalized inputs and gives the surface as
a JSON document (format below, for other tools to check); the command writes it and a PNG (3-D
surface with colorbar)::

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

import json
from pathlib import Path

import numpy as np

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


def write_json(data: dict, path: str | Path) -> None:
    """The surface document as JSON."""
    Path(path).write_text(json.dumps(data, indent=1) + "\n")
