"""Core of the ros2_control effort bridge (no rclpy): gathers the four joint commands into one
vector.

The controllers publish one command per joint, stamped with the ``/joint_states`` message they
answer. ros2_control's ``effort_controllers/JointGroupEffortController`` takes one
``std_msgs/Float64MultiArray`` whose ``data`` follows its ``joints`` parameter; it drops a message
holding a non-finite value, refuses a size mismatch, and holds the last command without timeout.
:class:`CommandGatherer` turns the per-joint stream into that vector, one per answered state:

* a vector is emitted as soon as all four commands of one stamp are in (the normal case);
* a stamp whose set is still incomplete ``command_timeout_s`` after its first command is *expired*;
  ``missing_command_policy`` decides what happens then:

  - ``wait``: nothing is sent for that stamp; the hardware keeps the torques it was last
    sent (the JointGroupEffortController holds), which is what it would do anyway;
  - ``hold_last`` (default): the vector is sent with each missing joint at the torque it was last
    *sent* (0.0 N m before the first vector) -- the same hold, but the joints that did answer move
    on (a free-running robot applies whatever it holds at its next update);
  - ``zero``: the vector is sent with each missing joint at 0.0 N m.

* a joint whose last command is older than ``watchdog_s`` (its controller died or hangs) is filled
  with the safe torque (0 N m), whatever the policy: holding a dead controller's last torque on a
  free-running robot is what runs the arm away;
* a non-finite command counts as missing (it would make the hardware controller drop the whole
  vector); a command for a stamp not newer than the last vector sent is stale and ignored; when a
  newer stamp completes, every older incomplete stamp is dropped (sending it later would reorder).

Torques in N m, stamps in integer ns, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, ParamSpec, merge_schemas
from dualarm_msgs_util.robot import TASK_SCHEMA

BRIDGE_NODE = "effort_bridge"
MISSING_POLICIES = ("wait", "hold_last", "zero")

EFFORT_BRIDGE_SCHEMA = (
    ParamSpec(
        "joints",
        "string_array",
        list(JOINT_NAMES),
        "order of data[] in /effort_controller/commands: the joints parameter of the "
        "effort_controller; "
        "a permutation of " + ", ".join(JOINT_NAMES),
        length=len(JOINT_NAMES),
    ),
    ParamSpec(
        "missing_command_policy",
        "string",
        "hold_last",
        "when a stamp's four commands are not all in command_timeout_s after its first one: "
        "wait = send nothing (hardware holds its last command), hold_last = send with the missing "
        "joints at their last sent torque, zero = send with the missing joints at 0 N m",
        choices=MISSING_POLICIES,
    ),
    ParamSpec(
        "command_timeout_s",
        "double",
        0.002,
        "wall time a stamp's command set may stay incomplete before the policy applies (s); with "
        "a "
        "free-running robot every period it waits the robot applies an older torque",
        min=0.0,
        exclusive_min=True,
        max=10.0,
    ),
    ParamSpec(
        "watchdog_s",
        "double",
        0.05,
        "a joint without a command for this long is filled with the safe torque (0 N m) instead "
        "of its last "
        "one, and when no vector at all went out for this long the bridge sends the safe command "
        "once (s)",
        min=0.0,
        exclusive_min=True,
        max=10.0,
    ),
    ParamSpec(
        "safe_command",
        "string",
        "zero",
        "what the bridge sends after the vector of t_end, when it shuts down and when the "
        "watchdog fires: "
        "zero = 0 N m on every joint (the JointGroupEffortController would otherwise hold the "
        "last torque "
        "forever); none = send nothing (the robot side's own watchdog must act)",
        choices=("zero", "none"),
    ),
    ParamSpec(
        "fresh_warn_fraction",
        "double",
        0.9,
        "once a second the bridge compares the vectors it sent with the states the robot "
        "published: below "
        "this fraction (or with the command latency's p99 above one dt) it warns that the "
        "commands are not "
        "fresh",
        min=0.0,
        max=1.0,
    ),
)

# : Full schema of the bridge node: its own and the task's dt_s and t_end_s (the safe command at
# t_end).
EFFORT_BRIDGE_NODE_SCHEMA = merge_schemas(TASK_SCHEMA, EFFORT_BRIDGE_SCHEMA)


def joint_order(joints, where: str = "effort_bridge.joints") -> tuple[int, ...]:
    """Index into :data:`JOINT_NAMES` of each entry of ``joints`` (the output order).

    ParamError naming ``where`` and the value unless ``joints`` is a permutation of JOINT_NAMES.
    """
    joints = list(joints)
    if sorted(joints) != sorted(JOINT_NAMES):
        raise ParamError(
            f"{where}: value {joints!r} is not a permutation of {list(JOINT_NAMES)!r}"
        )
    return tuple(JOINT_NAMES.index(j) for j in joints)


@dataclass(frozen=True)
class EffortVector:
    """One message for the effort controller: ``data`` (N m) in output order, for state
    ``stamp_ns``.

    ``filled`` names the joints whose value came from the policy instead of a command.
    """

    stamp_ns: int
    data: tuple[float, ...]
    filled: tuple[str, ...] = ()


@dataclass
class GathererStats:
    complete: int = 0  # vectors sent with all four commands
    filled: int = 0  # vectors sent with at least one value from the policy
    expired_dropped: int = 0  # incomplete stamps dropped on expiry (policy wait)
    superseded: int = 0  # incomplete stamps dropped because a newer one completed
    stale: int = 0  # commands for a stamp not newer than the last vector sent
    non_finite: int = 0  # commands with a nan/inf torque (treated as missing)
    duplicates: int = 0  # a second command of one joint for one stamp (the last one wins)
    watchdog_filled: int = (
        0  # joint values filled with the safe torque (no command for watchdog_s)
    )

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class CommandGatherer:
    """Collects ``(joint, stamp, u)`` commands and emits :class:`EffortVector` s.

    joints: output order (permutation of JOINT_NAMES). policy: one of MISSING_POLICIES.
    timeout_s: how long (s, on the caller's clock ``now_s``) a stamp may stay incomplete.
    """

    joints: tuple[str, ...] = JOINT_NAMES
    policy: str = "hold_last"
    timeout_s: float = 0.002
    watchdog_s: float | None = None
    stats: GathererStats = field(default_factory=GathererStats)

    def __post_init__(self):
        self.joints = tuple(self.joints)
        joint_order(self.joints)
        if self.policy not in MISSING_POLICIES:
            raise ParamError(
                f"effort_bridge.missing_command_policy: value {self.policy!r} is not one of "
                f"{'|'.join(MISSING_POLICIES)}"
            )
        if not (self.timeout_s > 0.0):
            raise ParamError(
                f"effort_bridge.command_timeout_s: value {self.timeout_s!r} must be > 0"
            )
        self._pending: dict[int, dict[str, float]] = {}
        self._first_seen: dict[int, float] = {}
        self._last_sent: dict[str, float] = {j: 0.0 for j in self.joints}
        self._last_stamp: int | None = None
        self._last_real: dict[str, float | None] = {j: None for j in self.joints}

    def dead_joints(self, now_s: float) -> tuple[str, ...]:
        """Joints with no command for ``watchdog_s`` (every joint before its first command)."""
        if self.watchdog_s is None:
            return ()
        return tuple(
            j
            for j in self.joints
            if self._last_real[j] is None or now_s - self._last_real[j] > self.watchdog_s
        )

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the last vector emitted (None before the first)."""
        return self._last_stamp

    @property
    def pending_stamps(self) -> tuple[int, ...]:
        return tuple(sorted(self._pending))

    def add(self, joint: str, stamp_ns: int, u: float, now_s: float) -> list[EffortVector]:
        """Take joint ``joint``'s command ``u`` (N m) answering state ``stamp_ns``; return what to
        send."""
        if joint not in self.joints:
            raise ValueError(f"unknown joint {joint!r}; expected one of {', '.join(self.joints)}")
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            self.stats.stale += 1
            return []
        if not math.isfinite(u):
            self.stats.non_finite += 1
            return []
        self._last_real[joint] = now_s
        cmds = self._pending.setdefault(stamp_ns, {})
        self._first_seen.setdefault(stamp_ns, now_s)
        if joint in cmds:
            self.stats.duplicates += 1
        cmds[joint] = float(u)
        if len(cmds) < len(self.joints):
            return []
        # complete: everything older is obsolete now
        for s in [s for s in self._pending if s < stamp_ns]:
            self._forget(s)
            self.stats.superseded += 1
        self.stats.complete += 1
        return [self._emit(stamp_ns, cmds, ())]

    def expire(self, now_s: float) -> list[EffortVector]:
        """Apply the policy to every stamp incomplete for ``timeout_s`` or longer; return what to
        send."""
        out: list[EffortVector] = []
        expired = [
            s for s in sorted(self._pending) if now_s - self._first_seen[s] >= self.timeout_s
        ]
        if self.policy != "wait":
            for s in expired[:-1]:  # only the newest is worth sending; older ones would reorder
                self._forget(s)
                self.stats.superseded += 1
            expired = expired[-1:]
        for s in expired:
            cmds = self._pending[s]
            if self.policy == "wait":
                self._forget(s)
                self.stats.expired_dropped += 1
                continue
            missing = tuple(j for j in self.joints if j not in cmds)
            dead = self.dead_joints(now_s)
            fill = {
                j: (self._last_sent[j] if self.policy == "hold_last" and j not in dead else 0.0)
                for j in missing
            }
            self.stats.watchdog_filled += sum(1 for j in missing if j in dead)
            self.stats.filled += 1
            out.append(self._emit(s, {**cmds, **fill}, missing))
        return out

    def _emit(
        self, stamp_ns: int, cmds: dict[str, float], filled: tuple[str, ...]
    ) -> EffortVector:
        data = tuple(cmds[j] for j in self.joints)
        self._last_sent.update(zip(self.joints, data))
        self._last_stamp = stamp_ns
        self._forget(stamp_ns)
        return EffortVector(stamp_ns, data, filled)

    def _forget(self, stamp_ns: int) -> None:
        self._pending.pop(stamp_ns, None)
        self._first_seen.pop(stamp_ns, None)
