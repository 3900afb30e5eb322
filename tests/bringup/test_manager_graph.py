"""The simulation graph with the controller manager in place of the trajectory node and the four
per-joint controllers (``run_ros_graph(controllers="manager")``, ``dualarm-run --controllers
manager``): lockstep runs equal the in-process engine to the last bit, separate and composed, and
the realtime graph runs with it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_bringup.orchestrator import run_ros_graph
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files

from test_ros_graph import assert_series_equal

pytestmark = pytest.mark.ros
FILES = default_param_files("paper_1khz")


def test_lockstep_separate_processes_with_the_manager_equal_the_engine_and_are_recorded(
    tmp_path, ros_domain
):
    """Through the grasp and the slip of the closed chain: plant, disturbance and manager as
    processes; every column and event equals the in-process engine's; the bag holds the per-joint
    topics under their names and the effort vector."""
    ov = node_overrides("closed_chain", "pi_pd", 2.3)
    ref = run_inprocess(Components.from_files(FILES, ov))
    pids: dict = {}
    res = run_ros_graph(
        FILES,
        "closed_chain",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        record=True,
        progress=False,
        controllers="manager",
        on_started=lambda ch: pids.update({n: c.pid for n, c in ch.items()}),
    )
    assert set(pids) == {
        "plant",
        "disturbance",
        "fuzzy_controller_manager",
        "collector",
        "recorder",
    }
    assert res.info["ros"]["controllers"] == "manager"
    assert_series_equal(res.series, ref.series, tol=0.0)
    plain = lambda evs: json.loads(json.dumps(evs, default=lambda o: o.tolist()))  # noqa: E731
    assert plain(res.events) == plain(ref.events) and any(e["kind"] == "slip" for e in ref.events)
    assert res.info["ros"]["bag_lost_messages"] == {}
    assert res.info["ros"]["rejected_messages"] == {}
    from dualarm_recording.bag import bag_counts

    counts = bag_counts(tmp_path / "bag" / "pi_pd")
    n = len(ref.series["t_s"])
    for j in JOINT_NAMES:
        assert counts[f"/fuzzy/{j}/command"] >= n and counts[f"/fuzzy/{j}/terms"] >= n
    assert counts["/reference/joint_states"] >= n and counts["/effort_controller/commands"] >= n


def test_lockstep_composed_with_the_manager_equals_the_engine(tmp_path, ros_domain):
    ov = node_overrides("paper", "pd", 1.0)
    ref = run_inprocess(Components.from_files(FILES, ov))
    pids: dict = {}
    res = run_ros_graph(
        FILES,
        "paper",
        "pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=True,
        record=False,
        progress=False,
        controllers="manager",
        on_started=lambda ch: pids.update({n: c.pid for n, c in ch.items()}),
    )
    assert set(pids) == {"composed"}
    assert_series_equal(res.series, ref.series, tol=0.0)
    assert res.info["saturation"] == ref.info["saturation"]
    assert np.abs(ref.series["u_arm1_joint1"]).max() > 1.0  # not vacuous


def test_realtime_composed_with_the_manager_runs_to_t_end_with_the_watchdog_quiet(
    tmp_path, ros_domain
):
    ov = node_overrides("paper", "pi_pd", 1.0)
    ov.setdefault("plant", {}).update({"real_time_factor": 0.5, "watchdog_periods": 50})
    res = run_ros_graph(
        FILES,
        "paper",
        "pi_pd",
        tmp_path,
        overrides=ov,
        domain_id=ros_domain,
        composed=True,
        timing_mode="realtime",
        record=False,
        progress=False,
        controllers="manager",
    )
    rt = res.info["ros"]["realtime"]
    assert sum(rt["watchdog_trips"].values()) == 0, rt
    u = np.column_stack([res.series[f"u_{j}"] for j in JOINT_NAMES])
    assert np.isfinite(u).mean() > 0.5  # most rows were answered in their period
    e = np.column_stack([res.series[f"e_{j}"] for j in JOINT_NAMES])
    assert np.abs(e[-1]).max() < 3e-2
