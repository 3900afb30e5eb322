"""Core of the free-running robot stand-in (no rclpy): a ros2_control robot on the wall clock.

A real controller manager does not wait for our answer. Every period (1 / ``update_rate``) it
reads the hardware state, runs ``joint_state_broadcaster`` (publishes the state, stamped with the
wall clock) and the ``effort_controller`` (takes the *last* command vector it received, or keeps
the
one before when none came), and writes that torque to the hardware, where it acts for one period.
:class:`FreeRunningRobot` is that loop with the project's plant (no disturbance) as the hardware:

* update i: the state s_i is published; the command applied over [t_i, t_i+1] is the newest vector
  received before update i (so at best the answer to s_(i-1): one update of delay);
* before the first vector the robot stands still (brakes on: the state is held, as a robot whose
  effort controller has never been commanded); the first vector releases it;
* per update it records whether a *fresh* vector arrived since the previous update, the vector
  applied, and (given the step each vector answers) the applied command's *age* in updates:
  i - (update index of the state it answers). Age 1 is the best a free-running robot can get.

:func:`one_update_delay_run` is the ideal of that loop: the same plant, trajectory and controllers
in one process, each update applying exactly the answer to the previous state (age 1 always).

Angles rad, velocities rad/s, torques N m, times s, stamps ns.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

import numpy as np

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.timing import step_time


@dataclass
class UpdateLog:
    """Per update i: wall time (s, monotonic), published stamp (ns), q, dq (rad, rad/s, our order),
    fresh (a new vector since update i-1), applied vector (N m, our order), index of the vector
    applied (-1 = none yet), engaged (the robot moves)."""

    t_wall: list = field(default_factory=list)
    stamp_ns: list = field(default_factory=list)
    q: list = field(default_factory=list)
    dq: list = field(default_factory=list)
    fresh: list = field(default_factory=list)
    applied: list = field(default_factory=list)
    vector: list = field(default_factory=list)
    engaged: list = field(default_factory=list)


class FreeRunningRobot:
    """The update loop of a ros2_control robot around a plant (see module doc).

    plant: a ``dualarm_sim.plant.Plant``, reset by the caller. ``on_vector`` is called with each
    received command vector (our joint order); :meth:`update` runs one period.
    """

    def __init__(self, plant):
        self.plant = plant
        self.log = UpdateLog()
        self.vectors_received = 0
        self._held = np.zeros(len(JOINT_NAMES))
        self._held_index = -1
        self._new = False
        self.engaged = False
        self._zero = np.zeros(len(JOINT_NAMES))

    def on_vector(self, data) -> None:
        """A command vector (N m, our joint order) arrived: it is held until the next one."""
        self._held = np.asarray(data, dtype=float)
        self._held_index = self.vectors_received
        self.vectors_received += 1
        self._new = True

    def state_now(self):
        return self.plant.state

    def update(self, t_wall: float, stamp_ns: int) -> np.ndarray:
        """One period: log the state just published, apply the held vector for one period."""
        s = self.plant.state
        L = self.log
        L.t_wall.append(t_wall)
        L.stamp_ns.append(stamp_ns)
        L.q.append(s.q.copy())
        L.dq.append(s.dq.copy())
        L.fresh.append(self._new)
        L.vector.append(self._held_index)
        self._new = False
        if self._held_index >= 0:
            self.engaged = True
        L.engaged.append(self.engaged)
        L.applied.append(self._held.copy())
        if self.engaged:
            self.plant.step(self._held, self._zero)
        return self._held


def command_ages(vector_step: np.ndarray, update_vector: np.ndarray, i0: int) -> np.ndarray:
    """Age (updates) of the applied command at each update: i - (i0 + k) where k is the step the
    applied vector answers (``vector_step[update_vector[i]]``); NaN where none is applied or its
    step is unknown."""
    out = np.full(len(update_vector), np.nan)
    for i, v in enumerate(update_vector):
        if v >= 0 and v < len(vector_step) and vector_step[v] >= 0:
            out[i] = i - (i0 + vector_step[v])
    return out


def summarize(
    fresh, ages, q, q_ref, i0: int, n_steps: int, dt: float, window_s: tuple[float, float]
) -> dict:
    """Fresh fraction, age percentiles (updates) and max |e| (rad, per joint) over the updates of
    steps k in window_s (k = i - i0)."""
    fresh = np.asarray(fresh, dtype=bool)
    ages = np.asarray(ages, dtype=float)
    q = np.asarray(q)
    k0 = int(round(window_s[0] / dt))
    k1 = min(int(round(window_s[1] / dt)), n_steps)
    # from the first update whose applied command answers a state of the task (start-up excluded)
    first = next((i for i in range(i0, len(ages)) if math.isfinite(ages[i])), None)
    lo = max(i0 + k0, first if first is not None else i0 + k0) + 1
    hi = min(i0 + k1, len(fresh) - 1)
    sel = slice(lo, hi + 1)
    a = ages[sel]
    a = a[np.isfinite(a)]
    f = fresh[sel]
    kk = np.arange(lo, hi + 1) - i0
    e = (
        np.abs(np.asarray(q_ref)[kk] - q[lo : hi + 1])
        if hi >= lo
        else np.zeros((0, len(JOINT_NAMES)))
    )
    pct = lambda p: float(np.percentile(a, p)) if a.size else None
    return {
        "updates": int(max(hi - lo + 1, 0)),
        "fresh_fraction": float(f.mean()) if f.size else None,
        "age_p50": pct(50),
        "age_p99": pct(99),
        "age_max": float(a.max()) if a.size else None,
        "age_mean": float(a.mean()) if a.size else None,
        "max_abs_error_rad": e.max(axis=0).tolist() if e.size else None,
        "window_s": [step_time(lo - i0, dt), step_time(hi - i0, dt)],
    }


class DelayedUpdate(NamedTuple):
    """Update i of :func:`delayed_loop`, before the plant integrates it."""

    i: int
    t: float  # s, t_i = i dt
    state: Any  # PlantState s_i (its clock at t_i, also while the brakes hold it)
    ref: Any  # the reference r_i
    dist: Any  # the disturbance d_i (None without a disturbance generator)
    answer: list  # the controllers' outputs (ControlOutput) for s_i
    #: the outputs applied over [t_i, t_i+1]: the answer to s_(i - delay); None while the brakes
    #: hold the robot (no answer yet)
    applied: list | None
    u: np.ndarray  # (4,) N m, the applied torques (0 while braked)


def delayed_loop(
    trajectory, plant, controllers, delay: int, n: int, disturbance=None, events=None
):
    """The core loop of a robot that applies each command ``delay`` updates late.

    Update i reads s_i and r_i, the controllers answer s_i, and the plant integrates [t_i, t_i+1]
    with the answer to s_(i - delay) plus the disturbance d_i (which acts on the robot at once).
    Before the first answer the brakes hold the state while the robot's clock goes on, as the
    stand-in stands still before its first vector. ``delay`` 0 is the in-process engine's
    lockstep loop, call for call (docs/architecture.md, "One control step"). The cores
    (``trajectory``, ``plant``, the four ``controllers``, the ``disturbance`` generator or None)
    are built and reset by the caller. Yields :class:`DelayedUpdate` i = 0..n, each before the
    plant integrates it (the caller evaluates ``plant.interaction`` as it needs), then steps the
    plant (i < n), adding its events to ``events`` (a list, or None)."""
    delay = int(delay)
    if delay < 0:
        raise ValueError(f"delay = {delay!r}: expected an integer >= 0")
    zero = np.zeros(4)
    dt = plant.dt
    pending: deque = deque()  # the answers not applied yet, oldest first
    for i in range(n + 1):
        t = step_time(i, dt)
        s = plant.state
        r = trajectory.sample(t)
        d = None if disturbance is None else disturbance.step(i, s.q, s.dq)
        out = [
            c.step(r.q[j] - s.q[j], r.dq[j] - s.dq[j], r.tau_ff[j])
            for j, c in enumerate(controllers)
        ]
        pending.append(out)
        applied = pending.popleft() if len(pending) > delay else None
        u = zero if applied is None else np.array([o.u for o in applied])
        yield DelayedUpdate(i, t, s, r, d, out, applied, u)
        if i == n:
            break
        if applied is None:  # brakes: the state is held, the clock goes on
            plant.set_state(replace(s, k=i + 1, t=step_time(i + 1, dt)))
        else:
            stepped = plant.step(u, zero if d is None else d.total)
            if events is not None:
                events.extend(stepped)


def one_update_delay_run(
    robot,
    task,
    plant_params,
    trajectory_params,
    controller_params,
    delay: int = 1,
    t_end: float | None = None,
) -> dict:
    """The ideal free-running loop in one process (:func:`delayed_loop`, no disturbance): the
    torque over [t_i, t_i+1] is the controllers' answer to s_(i - delay) (brakes before the first
    answer, as the stand-in). Returns q, q_ref (N+1, 4) and u (N, 4). ``delay`` 0 is the lockstep
    loop."""
    from dualarm_sim.plants import make_plant
    from dualarm_trajectory.reference import TrajectoryGenerator

    from dualarm_fuzzy_control.controller import FuzzyJointController

    gen = TrajectoryGenerator(robot, task, trajectory_params)
    plant = make_plant(robot, task, plant_params)
    plant.reset()
    ctrls = [FuzzyJointController(p) for p in controller_params]
    n = task.n_steps if t_end is None else int(round(t_end / task.dt))
    qs, qrs, us = [], [], []
    for up in delayed_loop(gen, plant, ctrls, delay, n):
        qs.append(up.state.q.copy())
        qrs.append(up.ref.q.copy())
        if up.i < n:
            us.append(up.u)
    return {"q": np.array(qs), "q_ref": np.array(qrs), "u": np.array(us)}
