"""QoS profiles of the dualarm graph: the one place they are chosen (docs/interfaces.md).

* Data (state, reference, commands, disturbance, interaction, controller terms): reliable,
volatile,
  keep-last :data:`DATA_DEPTH`. Reliable serves reliable and best-effort subscribers alike (what
  ``joint_state_broadcaster`` does). The depth is deep enough that in lockstep nothing is ever
  dropped even when a slow subscriber (the recorder) falls a whole second of sim time behind at
  dt = 1 ms: a reliable keep-last writer overwrites samples a reader has not acknowledged once its
  history is full.
  A lockstep plant does not run more than :data:`COLLECTOR_WINDOW_STEPS` ahead of the collector
  (``collector/progress``, reliable keep-last 1: the newest count is what matters), so the
  collector cannot fall that far behind.
* ``/clock``: best effort, keep-last 1, what rclpy's time source subscribes with.
* Events and the start trigger: reliable, transient local (a late subscriber still gets them).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .names import COLLECTOR_WINDOW_STEPS

#: History depth of every data topic (messages); 1000 = 1 s of sim time at dt = 1 ms.
DATA_DEPTH = 1000
if not COLLECTOR_WINDOW_STEPS <= DATA_DEPTH // 2:  # names.py: the plant's lead on the collector
    raise ImportError("names.COLLECTOR_WINDOW_STEPS must leave half of DATA_DEPTH in reserve")

DATA_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=DATA_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: A reader that wants the newest sample only (a controller answering a free-running robot):
#: reliable (it matches the reliable writers), keep-last 1, so a backlog is overwritten in the
#: reader, never queued.
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: A viewer (``dualarm-live``): best effort, keep-last 1. A reliable writer serves it without
#: acknowledgements and never resends or waits for it, and a slow viewer has its sample
#: overwritten, so nothing it does reaches the graph.
VIEW_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
START_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def describe(profile: QoSProfile) -> str:
    """Short human text of a profile, e.g. ``reliable, volatile, keep_last 1000``."""
    rel = "reliable" if profile.reliability == ReliabilityPolicy.RELIABLE else "best effort"
    dur = (
        "transient local" if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
    )
    hist = (
        f"keep_last {profile.depth}" if profile.history == HistoryPolicy.KEEP_LAST else "keep_all"
    )
    return f"{rel}, {dur}, {hist}"
