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

__all__ = ["ReportError", "build_report", "load_run", "table", "save_all", "save_grip_figure"]
#: name -> the module that defines it; these import matplotlib, so each is loaded on first use
#: and the table helper does not load it.
_LAZY = {
    "ReportError": "report",
    "build_report": "report",
    "load_run": "report",
    "save_all": "figures",
    "save_grip_figure": "grip_figures",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
