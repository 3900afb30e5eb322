"""dualarm-sweep: parameter studies on Dask (many in-process runs, results as they finish,
resumable), their summary, and tuning with Optuna. Spec format and outputs: docs/sweep.md.

Modules: ``spec`` (the spec, its validation and design), ``runner`` (one run as a task: payload in,
results row out), ``results`` (DIR/results.csv), ``cli`` (``dualarm-sweep``: the Dask driver),
``summary`` (DIR/summary.md and figures), ``optimize`` (``--optimize`` with Optuna).
"""
