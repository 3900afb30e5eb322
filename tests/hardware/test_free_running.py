"""The free-running stand-in robot's core (``dualarm_hardware.free_running``): a controller
manager's update loop -- it holds the last vector, stands still until the first one, and records
fresh commands and their age -- and the one-update-delay ideal the bench measures against."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm_engine.inprocess import Components, node_overrides, run_inprocess
from dualarm_hardware.free_running import (
    FreeRunningRobot,
    command_ages,
    one_update_delay_run,
    summarize,
)
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.param_files import default_param_files
from dualarm_sim.plants import make_plant

T_END = 0.2


def _components() -> Components:
    ov = node_overrides("paper", "pi_pd", T_END)
    ov["disturbance"] = {"noise_enabled": False, "elastic_enabled": False}
    return Components.from_files(default_param_files("paper"), ov)


def test_the_robot_holds_the_last_vector_and_stands_still_until_the_first():
    comp = _components()
    plant = make_plant(comp.robot, comp.task, comp.plant_params)
    s0 = plant.reset()
    robot = FreeRunningRobot(plant)
    for i in range(3):  # no command yet: brakes on, the state does not move (gravity acts)
        robot.update(0.001 * i, i)
    assert np.array_equal(plant.state.q, s0.q) and robot.log.fresh == [False] * 3
    robot.on_vector([1.0, 2.0, 3.0, 4.0])
    robot.on_vector([5.0, 6.0, 7.0, 8.0])  # two in one period: the last one wins
    robot.update(0.003, 3)
    robot.update(0.004, 4)  # nothing new: the same vector again, not fresh
    robot.on_vector([0.0, 0.0, 0.0, 0.0])
    robot.update(0.005, 5)
    L = robot.log
    assert L.fresh == [False, False, False, True, False, True]
    assert L.vector == [-1, -1, -1, 1, 1, 2]
    assert [a.tolist() for a in L.applied[3:]] == [[5.0, 6.0, 7.0, 8.0]] * 2 + [[0.0] * 4]
    assert L.engaged == [False, False, False, True, True, True]
    assert not np.array_equal(plant.state.q, s0.q)  # released by the first vector
    # ages: vector 1 answered step 1 and vector 2 step 3; step 0 is robot update 0
    ages = command_ages(np.array([0, 1, 3]), np.array(L.vector), i0=0)
    assert np.isnan(ages[:3]).all() and ages[3:].tolist() == [2.0, 3.0, 2.0]


def test_without_delay_the_ideal_is_the_lockstep_engine_and_with_one_it_is_not():
    comp = _components()
    lock = run_inprocess(comp).series
    q_lock = np.column_stack([lock[f"q_{j}"] for j in JOINT_NAMES])
    args = (comp.robot, comp.task, comp.plant_params, comp.trajectory_params)
    d0 = one_update_delay_run(*args, comp.controller_params, delay=0)
    assert np.array_equal(d0["q"], q_lock)  # the engine's loop, bit for bit
    d1 = one_update_delay_run(*args, comp.controller_params, delay=1)
    assert np.array_equal(d1["q"][1], d1["q"][0])  # brakes over the first period
    assert np.array_equal(d1["u"][0], np.zeros(4)) and np.array_equal(d1["u"][1], d0["u"][0])
    e0 = np.abs(d0["q_ref"] - d0["q"]).max()
    e1 = np.abs(d1["q_ref"] - d1["q"]).max()
    assert e1 > e0  # one update of delay costs tracking


def test_summary_counts_the_window_from_the_first_answered_update():
    n, i0 = 10, 2
    fresh = [False] * 4 + [True] * 9
    ages = [math.nan] * 4 + [1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 3.0, 1.0, 1.0]
    q = np.zeros((13, 4))
    q_ref = np.full((11, 4), 0.5)
    q_ref[3] = 2.0  # an error at step 3 (update 5)
    s = summarize(fresh, ages, q, q_ref, i0, n, 0.001, (0.0, 1.0))
    # from the update after the first one with an answer (update 4 -> 5) to step n (update 12)
    assert s["updates"] == 8 and s["fresh_fraction"] == 1.0
    assert s["age_max"] == 3.0 and s["age_p50"] == 1.0
    assert s["max_abs_error_rad"] == pytest.approx([2.0] * 4)
