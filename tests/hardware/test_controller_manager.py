"""The controller manager's core (``dualarm_hardware.controller_manager``): the whole controller
side as one update, checked against the in-process engine (a second implementation of the same
closed loop: its fused, compiled loop) and against the stamp relay's rules."""

from __future__ import annotations


import math

import numpy as np
import pytest

from dualarm_engine.inprocess import Components, run_inprocess
from dualarm_hardware.controller_manager import (
    ControllerManager,
    ManagerSetup,
    RATE_CHECK_TRIES,
    RateCheck,
    check_robot_rate,
    check_robot_rate_tries,
)
from dualarm_hardware.stamp_relay import Dropped
from dualarm_msgs_util.names import CONTROLLER_NODES, JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files, params_dir
from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.timing import stamp_ns
from dualarm_sim.disturbances import DisturbanceGenerator
from dualarm_sim.plants import make_plant

T_END = 1.0
FILES = default_param_files("paper_1khz", "paper")
HW = FILES + [params_dir() / "hardware.yaml"]


def _manager(files=FILES, **manager) -> ControllerManager:
    ov = {"/**": {"t_end_s": T_END}, "fuzzy_controller_manager": manager}
    return ControllerManager(ManagerSetup.from_files(files, overrides=ov))


def _engine():
    comp = Components.from_files(FILES, {"/**": {"t_end_s": T_END}, "plant": {"model": "paper"}})
    return comp, run_inprocess(comp)


def _closed_loop(mgr: ControllerManager, comp, robot_names=None, wall0_ns=None):
    """The plant and the disturbance of the engine around the manager, one state per step."""
    plant = make_plant(comp.robot, comp.task, comp.plant_params)
    plant.reset()
    dist = DisturbanceGenerator(comp.robot, comp.task, comp.disturbance_params)
    dist.reset()
    names = list(robot_names or JOINT_NAMES)
    idx = [JOINT_NAMES.index(n) if n in JOINT_NAMES else None for n in names]
    us, qs = [], []
    for k in range(comp.task.n_steps + 1):
        s = plant.state
        pos = [math.nan if i is None else s.q[i] for i in idx]
        vel = [math.nan if i is None else s.dq[i] for i in idx]
        ns = stamp_ns(k, comp.task.dt) if wall0_ns is None else wall0_ns + k * 1_000_123
        cmd = mgr.update(ns, names, pos, vel)
        assert not isinstance(cmd, Dropped), cmd
        assert cmd.k == k
        d = dist.step(k, s.q, s.dq)
        qs.append(s.q.copy())
        us.append(np.array(cmd.u))
        if k < comp.task.n_steps:
            plant.step(np.array(cmd.u), d.total)
    return np.array(us), np.array(qs)


def test_grid_stamped_lockstep_loop_equals_the_in_process_engine_bit_for_bit():
    comp, res = _engine()
    mgr = _manager(state_stamps="grid")
    u, q = _closed_loop(mgr, comp)
    u_ref = np.column_stack([res.series[f"u_{j}"] for j in JOINT_NAMES])
    q_ref = np.column_stack([res.series[f"q_{j}"] for j in JOINT_NAMES])
    assert u.shape == u_ref.shape
    assert np.array_equal(u, u_ref)
    assert np.array_equal(q, q_ref)


def test_robot_stamped_states_in_another_order_with_an_extra_joint_give_the_same_commands():
    comp, res = _engine()
    names = list(reversed(JOINT_NAMES))
    names.insert(2, "gripper_joint")  # its values are NaN: never looked at
    mgr = _manager(state_stamps="robot")
    u, _ = _closed_loop(mgr, comp, robot_names=names, wall0_ns=1_700_000_000_000_000_000)
    u_ref = np.column_stack([res.series[f"u_{j}"] for j in JOINT_NAMES])
    assert np.array_equal(u, u_ref)
    assert mgr.done
    assert mgr.relay.stats.periods == comp.task.n_steps


def test_the_vector_follows_command_joints_and_the_reference_is_the_trajectory_cores():
    from dualarm_trajectory.params import TrajectoryParams
    from dualarm_trajectory.reference import TrajectoryGenerator
    from dualarm_msgs_util.robot import RobotParams, TaskParams

    order = ["arm2_joint2", "arm1_joint1", "arm2_joint1", "arm1_joint2"]
    mgr = _manager(state_stamps="grid", command_joints=order)
    q = np.zeros(4)
    cmd = mgr.update(stamp_ns(3, mgr.dt), JOINT_NAMES, q, q)
    assert cmd.data == tuple(cmd.u[JOINT_NAMES.index(j)] for j in order)
    task = TaskParams.from_files(FILES, node="trajectory", overrides={"t_end_s": T_END})
    gen = TrajectoryGenerator(
        RobotParams.from_files(FILES, node="trajectory"),
        task,
        TrajectoryParams.from_files(FILES, node="trajectory"),
    )
    r = gen.sample(3 * task.dt)
    qr, dqr, ff = mgr.reference(3)
    assert qr == tuple(r.q) and dqr == tuple(r.dq) and ff == tuple(r.tau_ff)
    # e = q_ref - q with q = 0: the PD part's input is the reference itself
    assert [t[3] for t in cmd.terms] == list(qr)


@pytest.mark.parametrize("stamps, ns0", [("grid", 0), ("robot", 1_700_000_000_000_000_000)])
def test_a_state_seen_again_is_answered_again_without_stepping_the_controllers(stamps, ns0):
    """The same stamp twice, on the grid or from a robot's clock (the stamp relay's ``repeat``):
    the cached answer, no second step; the next stamp is the next step."""
    mgr = _manager(state_stamps=stamps)
    q = np.full(4, 0.1)
    a = mgr.update(ns0, JOINT_NAMES, q, q)
    u_pi = [c.u_pi for c in mgr.controllers]
    b = mgr.update(ns0, JOINT_NAMES, q, q)
    assert b.repeat and b.data == a.data and b.k == a.k == 0
    assert [c.samples for c in mgr.controllers] == [1] * 4
    assert [c.u_pi for c in mgr.controllers] == u_pi
    assert mgr.stats.repeats == 1 and mgr.stats.rejected == {}
    c = mgr.update(ns0 + 1_000_000, JOINT_NAMES, q, q)
    assert not c.repeat and c.k == 1 and [x.samples for x in mgr.controllers] == [2] * 4


@pytest.mark.parametrize(
    "position, reason",
    [
        ([0.0, math.nan, 0.0, 0.0], "non_finite"),
        ([0.0, 0.0, 0.0], "length"),
    ],
)
def test_malformed_or_non_finite_states_are_rejected_and_counted_never_answered(position, reason):
    mgr = _manager(state_stamps="robot")
    r = mgr.update(1_000_000_000, JOINT_NAMES, position, [0.0] * 4)
    assert isinstance(r, Dropped) and r.reason == reason
    assert mgr.stats.rejected == {reason: 1} and mgr.stats.rejected_in_a_row == 1
    assert mgr.stats.updates == 0 and mgr.relay.next_k == 0
    ok = mgr.update(1_001_000_000, JOINT_NAMES, [0.0] * 4, [0.0] * 4)
    assert ok.k == 0 and mgr.stats.rejected_in_a_row == 0


def test_a_missing_joint_is_rejected_by_name():
    mgr = _manager(state_stamps="robot")
    r = mgr.update(1, ["arm1_joint1", "arm1_joint2", "arm2_joint1", "x"], [0.0] * 4, [0.0] * 4)
    assert isinstance(r, Dropped) and r.reason == "names"


def test_a_non_finite_command_is_never_written_the_safe_command_goes_out_instead():
    mgr = _manager(state_stamps="grid")
    # a command can only be non-finite through the numerics: a NaN feed-forward row
    mgr._ref_rows[0] = (mgr._ref_rows[0][0], mgr._ref_rows[0][1], (math.nan, 0.0, 0.0, 0.0))
    cmd = mgr.update(0, JOINT_NAMES, np.zeros(4), np.zeros(4))
    assert cmd.data == (0.0, 0.0, 0.0, 0.0)
    assert mgr.stats.non_finite_commands == 1


def test_nothing_is_answered_after_t_end():
    mgr = _manager(state_stamps="robot")
    q = np.zeros(4)
    for k in range(mgr.n + 1):
        mgr.update(1_000_000 * k + 5, JOINT_NAMES, q, q)
    assert mgr.done
    r = mgr.update(1_000_000 * (mgr.n + 1) + 5, JOINT_NAMES, q, q)
    assert isinstance(r, Dropped) and r.reason == "after_end"


def test_robot_rate_check_names_both_rates_and_tolerates_jitter_and_a_lost_state():
    dt = 0.001
    rng = np.random.default_rng(1)
    t = np.cumsum(np.full(60, 1_000_000) + rng.integers(-150_000, 150_000, 60))
    t = np.delete(t, 20)  # one state lost
    assert check_robot_rate(list(t), dt, 0.1) is None
    slow = list(np.arange(60) * 2_000_000)
    why = check_robot_rate(slow, dt, 0.1)
    assert "500.0 Hz" in why and "1000.0 Hz" in why
    assert "over 59 periods" in why


def _loop(n: int, period_ns: int, stalls: dict[int, int], burst_ns: int = 100_000) -> list[int]:
    """Stamps of free_running_robot's loop: update k is due at k * period; after a stall
    (``stalls`` {update: ns descheduled}) it runs the updates it is late for ``burst_ns`` apart
    to catch up when at most 5 periods late, and skips them (a new schedule) when later."""
    t, due, now = [], 0, 0
    for k in range(n):
        now = max(now + stalls.get(k, 0), due)
        t.append(now)
        now += burst_ns
        due += period_ns
        if now - due > 5 * period_ns:
            due = now + period_ns
    return t


def test_robot_rate_check_keeps_the_rate_of_a_loop_that_skips_after_stalls():
    """Two 8 ms stalls in 50 periods, each longer than the 5 periods the loop catches up: it
    skips them, and the states' mean period is 1.29 ms. The median period is still 1 ms."""
    t = _loop(51, 1_000_000, {10: 8_000_000, 30: 8_000_000})
    assert (t[-1] - t[0]) / 50 > 1.25e6
    assert check_robot_rate(t, 0.001, 0.02) is None


def test_a_rate_that_reads_wrong_once_is_measured_again_and_one_that_stays_wrong_is_refused():
    """A loop bursting to catch up after 4.5 ms stalls every 8 updates: most single periods are
    the burst's 0.1 ms, so that window reads 10 kHz. check_robot_rate_tries measures again; a
    robot at 2 kHz reads wrong every time and is refused after RATE_CHECK_TRIES windows."""
    dt = 0.001
    bursting = _loop(51, 1_000_000, {k: 4_500_000 for k in range(0, 51, 8)})
    assert "10000.0 Hz" in check_robot_rate(bursting, dt, 0.1)
    clean = _loop(51, 1_000_000, {})
    windows = iter([bursting, clean])
    assert check_robot_rate_tries(lambda: next(windows), dt, 0.1) == RateCheck(None, 2)
    fast = _loop(51, 500_000, {})
    r = check_robot_rate_tries(lambda: fast, dt, 0.1)
    assert r.measurements == RATE_CHECK_TRIES == 3 and not r.no_state
    assert "2000.0 Hz" in r.why and "in each of 3 measurements" in r.why, r.why
    assert check_robot_rate_tries(lambda: None, dt, 0.1) == RateCheck("no robot state", 1, True)


def test_a_bad_value_in_a_controller_section_names_the_file_key_and_value(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"{CONTROLLER_NODES[1]}:\n  ros__parameters:\n    pd_sf_u_N_m: -5.0\n")
    with pytest.raises(ParamError) as e:
        ManagerSetup.from_files(HW + [bad])
    msg = str(e.value)
    assert str(bad) in msg and "pd_sf_u_N_m" in msg and "-5" in msg


def test_a_bad_value_in_the_managers_own_section_names_the_file_key_and_value(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("fuzzy_controller_manager:\n  ros__parameters:\n    state_stamps: sometimes\n")
    with pytest.raises(ParamError) as e:
        ManagerSetup.from_files(HW + [bad])
    assert str(bad) in str(e.value) and "state_stamps" in str(e.value)
    assert "sometimes" in str(e.value)
