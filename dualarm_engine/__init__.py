"""dualarm_engine: the in-process engine and the data of a run. No rclpy.

The cores of every node run here in one process (``inprocess``: stepwise, or ``fused``: the
compiled loop), so a run needs no ROS graph; ``timeseries`` and ``metrics`` are the run's time
series and metrics, the same for the in-process engine and the ROS graph (``dualarm_bringup``);
``schemas`` gathers every node's parameter schema (the graph's parameter files are checked
against it); ``config`` is a run's typed configuration (every node's values, resolved once);
``simulate`` is one in-process run in one call, resolved as ``dualarm-run --engine inprocess``
resolves it.

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .config import RunConfig
from .inprocess import Components, EngineResult, node_overrides, run_inprocess
from .metrics import build_metrics, run_metrics
from .schemas import graph_schemas
from .simulate import Simulation, simulate
from .timeseries import read_csv, write_csv

__all__ = [
    "RunConfig",
    "Components",
    "EngineResult",
    "node_overrides",
    "run_inprocess",
    "build_metrics",
    "run_metrics",
    "graph_schemas",
    "Simulation",
    "simulate",
    "read_csv",
    "write_csv",
]
