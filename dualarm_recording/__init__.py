"""dualarm_recording: a run's rosbag2 bag (MCAP), written and read back. No rclpy at import.

``bag`` is the bag core (writing, counting what a bag lacks); ``record_node`` the recorder node
(``dualarm-record``, the one module here that imports rclpy); ``reader`` decodes a bag and
rebuilds a run's time series from it; ``foxglove`` writes the Foxglove layout of a graph.

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".bag": ("BagWriter", "graph_topics"),
        ".reader": ("read_bag", "series_from_bag"),
    },
)
