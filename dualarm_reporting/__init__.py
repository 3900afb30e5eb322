"""dualarm_reporting: what a reader sees of a run: ``report`` (``dualarm-report``: the run
directory's report.md), ``figures`` and ``grip_figures`` (the paper's figures and the grip
figure), ``animation`` (the GIF), ``hardware_report``, ``sweep_figures`` (a sweep's figures),
``surface_figures`` (``dualarm-fuzzy-surface``) and ``markdown`` (the one table helper).
The only package that imports matplotlib (figures, animation, hardware_report, sweep_figures and
surface_figures; tests/architecture/test_rooms.py); the last four import it on first use. No
rclpy.

The public API, as docs/architecture.md ("Public API") lists it.
"""

from dualarm_msgs_util.lazy import lazy_exports

# Each name is imported from its module on first use (dualarm_msgs_util.lazy): report, figures
# and grip_figures import matplotlib, the table helper does not.
__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        ".report": ("ReportError", "build_report", "load_run"),
        ".markdown": ("table",),
        ".figures": ("save_all",),
        ".grip_figures": ("save_grip_figure",),
    },
)
