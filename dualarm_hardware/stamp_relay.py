"""Core of the hardware stamp relay (no rclpy): robot-stamped joint states -> states on the
control grid.

The controllers and the trajectory node index everything by step k = stamp / dt and accept a
``/joint_states`` stamp only when it is t_k = k dt counted from t = 0 (``conversions.step_of``). A
real robot's ``joint_state_broadcaster`` stamps with its wall clock (about 1.7e9 s, with jitter),
lists its joints in its own order and may add joints of its own. :class:`StampRelay` turns each
such state into the state our graph expects:

* **one incoming state = one control step.** The first accepted state becomes k = 0; each further
  accepted state is k + 1 and goes out stamped ``stamp_ns(k, dt_s)`` (exactly the stamps the
  simulated plant publishes). The controllers sample once per state and the PI part's integral
  gain assumes one sample per dt, so the robot must publish at 1 / dt_s: the relay does not
  resample, it *measures* the incoming periods (mean, jitter, extremes, how many are outside
  ``period_tolerance_s`` of dt_s, the drift of the robot's clock against step time) so that a rate
  that does not match ``dt_s`` is visible (``RelayStats``).
* **joints**: found by name in any order among any number of other joints; the state goes out
  with our ``JOINT_NAMES`` in our order. ``joints`` names the robot's joint for each of ours (by
  default the same names).
* **rejected** (counted by reason, never forwarded, k does not advance): ``names`` (one of our
  joints missing), ``length`` (``position``/``velocity`` not one value per name, or an ``effort``
  that is neither empty nor one value per name), ``non_finite`` (NaN/inf in a used value of one of
  our joints; other joints are not looked at; ``effort`` may be empty), ``stamp`` (older than
  the last accepted state).
* **repeat**: a state stamped exactly like the last accepted one is that state again (a lockstep
  robot resends it when its command does not come, as the simulated plant does: DDS may lose the
  first sample to a reader whose side of the match lags). It is ``Dropped("repeat")``, counted
  as ``repeats``, not as a rejection, and k does not advance. The relay node publishes its last
  state again (the controllers answer a state seen again from their cache, the effort bridge
  drops a second answer as stale, so nothing is stepped or sent twice); the controller manager
  counts it and neither steps nor writes again.
* **end**: with ``stop_at_t_end`` (default) nothing is forwarded after k = N = round(t_end / dt)
  -- the trajectory ends there and the trajectory node refuses later stamps anyway; such states
  are counted as ``after_end``, not as rejections.

Stamps in integer ns, times and periods in s, angles rad, velocities rad/s, torques N m.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.params import ParamError, ParamSpec, merge_schemas
from dualarm_msgs_util.robot import TASK_SCHEMA
from dualarm_msgs_util.timing import stamp_ns

RELAY_NODE = "stamp_relay"
# : Reasons a state is rejected (counter keys; the same words as
# ``conversions.MessageError.reason``).
REJECT_REASONS = ("names", "length", "non_finite", "stamp")

STAMP_RELAY_SCHEMA = (
    ParamSpec(
        "joints",
        "string_array",
        list(JOINT_NAMES),
        "the robot's (joint_state_broadcaster's) names of "
        + ", ".join(JOINT_NAMES)
        + ", in this order; "
        "incoming states may list them in any order among other joints, outgoing states carry "
        "our names "
        "in our order",
        length=len(JOINT_NAMES),
    ),
    ParamSpec(
        "stop_at_t_end",
        "bool",
        True,
        "forward nothing after the state of k = N = round(t_end_s / dt_s) (the trajectory ends "
        "there; later "
        "states are counted as after_end); false: keep forwarding (the trajectory node rejects "
        "stamps beyond "
        "t_end, so the controllers stop answering)",
    ),
    ParamSpec(
        "period_tolerance_s",
        "double",
        0.0002,
        "an incoming period (stamp difference of two accepted states) with |period - dt_s| above "
        "this counts "
        "in periods_outside_tolerance; a mean period off dt_s by more than this is logged as a "
        "rate mismatch (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "min_subscribers",
        "int",
        5,
        "k = 0 is the first state that arrives once the relay's /joint_states publisher is "
        "matched to at least "
        "this many subscribers (4 controllers + trajectory) and to every subscriber it sees; "
        "states before are "
        "dropped (counted as waiting); 0: start with the first state",
        min=0,
    ),
)

#: Parameters only the relay node has (how it runs, not what it computes).
_NODE_ONLY = (
    ParamSpec(
        "state_policy",
        "string",
        "every",
        "every: forward every robot state; latest: robot states that queued up while the process "
        "was busy all count as steps (k keeps following the robot's updates) but only the newest "
        "is forwarded, the others are counted as not_forwarded -- the graph never answers a "
        "backlog",
        choices=("every", "latest"),
    ),
    ParamSpec(
        "fresh_warn_fraction",
        "double",
        0.9,
        "once a second the relay counts the command vectors on effort_controller/commands "
        "against the states it forwarded; below this fraction it warns that the commands are not "
        "fresh",
        min=0.0,
        max=1.0,
    ),
    ParamSpec(
        "clock_period_s",
        "double",
        0.01,
        "step-time period of /clock (s): published with step 0, every step whose time is a "
        "multiple of it, and step N; a value <= dt_s publishes it with every state. Nothing in "
        "the graph runs on the node clock (everything is matched by stamp), as the plant's "
        "clock_period_s",
        min=0.0,
    ),
)

#: Full schema of the relay node: the task's dt_s and t_end_s, and its own.
STAMP_RELAY_NODE_SCHEMA = merge_schemas(TASK_SCHEMA, STAMP_RELAY_SCHEMA, _NODE_ONLY)


def hardware_joints(joints: Sequence[str], where: str = "stamp_relay.joints") -> tuple[str, ...]:
    """``joints`` as a tuple; ParamError naming ``where`` unless they are len(JOINT_NAMES)
    distinct names."""
    joints = tuple(joints)
    if len(joints) != len(JOINT_NAMES) or len(set(joints)) != len(joints) or not all(joints):
        raise ParamError(
            f"{where}: value {list(joints)!r} must be {len(JOINT_NAMES)} distinct non-empty "
            f"joint names "
            f"(the robot's names of {', '.join(JOINT_NAMES)})"
        )
    return joints


@dataclass(frozen=True)
class RelayedState:
    """A state to publish: step ``k``, stamp t_k (ns), values in JOINT_NAMES order; ``effort`` may
    be
    empty. ``in_stamp_ns`` is the robot's stamp it came with."""

    k: int
    stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    in_stamp_ns: int


@dataclass(frozen=True)
class Dropped:
    """A state not forwarded: ``reason`` one of :data:`REJECT_REASONS`, ``after_end`` or
    ``repeat`` (the last accepted state again)."""

    reason: str
    detail: str


@dataclass
class RelayStats:
    """Counters and the measured incoming period (s) of the accepted states."""

    dt_s: float
    tolerance_s: float
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)
    after_end: int = 0
    repeats: int = 0  # the last accepted state again (same stamp)
    periods: int = 0  # number of measured periods (accepted - 1)
    period_mean_s: float = math.nan
    period_m2: float = 0.0  # Welford sum of squared deviations
    period_min_s: float = math.nan
    period_max_s: float = math.nan
    max_period_error_s: float = 0.0  # max |period - dt|
    periods_outside_tolerance: int = 0
    first_in_stamp_ns: int | None = None
    last_in_stamp_ns: int | None = None

    def add_period(self, p: float) -> None:
        self.periods += 1
        if self.periods == 1:
            self.period_mean_s, self.period_m2 = p, 0.0
            self.period_min_s = self.period_max_s = p
        else:
            d = p - self.period_mean_s
            self.period_mean_s += d / self.periods
            self.period_m2 += d * (p - self.period_mean_s)
            self.period_min_s = min(self.period_min_s, p)
            self.period_max_s = max(self.period_max_s, p)
        err = abs(p - self.dt_s)
        self.max_period_error_s = max(self.max_period_error_s, err)
        if err > self.tolerance_s:
            self.periods_outside_tolerance += 1

    @property
    def period_jitter_s(self) -> float:
        """Standard deviation of the incoming period (s); NaN before two periods."""
        return math.sqrt(self.period_m2 / (self.periods - 1)) if self.periods > 1 else math.nan

    @property
    def drift_s(self) -> float:
        """Robot time elapsed since k = 0 minus step time k dt (s): > 0 when the robot publishes
        slower than
        1 / dt, i.e. step time runs behind the robot's clock. 0 before the first state."""
        if self.first_in_stamp_ns is None:
            return 0.0
        return (self.last_in_stamp_ns - self.first_in_stamp_ns) * 1e-9 - (
            self.accepted - 1
        ) * self.dt_s

    @property
    def rate_mismatch(self) -> bool:
        """The mean incoming period differs from dt_s by more than the tolerance."""
        return self.periods > 0 and abs(self.period_mean_s - self.dt_s) > self.tolerance_s

    def as_dict(self) -> dict:
        def f(x):
            return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x

        return {
            "accepted": self.accepted,
            "rejected": dict(self.rejected),
            "rejected_total": int(sum(self.rejected.values())),
            "after_end": self.after_end,
            "repeats": self.repeats,
            "dt_s": self.dt_s,
            "period_tolerance_s": self.tolerance_s,
            "periods": self.periods,
            "period_mean_s": f(self.period_mean_s),
            "period_jitter_s": f(self.period_jitter_s),
            "period_min_s": f(self.period_min_s),
            "period_max_s": f(self.period_max_s),
            "max_period_error_s": self.max_period_error_s,
            "periods_outside_tolerance": self.periods_outside_tolerance,
            "rate_mismatch": self.rate_mismatch,
            "drift_s": self.drift_s,
            "first_in_stamp_ns": self.first_in_stamp_ns,
            "last_in_stamp_ns": self.last_in_stamp_ns,
        }


class StampRelay:
    """Re-stamps robot joint states onto the control grid (see the module doc).

    dt_s: control period (s). joints: the robot's names of our JOINT_NAMES, in that order.
    n_steps: N (the last forwarded step is k = N when ``stop_at_t_end``); None = no end.
    period_tolerance_s: tolerance of the period statistics (s).
    """

    def __init__(
        self,
        dt_s: float,
        joints: Sequence[str] = JOINT_NAMES,
        n_steps: int | None = None,
        stop_at_t_end: bool = True,
        period_tolerance_s: float = 0.0002,
    ):
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ParamError(f"dt_s: value {dt_s!r} must be > 0")
        if not (period_tolerance_s > 0.0):
            raise ParamError(
                f"stamp_relay.period_tolerance_s: value {period_tolerance_s!r} must be > 0"
            )
        if n_steps is not None and n_steps < 0:
            raise ParamError(f"n_steps: value {n_steps!r} must be >= 0")
        self.dt = float(dt_s)
        self.joints = hardware_joints(joints)
        self.n_steps = n_steps
        self.stop_at_t_end = bool(stop_at_t_end)
        self.stats = RelayStats(self.dt, float(period_tolerance_s))
        self._next_k = 0
        self._last_in: int | None = None
        self._names: tuple[str, ...] | None = None  # cache: names of the last accepted message
        self._idx: list[int] | None = None

    @property
    def next_k(self) -> int:
        """Step the next accepted state will get."""
        return self._next_k

    @property
    def done(self) -> bool:
        """Step N was forwarded and ``stop_at_t_end``: nothing more will be."""
        return self.stop_at_t_end and self.n_steps is not None and self._next_k > self.n_steps

    def _index(self, names: Sequence[str]) -> list[int] | Dropped:
        names = tuple(names)
        if names == self._names:
            return self._idx
        pos = {}
        for i, n in enumerate(names):
            pos.setdefault(n, i)
        missing = [j for j in self.joints if j not in pos]
        if missing:
            return Dropped("names", f"joint names {list(names)} lack {missing}")
        self._names, self._idx = names, [pos[j] for j in self.joints]
        return self._idx

    def _reject(self, reason: str, detail: str) -> Dropped:
        self.stats.rejected[reason] += 1
        return Dropped(reason, detail)

    def relay(
        self, in_stamp_ns: int, names: Sequence[str], position, velocity, effort=()
    ) -> RelayedState | Dropped:
        """One incoming state -> the state to publish, or why it is not forwarded."""
        r = self.relay_values(in_stamp_ns, names, position, velocity, effort)
        if isinstance(r, Dropped):
            return r
        k, pos, vel, eff = r
        return RelayedState(
            k,
            stamp_ns(k, self.dt),
            np.array(pos, dtype=np.float64),
            np.array(vel, dtype=np.float64),
            np.array(eff, dtype=np.float64),
            int(in_stamp_ns),
        )

    def pick(
        self, names: Sequence[str], position, velocity, effort=()
    ) -> tuple[list, list, list] | Dropped:
        """Our joints' values of one state (``names``, ``names``, ``length``, ``non_finite``
        rules; nothing counted): (position, velocity, effort) as lists of float in JOINT_NAMES
        order (effort may be empty), or Dropped saying why not."""
        idx = self._index(names)
        if isinstance(idx, Dropped):
            return idx
        n = len(names)
        out = []
        for what, values, optional in (
            ("position", position, False),
            ("velocity", velocity, False),
            ("effort", effort, True),
        ):
            if optional and len(values) == 0:
                out.append([])
                continue
            if len(values) != n:
                return Dropped("length", f"{what} has {len(values)} values for {n} joint names")
            a = [float(values[i]) for i in idx]
            if not all(map(math.isfinite, a)):
                return Dropped(
                    "non_finite",
                    f"{what} of {list(self.joints)} holds a non-finite value: {a}",
                )
            out.append(a)
        return out[0], out[1], out[2]

    def relay_values(
        self, in_stamp_ns: int, names: Sequence[str], position, velocity, effort=()
    ) -> tuple[int, list, list, list] | Dropped:
        """:meth:`relay` on plain Python values (the controller manager's hot path): (k, position,
        velocity, effort) as lists of float in JOINT_NAMES order (effort may be empty), or
        Dropped."""
        picked = self.pick(names, position, velocity, effort)
        if isinstance(picked, Dropped):
            return self._reject(picked.reason, picked.detail)
        out = picked
        in_stamp_ns = int(in_stamp_ns)
        if in_stamp_ns == self._last_in:
            self.stats.repeats += 1
            return Dropped("repeat", f"stamp {in_stamp_ns} ns: step {self._next_k - 1} again")
        if self._last_in is not None and in_stamp_ns < self._last_in:
            return self._reject(
                "stamp",
                f"stamp {in_stamp_ns} ns is older than the last accepted {self._last_in} ns",
            )
        if self.done:
            self.stats.after_end += 1
            return Dropped("after_end", f"step {self.n_steps} (t_end) was the last one forwarded")
        s = self.stats
        if self._last_in is not None:
            s.add_period((in_stamp_ns - self._last_in) * 1e-9)
        else:
            s.first_in_stamp_ns = in_stamp_ns
        self._last_in = s.last_in_stamp_ns = in_stamp_ns
        s.accepted += 1
        k = self._next_k
        self._next_k += 1
        return k, out[0], out[1], out[2]
