"""dualarm_studies: many runs of the in-process engine, and what they say. No rclpy.

``sweep`` (``dualarm-sweep``: parameter studies on Dask, tuning with Optuna), ``tune_rate``
(``dualarm-tune-rate``: the scaling factors for another control rate) and ``margins``
(``dualarm-margins``: the discrete-time margins of the joint loops). The only package that
imports dask and optuna (only inside the functions that use them).

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .sweep.spec import Spec, SpecError, load_spec
from .sweep.cli import run_sweep
from .sweep.summary import build_summary

__all__ = ["Spec", "SpecError", "load_spec", "run_sweep", "build_summary"]
