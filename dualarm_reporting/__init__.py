"""dualarm_reporting: what a reader sees of a run: ``report`` (``dualarm-report``: the run
directory's report.md), ``figures`` and ``grip_figures`` (the paper's figures and the grip
figure), ``animation`` (the GIF), ``hardware_report``, ``sweep_figures`` (a sweep's figures),
``surface_figures`` (``dualarm-fuzzy-surface``) and ``markdown`` (the one table helper).
The only package that imports matplotlib (figures, animation, hardware_report, sweep_figures and
surface_figures; tests/architecture/test_rooms.py); the last four import it on first use. No
rclpy.

The public API, as docs/architecture.md ("Public API") lists it.
"""

from .markdown import table

__all__ = ["ReportError", "build_report", "load_run", "table"]
_REPORT = ("ReportError", "build_report", "load_run")


def __getattr__(name: str):
    # The report module imports matplotlib: loaded on first use, so that the table helper does not.
    if name in _REPORT:
        from . import report

        return getattr(report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
