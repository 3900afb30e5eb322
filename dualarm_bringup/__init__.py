"""dualarm_bringup: Running the graph and the in-process engine, recording and reporting (no rclpy
at import; the node modules are collector, composed, record_node).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .engine import Components, EngineResult, node_overrides, run_inprocess
from .orchestrator import GraphError, run_ros_graph
from .metrics import build_metrics, run_metrics
from .timeseries import read_csv, write_csv
from .bag import BagWriter, graph_topics

__all__ = [
    "Components",
    "EngineResult",
    "node_overrides",
    "run_inprocess",
    "GraphError",
    "run_ros_graph",
    "build_metrics",
    "run_metrics",
    "read_csv",
    "write_csv",
    "BagWriter",
    "graph_topics",
]
