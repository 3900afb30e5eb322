"""Copy a run's figures and animations into ``docs/figures/`` for the README (``make figures``).
No rclpy.

    python -m tools.readme_figures RUN_DIR DEST_DIR

RUN_DIR is a ``dualarm-run --plant all`` directory (``paper/figures``, ``closed_chain/figures``,
``mujoco/figures``, ``<plant>/animation.gif``); each PNG lands in DEST_DIR as
``<plant>_<figure>.png``, each animation as ``<plant>_animation.gif``; and
``closed_chain_release_animation.gif``, a closed-chain PI+PD run with ``slip_policy: release``
(the load let go at the slip), and ``<plant>_grip_animation.gif`` and
``<plant>_fig_grip_control.png``, the closed-chain and MuJoCo PI+PD runs with grip-force control
(``--grip on``), run in-process here (the figure against the run's PI+PD run without it).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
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
        gifs = sorted((run_dir / plant).glob("animation.gif"))
        for f in pngs + gifs:
            target = dest / f"{plant}_{f.name}"
            shutil.copyfile(f, target)
            out.append(target)
    return out


def _inprocess(ov: dict, grip: bool):
    from dualarm_engine.inprocess import Components, run_inprocess
    from dualarm_msgs_util.param_files import default_param_files

    plant = ov.get("plant", {}).get("model")  # its grasp file too, as dualarm-run reads it
    comp = Components.from_files(default_param_files("paper", plant), ov, grip=grip)
    return comp, run_inprocess(comp)


def _inprocess_animation(
    dest: Path, name: str, ov: dict, grip: bool, title: str, run=None
) -> Path:
    """``dest/<name>``: the animation of an in-process PI+PD run of the default scenario with
    node overrides ``ov`` (or of ``run``, (components, result), already made)."""
    from dualarm_reporting.animation import write_animation

    comp, res = _inprocess(ov, grip) if run is None else run
    return write_animation(
        res.series,
        res.events,
        comp.robot,
        comp.task,
        Path(dest) / name,
        title=title,
        slip_tolerance_N=comp.plant_params.slip_tolerance_N,
        mp4=False,
    ).gif


def release_animation(dest: str | Path) -> Path:
    """``dest/closed_chain_release_animation.gif``: the closed-chain model, PI+PD, with the plant
    letting the load go at the first slip (``slip_policy: release``), in-process."""
    from dualarm_engine.inprocess import node_overrides

    ov = node_overrides("closed_chain", "pi_pd", None)
    ov.setdefault("plant", {})["slip_policy"] = "release"
    title = "closed_chain plant model, PI+PD fuzzy (pi_pd), slip_policy release"
    return _inprocess_animation(Path(dest), "closed_chain_release_animation.gif", ov, False, title)


def grip_figures(run_dir: str | Path, dest: str | Path, plant: str) -> list[Path]:
    """``dest/<plant>_grip_animation.gif`` and ``dest/<plant>_fig_grip_control.png``: ``plant``,
    PI+PD, with grip-force control, in-process (the default scenario, as the rest of the README's
    figures), the figure against the run without it (``RUN_DIR/<plant>/timeseries_pi_pd.csv``)."""
    from dualarm_engine.inprocess import node_overrides
    from dualarm_reporting.grip_figures import save_grip_figure
    from dualarm_engine.timeseries import read_csv

    ov = node_overrides(plant, "pi_pd", None, grip=True)
    comp, res = _inprocess(ov, True)
    title = f"{plant} plant model, PI+PD fuzzy with grip-force control (pi_pd_grip)"
    gif = _inprocess_animation(
        Path(dest), f"{plant}_grip_animation.gif", ov, True, title, (comp, res)
    )
    off = Path(run_dir) / plant / "timeseries_pi_pd.csv"
    if not off.exists():
        raise FileNotFoundError(f"{off}: no PI+PD run (run dualarm-run --plant all first)")
    runs = {"pi_pd": read_csv(off), "pi_pd_grip": res.series}
    with tempfile.TemporaryDirectory() as tmp:
        png = save_grip_figure(runs, tmp, comp.robot, comp.task, comp.grip_params.safety_factor)
        target = Path(dest) / f"{plant}_{next(iter(png.values())).name}"
        shutil.copyfile(next(iter(png.values())), target)
    return [gif, target]


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        files = copy_figures(*argv) + [release_animation(argv[1])]
        for p in ("closed_chain", "mujoco"):
            files += grip_figures(argv[0], argv[1], p)
    except FileNotFoundError as exc:
        print(f"readme_figures: error: {exc}", file=sys.stderr)
        return 1
    print(f"{len(files)} figures in {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
