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

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".config": ("RunConfig", "node_overrides"),
        ".inprocess": ("Components", "EngineResult", "run_inprocess"),
        ".metrics": ("build_metrics", "run_metrics"),
        ".schemas": ("graph_schemas",),
        ".simulate": ("Simulation", "simulate"),
        ".timeseries": ("read_csv", "write_csv"),
    },
)
