"""dualarm_recording: a run's rosbag2 bag (MCAP), written and read back. No rclpy at import.

``bag`` is the bag core (writing, counting what a bag lacks); ``record_node`` the recorder node
(``dualarm-record``, the one module here that imports rclpy); ``reader`` decodes a bag and
rebuilds a run's time series from it; ``foxglove`` writes the Foxglove layout of a graph.

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .bag import BagWriter, graph_topics
from .reader import read_bag, series_from_bag

__all__ = ["BagWriter", "graph_topics", "read_bag", "series_from_bag"]
