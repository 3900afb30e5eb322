"""Where the project's ROS 2 parameter files are, and the files of a run in order. No rclpy.

The files themselves belong to the bringup package (installed to ``share/dualarm_bringup/params``,
as nav2_bringup installs its params); finding them is a path lookup every package may need (the
surface command reads the controllers' file), not an import of the bringup package.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def params_dir() -> Path:
    """The project's ``params/`` directory (``DUALARM_PARAMS_DIR`` overrides).

    The source tree's ``params/`` (checkout, editable install); in a regular (non-editable)
    install, where that does not exist, the copy installed into
    ``<prefix>/share/dualarm_bringup/params``.
    """
    env = os.environ.get("DUALARM_PARAMS_DIR")
    if env:
        return Path(env)
    src = Path(__file__).resolve().parents[1] / "params"
    installed = Path(sys.prefix) / "share" / "dualarm_bringup" / "params"
    return installed if not src.is_dir() and installed.is_dir() else src


#: Parameter files of a run, in the order they are applied (later wins); the scenario comes last.
PARAM_FILE_ORDER = (
    "robot.yaml",
    "trajectory.yaml",
    "controllers.yaml",
    "plant.yaml",
    "disturbances.yaml",
)


#: Per plant model: the grasp that model simulates, and the grip controller's settings for it
#: (``grasps/<model>.yaml``, when there is one), applied after the node files and before the
#: scenario. A plant model without a file runs with the node files' defaults.
GRASP_DIR = "grasps"


def grasp_param_file(plant: str | None) -> Path | None:
    """``params/grasps/<plant>.yaml`` when ``plant`` has one, else None."""
    if plant is None:
        return None
    f = params_dir() / GRASP_DIR / f"{plant}.yaml"
    return f if f.is_file() else None


def default_param_files(scenario: str | Path = "paper", plant: str | None = None) -> list[Path]:
    """The params files of a run: the robot and every node's file, then the grasp file of
    ``plant`` (:func:`grasp_param_file`; none without ``plant``), then
    ``scenarios/<scenario>.yaml`` (or ``scenario`` itself when it is a path to a file)."""
    d = params_dir()
    sc = Path(scenario)
    if sc.suffix not in (".yaml", ".yml"):
        sc = d / "scenarios" / f"{scenario}.yaml"
    grasp = grasp_param_file(plant)
    return [d / f for f in PARAM_FILE_ORDER] + ([grasp] if grasp else []) + [sc]
