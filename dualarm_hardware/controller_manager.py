"""Core of the controller manager (no rclpy): the whole controller side in one update.

A ros2_control ``controller_manager`` holds its controllers in one process and runs one update per
period: read the hardware state, update every controller, write the commands. Our controller side
as separate nodes costs about 17 executor callbacks and 19 messages per step, which a 1 kHz robot
cannot wait for (docs/results.md, "Keeping up with a robot"). :class:`ControllerManager` is the
same controller side as one update of plain Python:

* **read**: one robot state (any joint order, extra joints ignored). With ``state_stamps: robot``
  (a real robot's ``joint_state_broadcaster``, wall-clock stamps) the stamp relay's rules put it
  on the control grid (:class:`~dualarm_hardware.stamp_relay.StampRelay`: one accepted state = one
  step k, rejected states counted by reason); with ``grid`` (the simulator, or a sim-time
  ros2_control robot) its stamp is t_k already, and a state seen again (a lockstep resend) is
  answered again from the cache, never stepped twice;
* **update**: the reference at t_k from a table the trajectory core
  (:class:`~dualarm_trajectory.reference.TrajectoryGenerator`) sampled at configure time, at every
  t_k of the task (as a ``JointTrajectoryController`` holds its trajectory and samples it in
  ``update()``), then the four :class:`~dualarm_fuzzy_control.controller.FuzzyJointController`
  cores, unchanged, each from its joint's own parameter section (``<joint>_controller``), with
  their effort limits and anti-windup;
* **write**: the vector for ``effort_controllers/JointGroupEffortController`` in the order of
  ``command_joints``; a vector with a non-finite value is never returned (the safe command goes
  out instead, counted).

Torques N m, angles rad, stamps integer ns, times s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from dualarm_fuzzy_control.controller import FuzzyJointController
from dualarm_fuzzy_control.params import CONTROLLER_SCHEMA, ControllerParams
from dualarm_msgs_util.names import CONTROLLER_NODES, JOINT_NAMES, TRAJECTORY_NODE
from dualarm_msgs_util.params import (
    WILDCARD,
    ParamError,
    ParamSpec,
    merge_schemas,
    resolve_node_params,
)
from dualarm_msgs_util.robot import TASK_SCHEMA, RobotParams, TaskParams
from dualarm_msgs_util.timing import stamp_ns, step_time
from dualarm_trajectory.params import TRAJECTORY_SCHEMA, TrajectoryParams
from dualarm_trajectory.reference import TrajectoryGenerator

from .effort_bridge import joint_order
from .stamp_relay import Dropped, StampRelay, hardware_joints

#: The manager's node name (not ``controller_manager``: a ros2_control robot runs a node of that
#: name on the same domain, and node names should be unique).
MANAGER_NODE = "fuzzy_controller_manager"
STATE_STAMPS = ("robot", "grid")

CONTROLLER_MANAGER_SCHEMA = (
    ParamSpec(
        "command_joints",
        "string_array",
        list(JOINT_NAMES),
        "order of data[] in effort_controller/commands: the joints parameter of the "
        "effort_controller; a permutation of " + ", ".join(JOINT_NAMES),
        length=len(JOINT_NAMES),
    ),
    ParamSpec(
        "state_joints",
        "string_array",
        list(JOINT_NAMES),
        "the robot's (joint_state_broadcaster's) names of " + ", ".join(JOINT_NAMES) + ", in "
        "this order; its states may list them in any order among other joints",
        length=len(JOINT_NAMES),
    ),
    ParamSpec(
        "state_stamps",
        "string",
        "robot",
        "robot: the state topic is a real robot's joint_state_broadcaster (wall-clock stamps): "
        "each accepted state is the next step k (the stamp relay's rules); grid: its stamps are "
        "t_k = k dt already (the simulator, a sim-time ros2_control robot), a repeat is answered "
        "again",
        choices=STATE_STAMPS,
    ),
    ParamSpec(
        "state_topic",
        "string",
        "hardware/joint_states",
        "the robot's joint states (relative: resolved in the node's namespace)",
    ),
    ParamSpec(
        "state_timeout_periods",
        "int",
        50,
        "periods (dt_s each, wall time) without a robot state after which an active manager "
        "sends the safe command, deactivates and ends the run with an error naming the gap",
        min=1,
    ),
    ParamSpec(
        "max_rejected_states",
        "int",
        10,
        "rejected robot states in a row (malformed, non-finite, stamp older) after which the "
        "manager sends the safe command and stops commanding",
        min=1,
    ),
    ParamSpec(
        "rate_check_periods",
        "int",
        50,
        "robot states per measurement at activation (state_stamps robot): activation is refused "
        "when their median period is off dt_s by more than rate_tolerance in each of 3 "
        "measurements; 0 = no check",
        min=0,
    ),
    ParamSpec(
        "rate_tolerance",
        "double",
        0.1,
        "relative tolerance of the robot's median period against dt_s at activation",
        min=0.0,
        exclusive_min=True,
        max=1.0,
    ),
    ParamSpec(
        "period_tolerance_s",
        "double",
        0.0002,
        "a robot period with |period - dt_s| above this is counted as off-rate (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "stop_at_t_end",
        "bool",
        True,
        "command nothing after the state of t_end (k = N): the safe command goes out one period "
        "later and the run is complete",
    ),
    ParamSpec(
        "safe_command",
        "string",
        "zero",
        "sent after t_end, at deactivation and shutdown and on a fault: zero = 0 N m on every "
        "joint (a JointGroupEffortController holds its last command forever); none = nothing",
        choices=("zero", "none"),
    ),
    ParamSpec(
        "record_period_s",
        "double",
        0.0,
        "the recorders' topics (joint_states on the grid, reference/joint_states, the per-joint "
        "fuzzy/<joint>/command and terms) go out after the command, every this much step time "
        "(s); 0 = every step. Only while someone subscribes",
        min=0.0,
    ),
    ParamSpec(
        "clock_period_s",
        "double",
        0.01,
        "step-time period of /clock (state_stamps robot: the manager is the source of step "
        "time); <= dt_s: every step",
        min=0.0,
    ),
    ParamSpec(
        "diagnostics_period_s",
        "double",
        1.0,
        "wall time between /diagnostics messages (and the check for foreign command publishers "
        "runs every 0.05 s), both outside the update",
        min=0.05,
    ),
    ParamSpec(
        "fresh_warn_fraction",
        "double",
        0.9,
        "below this share of robot states answered within their period (per second) the manager "
        "warns that the commands are not fresh",
        min=0.0,
        max=1.0,
    ),
    ParamSpec(
        "min_subscribers",
        "int",
        0,
        "activation waits (up to 10 s) until the grid joint_states publisher has this many "
        "matched subscribers (a recorder: its bag then holds the run from step 0 on)",
        min=0,
    ),
    ParamSpec(
        "autostart",
        "bool",
        False,
        "configure and activate at start-up (for a manager started alone with ros2 run); false: "
        "wait for the lifecycle transitions (dualarm-run drives them)",
    ),
)

#: Parameters of the manager's own section: the task's (dt_s, t_end_s) and its own. The four
#: controllers and the reference come from their own sections (``<joint>_controller``,
#: ``trajectory``) of the same files.
CONTROLLER_MANAGER_NODE_SCHEMA = merge_schemas(TASK_SCHEMA, CONTROLLER_MANAGER_SCHEMA)


@dataclass(frozen=True)
class ManagerConfig:
    """The manager's own values (names of :data:`CONTROLLER_MANAGER_SCHEMA`)."""

    command_joints: tuple[str, ...] = JOINT_NAMES
    state_joints: tuple[str, ...] = JOINT_NAMES
    state_stamps: str = "robot"
    state_topic: str = "hardware/joint_states"
    state_timeout_periods: int = 50
    max_rejected_states: int = 10
    rate_check_periods: int = 50
    rate_tolerance: float = 0.1
    period_tolerance_s: float = 0.0002
    stop_at_t_end: bool = True
    safe_command: str = "zero"
    record_period_s: float = 0.0
    clock_period_s: float = 0.01
    diagnostics_period_s: float = 1.0
    fresh_warn_fraction: float = 0.9
    min_subscribers: int = 0
    autostart: bool = False

    @classmethod
    def from_values(cls, v: Mapping[str, Any], where: str = MANAGER_NODE) -> "ManagerConfig":
        joint_order(v["command_joints"], where=f"{where}.command_joints")
        hardware_joints(v["state_joints"], where=f"{where}.state_joints")
        kw = {f: v[f] for f in cls.__dataclass_fields__ if f in v}
        kw["command_joints"] = tuple(kw.get("command_joints", JOINT_NAMES))
        kw["state_joints"] = tuple(kw.get("state_joints", JOINT_NAMES))
        return cls(**kw)


@dataclass(frozen=True)
class ManagerSetup:
    """Everything the manager is configured with, read from one list of params files."""

    task: TaskParams
    robot: RobotParams
    trajectory: TrajectoryParams
    controllers: tuple[ControllerParams, ...]  # JOINT_NAMES order
    config: ManagerConfig

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = MANAGER_NODE,
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
    ) -> "ManagerSetup":
        """The manager's section ``node`` of ``files`` (and ``overrides[node]``), the four
        controller sections and the trajectory's. ParamError names file, key and value."""
        ov = overrides or {}

        def own(name, schema, strict=True):
            # '/**' overrides where the section has the key, then its own; of the per-joint
            # nodes' sections only the core's keys (their node-only ones, e.g. state_policy,
            # are how those nodes run, not what the manager computes)
            names = {p.name for p in schema}
            out = {k: v for k, v in ov.get(WILDCARD, {}).items() if k in names}
            out.update({k: v for k, v in ov.get(name, {}).items() if strict or k in names})
            return out

        mine = resolve_node_params(
            files, node, CONTROLLER_MANAGER_NODE_SCHEMA, own(node, CONTROLLER_MANAGER_NODE_SCHEMA)
        )
        task = TaskParams.from_values(mine.values)
        ctrls = tuple(
            ControllerParams.from_files(
                files, node=n, overrides=own(n, CONTROLLER_SCHEMA, strict=False)
            )
            for n in CONTROLLER_NODES
        )
        robot = RobotParams.from_files(files, node=TRAJECTORY_NODE)
        traj = TrajectoryParams.from_files(
            files,
            node=TRAJECTORY_NODE,
            overrides=own(TRAJECTORY_NODE, TRAJECTORY_SCHEMA, strict=False),
        )
        own_values = mine.values
        return cls(task, robot, traj, ctrls, ManagerConfig.from_values(own_values, where=node))


@dataclass(frozen=True)
class Command:
    """The answer to step ``k``: ``data`` (N m, ``command_joints`` order) for the effort
    controller; ``u`` (N m) and ``terms`` ((u_pd, u_pi, u_ff, e, de) per joint) in JOINT_NAMES
    order, for the recorders; the state it answers (q rad, dq rad/s, effort N m, may be empty)."""

    k: int
    stamp_ns: int
    data: tuple[float, ...]
    u: tuple[float, ...]
    terms: tuple[tuple[float, ...], ...]
    q: Sequence[float]
    dq: Sequence[float]
    effort: Sequence[float]
    in_stamp_ns: int
    repeat: bool = False


class Accepted(NamedTuple):
    """A state read and put on the grid: step k, q (rad), dq (rad/s), effort (N m, may be empty)
    as lists of float in JOINT_NAMES order, and the robot's stamp (ns)."""

    k: int
    q: list
    dq: list
    effort: list
    in_stamp_ns: int


@dataclass
class ManagerStats:
    updates: int = 0  # states answered (each one step)
    repeats: int = 0  # grid states seen again, answered from the cache
    stale: int = 0  # grid states older than the last answered
    after_end: int = 0
    non_finite_commands: int = 0  # updates whose command held a non-finite value (safe sent)
    rejected: dict = field(default_factory=dict)  # reason -> count
    rejected_in_a_row: int = 0

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["rejected"] = dict(self.rejected)
        d["rejected_total"] = int(sum(self.rejected.values()))
        return d


class ControllerManager:
    """The controller side as one update (see the module doc).

    setup: a :class:`ManagerSetup`. :meth:`update` takes one robot state and returns the
    :class:`Command` to write, or a :class:`~dualarm_hardware.stamp_relay.Dropped` saying why
    there is none.
    """

    def __init__(self, setup: ManagerSetup):
        self.setup = setup
        self.task = setup.task
        self.config = c = setup.config
        self.dt = self.task.dt
        self.n = self.task.n_steps
        for p, j in zip(setup.controllers, JOINT_NAMES):
            if p.joint != j:
                raise ParamError(f"controller of {j}: joint = {p.joint!r}")
        self.controllers = [FuzzyJointController(p) for p in setup.controllers]
        self._out = joint_order(c.command_joints)
        gen = TrajectoryGenerator(setup.robot, self.task, setup.trajectory)
        gen.check()
        # The reference depends on time only: sampled once, at every t_k of the task, as the
        # trajectory node samples it (the same core, the same times: the same floats).
        refs = [gen.sample(step_time(k, self.dt)) for k in range(self.n + 1)]
        self.ref_q = np.array([r.q for r in refs], dtype=float)
        self.ref_dq = np.array([r.dq for r in refs], dtype=float)
        self.ref_ff = np.array([r.tau_ff for r in refs], dtype=float)
        self._ref_rows = [
            (tuple(map(float, a)), tuple(map(float, b)), tuple(map(float, f)))
            for a, b, f in zip(self.ref_q, self.ref_dq, self.ref_ff)
        ]
        self.grid = c.state_stamps == "grid"
        self.relay = StampRelay(
            self.dt,
            c.state_joints,
            self.n,
            stop_at_t_end=c.stop_at_t_end,
            period_tolerance_s=c.period_tolerance_s,
        )
        self.stats = ManagerStats()
        self.last: Command | None = None
        self.safe = tuple(0.0 for _ in JOINT_NAMES) if c.safe_command == "zero" else None

    @property
    def done(self) -> bool:
        """The state of t_end was answered and ``stop_at_t_end``: nothing more is commanded."""
        return self.config.stop_at_t_end and self.last is not None and self.last.k >= self.n

    def reset(self) -> None:
        """Back to before the first state: controllers' PI parts at 0, a new relay (k = 0 next)."""
        for ctl in self.controllers:
            ctl.reset()
        c = self.config
        self.relay = StampRelay(
            self.dt, c.state_joints, self.n, c.stop_at_t_end, c.period_tolerance_s
        )
        self.stats = ManagerStats()
        self.last = None

    def _reject(self, reason: str, detail: str) -> Dropped:
        s = self.stats
        s.rejected[reason] = s.rejected.get(reason, 0) + 1
        s.rejected_in_a_row += 1
        return Dropped(reason, detail)

    def _grid_state(self, in_ns, names, position, velocity, effort):
        """A state stamped t_k: (k, q, dq, effort) in JOINT_NAMES order, or Dropped."""
        picked = self.relay.pick(names, position, velocity, effort)  # the relay's value rules
        if isinstance(picked, Dropped):
            return self._reject(picked.reason, picked.detail)
        k = int(round(in_ns * 1e-9 / self.dt))
        if abs(in_ns - stamp_ns(k, self.dt)) > 1000:
            return self._reject("stamp", f"stamp {in_ns} ns is not on the grid k * {self.dt:g} s")
        if k > self.n:
            return self._reject("future", f"step {k} is past the last step {self.n}")
        return (k, *picked)

    def accept(
        self, in_stamp_ns: int, names: Sequence[str], position, velocity, effort=()
    ) -> "Accepted | Command | Dropped":
        """Read one state: the step it is (:class:`Accepted`), the cached answer to a grid state
        seen again (a :class:`Command` with ``repeat``), or why it is not used (Dropped)."""
        s = self.stats
        if self.grid:
            r = self._grid_state(in_stamp_ns, names, position, velocity, effort)
            if isinstance(r, Dropped):
                return r
            k, q, dq, eff = r
            last = self.last
            if last is not None and k <= last.k:
                s.rejected_in_a_row = 0
                if k == last.k:
                    s.repeats += 1
                    return last if last.repeat else _as_repeat(last)
                s.stale += 1
                return Dropped("stale", f"step {k} is older than the last answered {last.k}")
        else:
            r = self.relay.relay_values(in_stamp_ns, names, position, velocity, effort)
            if isinstance(r, Dropped):
                if r.reason == "repeat":  # as a grid state seen again: the cached answer
                    s.rejected_in_a_row = 0
                    s.repeats += 1
                    if self.last is None:  # not answered yet: the answer is still to come
                        return r
                    return self.last if self.last.repeat else _as_repeat(self.last)
                if r.reason == "after_end":
                    s.after_end += 1
                    return r
                s.rejected[r.reason] = s.rejected.get(r.reason, 0) + 1
                s.rejected_in_a_row += 1
                return r
            k, q, dq, eff = r
        s.rejected_in_a_row = 0
        return Accepted(k, q, dq, eff, int(in_stamp_ns))

    def update(
        self, in_stamp_ns: int, names: Sequence[str], position, velocity, effort=()
    ) -> Command | Dropped:
        """One period: the state -> the command for it (or why there is none)."""
        a = self.accept(in_stamp_ns, names, position, velocity, effort)
        return self.answer(a) if isinstance(a, Accepted) else a

    def answer(self, a: "Accepted") -> Command:
        """The command for an accepted state (the controllers step once)."""
        cmd = self.compute(a.k, a.q, a.dq, a.effort, a.in_stamp_ns)
        self.last = cmd
        return cmd

    def compute(self, k: int, q, dq, effort=(), in_stamp_ns: int = 0) -> Command:
        """The four controllers at step ``k`` with e = q_ref(t_k) - q, de = dq_ref(t_k) - dq."""
        qr, dqr, ff = self._ref_rows[k]
        u = []
        terms = []
        for j, ctl in enumerate(self.controllers):
            e = qr[j] - float(q[j])
            de = dqr[j] - float(dq[j])
            out = ctl.step(e, de, ff[j])
            u.append(out.u)
            terms.append((out.u_pd, out.u_pi, out.u_ff, e, de))
        self.stats.updates += 1
        if not all(math.isfinite(x) for x in u):
            # A JointGroupEffortController drops such a vector and holds the last one: send the
            # safe command instead, and count it.
            self.stats.non_finite_commands += 1
            data = self.safe if self.safe is not None else tuple(0.0 for _ in JOINT_NAMES)
        else:
            data = tuple(u[i] for i in self._out)
        return Command(
            k, stamp_ns(k, self.dt), data, tuple(u), tuple(terms), q, dq, effort, in_stamp_ns
        )

    def reference(self, k: int) -> tuple[tuple, tuple, tuple]:
        """(q_ref rad, dq_ref rad/s, tau_ff N m) at t_k, JOINT_NAMES order."""
        return self._ref_rows[k]

    def diagnostics(self) -> dict:
        lims = [c.effort_limit for c in self.controllers]
        relay = self.relay.stats.as_dict()
        if self.grid:  # no relay: every answered state was accepted
            relay["accepted"] = self.stats.updates
        return {
            **relay,
            **self.stats.as_dict(),
            "state_stamps": self.config.state_stamps,
            "last_step": None if self.last is None else self.last.k,
            "next_step": self.relay.next_k
            if not self.grid
            else (0 if self.last is None else self.last.k + 1),
            "done": self.done,
            "saturated_samples": [c.saturated_samples for c in self.controllers],
            "windup_held_samples": [c.windup_held_samples for c in self.controllers],
            "effort_limit_N_m": [None if math.isinf(x) else x for x in lims],
        }


def _as_repeat(c: Command) -> Command:
    from dataclasses import replace

    return replace(c, repeat=True)


#: Measurements of the robot's rate at activation before it is refused: a loaded machine's
#: stalls make one measurement read wrong now and then, a robot at another rate reads wrong in
#: every one.
RATE_CHECK_TRIES = 3


def check_robot_rate(stamps_ns: Sequence[int], dt_s: float, tolerance: float) -> str | None:
    """Why the robot's stamps do not fit dt_s (a message naming both rates), or None.

    stamps_ns: robot stamps (ns) of consecutive states as they arrived; the median of their
    differences is the robot's period. A state lost, or a loop that skips the updates a stall
    cost it, does not move it. A loop that bursts to catch up after stalls can: when most periods
    in the window are the burst's, it reads high (3,083 Hz on a loaded machine), which is why
    :func:`check_robot_rate_tries` measures again. A line fitted to the stamps instead read a
    skipping loop as 760 Hz; simulating free_running_robot's loop with 1-12 ms stalls at 8 % of
    its updates, the fit refused a 1 kHz loop in 82 % of 2,000 windows, the median in 0.2 %.
    tolerance: relative."""
    if len(stamps_ns) < 2:
        return None
    d = np.diff(np.asarray(stamps_ns, dtype=np.int64)) * 1e-9
    period = float(np.median(d))
    if period <= 0.0 or abs(period - dt_s) > tolerance * dt_s:
        hz = 1.0 / period if period > 0 else float("inf")
        return (
            f"the robot publishes at {hz:.1f} Hz (median period {period * 1e3:.4f} ms over "
            f"{len(d)} periods), dt_s = {dt_s:g} s wants {1.0 / dt_s:.1f} Hz: set the robot's "
            f"update_rate to {1.0 / dt_s:g} Hz or use a scenario for its rate"
        )
    return None


class RateCheck(NamedTuple):
    """The outcome of :func:`check_robot_rate_tries`: ``why`` the rate does not fit (None: it
    fits), how many ``measurements`` were taken, and whether the last one found ``no_state``."""

    why: str | None
    measurements: int
    no_state: bool = False


def check_robot_rate_tries(
    measure: Callable[[], Sequence[int] | None],
    dt_s: float,
    tolerance: float,
    tries: int = RATE_CHECK_TRIES,
) -> RateCheck:
    """``measure()`` (the robot stamps of a window, ns; None when no state came) up to ``tries``
    times, until one fits dt_s (:func:`check_robot_rate`); a window without states ends it."""
    why: str | None = None
    for n in range(1, tries + 1):
        stamps = measure()
        if stamps is None:
            return RateCheck("no robot state", n, no_state=True)
        why = check_robot_rate(stamps, dt_s, tolerance)
        if why is None:
            return RateCheck(None, n)
    return RateCheck(f"{why}, in each of {tries} measurements", tries)
