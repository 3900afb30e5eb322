"""A run's bag read back into numpy arrays.

    python examples/read_bag.py results/latest/paper/bag/pi_pd        # a bag of dualarm-run
    python examples/read_bag.py --t-end 0.2 --out /tmp/bag --composed  # record one first

``dualarm_recording.read_bag`` gives every message of the rosbag2 (MCAP) bag by topic, and
``dualarm_recording.series_from_bag`` the run's time series rebuilt from them: one numpy array per
column of docs/architecture.md ("Time series"), a row per step. Without a bag argument it first
records one with a short lockstep run through the ROS graph (``dualarm_bringup.run_ros_graph``:
the plant, trajectory, four controllers and disturbance nodes, the collector and the recorder)
into ``OUT``. The arrays go to ``OUT/series_from_bag.npz``; when the run's CSV
(``timeseries_<run>.csv``, two levels above a dualarm-run bag) is there, each column is compared
with it (the lockstep graph's collector wrote it from the same messages: equal to the last bit).
``--scenario`` and ``--params`` must be the bag's run's (dt and the task's timing).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dualarm_bringup import run_ros_graph
from dualarm_engine import RunConfig, node_overrides, read_csv
from dualarm_msgs_util import default_param_files
from dualarm_recording import read_bag, series_from_bag


def record(files, args) -> Path:
    """A short lockstep run of the ROS graph into ``args.out``; its bag directory."""
    res = run_ros_graph(
        files,
        args.plant,
        args.controller,
        args.out,
        overrides=node_overrides(args.plant, args.controller, args.t_end),
        domain_id=args.domain_id,
        composed=args.composed,
        progress=False,
    )
    return Path(res.info["ros"]["bag"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", type=Path, nargs="?", help="a bag directory (default: record one)")
    ap.add_argument("--scenario", default="paper", help="the bag's scenario (default paper)")
    ap.add_argument("--params", type=Path, action="append", default=[], help="its --params files")
    ap.add_argument("--plant", default="paper", help="recording: plant model (default paper)")
    ap.add_argument("--controller", default="pi_pd", help="recording: pi_pd (default) or pd")
    ap.add_argument("--t-end", type=float, default=4.0, help="recording: end time, s (default 4)")
    ap.add_argument("--composed", action="store_true", help="recording: the nodes in one process")
    ap.add_argument("--domain-id", type=int, default=None, help="recording: ROS_DOMAIN_ID")
    ap.add_argument("--out", type=Path, default=Path("results/examples/read_bag"))
    args = ap.parse_args(argv)

    files = default_param_files(args.scenario, args.plant) + list(args.params)
    bag = args.bag or record(files, args)
    # robot and task values of the run: dt (s) matches messages to steps, t_grasp the phases
    cfg = RunConfig.from_files(files, node_overrides(args.plant, args.controller, args.t_end))
    messages, events = read_bag(bag)
    print(f"bag {bag}: " + ", ".join(f"{t} {len(m)}" for t, m in sorted(messages.items())))
    series, events = series_from_bag(bag, cfg.robot, cfg.task)
    n = len(series["t_s"])
    print(f"{n} rows, {len(series)} columns of shape ({n},), t = 0..{series['t_s'][-1]:g} s")
    args.out.mkdir(parents=True, exist_ok=True)
    np.savez(args.out / "series_from_bag.npz", **series)
    print(f"arrays: {args.out / 'series_from_bag.npz'}")
    csv = bag.parent.parent / f"timeseries_{bag.name}.csv"
    if csv.exists():
        ref = read_csv(csv)
        same = [c for c in ref if np.array_equal(ref[c], series[c], equal_nan=True)]
        print(f"equal to {csv.name}: {len(same)} of {len(ref)} columns")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
