"""Copy a run's figures into ``docs/figures/`` for the README (``make figures``). No rclpy.

    python -m tools.readme_figures RUN_DIR DEST_DIR

RUN_DIR is a ``dualarm-run --plant all`` directory (``paper/figures``, ``closed_chain/figures``,
``mujoco/figures``); each PNG lands in DEST_DIR as ``<plant>_<figure>.png``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from dualarm_msgs_util.names import PLANT_MODELS


def copy_figures(run_dir: str | Path, dest: str | Path) -> list[Path]:
    """Copy every ``RUN_DIR/<plant>/figures/*.png``; FileNotFoundError if a plant has none."""
    run_dir, dest = Path(run_dir), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for plant in PLANT_MODELS:
        pngs = sorted((run_dir / plant / "figures").glob("*.png"))
        if not pngs:
            raise FileNotFoundError(
                f"{run_dir / plant / 'figures'}: no figures (run dualarm-run --plant all first)"
            )
        for png in pngs:
            target = dest / f"{plant}_{png.name}"
            shutil.copyfile(png, target)
            out.append(target)
    return out


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        files = copy_figures(*argv)
    except FileNotFoundError as exc:
        print(f"readme_figures: error: {exc}", file=sys.stderr)
        return 1
    print(f"{len(files)} figures in {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
