"""dualarm_studies: many runs of the in-process engine, and what they say. No rclpy.

``sweep`` (``dualarm-sweep``: parameter studies on Dask, tuning with Optuna), ``tune_rate``
(``dualarm-tune-rate``: the scaling factors for another control rate) and ``margins``
(``dualarm-margins``: the discrete-time margins of the joint loops). The only package that
imports dask and optuna (only inside the functions that use them).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy).
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".sweep.spec": ("Spec", "SpecError", "load_spec"),
        ".sweep.cli": ("run_sweep",),
        ".sweep.summary": ("build_summary",),
    },
)
