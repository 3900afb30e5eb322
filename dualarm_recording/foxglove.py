"""The Foxglove layout of a dualarm bag (``docs/foxglove/dualarm.json``), from the code's names.

    python -m dualarm_recording.foxglove --write docs/foxglove/dualarm.json   # (re)write it
    python -m dualarm_recording.foxglove --check docs/foxglove/dualarm.json   # exit 1 when stale
    python -m dualarm_recording.foxglove --namespace /cell1 --write my.json   # a namespaced graph

Panels: a 3D panel on ``visualization/markers`` (frame ``world``, seen from above), plots of the
joint errors e = q_ref - q (``fuzzy/<joint>/terms`` field ``e_rad``), the control torques
(``fuzzy/<joint>/command`` effort), the interaction forces F1, F2, Fs1y, Fs2y and the friction
margin (``plant/interaction``), and the plant's events (``plant/events``). Topic names and vector
indices come from ``dualarm_msgs_util.names`` and ``layouts``, so the layout follows the code.
The plots use the header stamps of ``JointState`` messages and the bag's log time (the
recorder's sim time, 10 ms steps of ``/clock``) for the labelled vectors, which have no header.
No rclpy.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

from dualarm_model.scene import FRAME_ID
from dualarm_msgs_util import layouts, names
from dualarm_msgs_util.names import JOINT_NAMES

#: One colour per joint, in joint order (matplotlib's tab10).
JOINT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
#: Colours of F1, F2, Fs1y, Fs2y and the friction margin.
FORCE_COLORS = ("#1f77b4", "#d62728", "#17becf", "#e377c2", "#2ca02c")
FORCE_FIELDS = ("F1_N", "F2_N", "Fs1y_N", "Fs2y_N", "friction_margin_N")


def _title(text: str) -> dict:
    return {"foxglovePanelTitle": text}


def _field(topic: str, fields: Sequence[str], name: str) -> str:
    """Message path of field ``name`` of a labelled vector (``topic.data[i]``)."""
    return f"{topic}.data[{list(fields).index(name)}]"


def _plot(title: str, series: list[tuple[str, str, str, str]], unit: str) -> dict:
    paths = [
        {"value": v, "label": label, "color": c, "enabled": True, "timestampMethod": stamp}
        for v, label, c, stamp in series
    ]
    return {
        **_title(title),
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
        "yAxisLabel": unit,
    }


def _split(first, second, direction: str, percent: float) -> dict:
    return {"first": first, "second": second, "direction": direction, "splitPercentage": percent}


def layout(namespace: str = "/") -> dict:
    """The layout (Foxglove's JSON) for a bag of a graph in ``namespace``."""
    t = lambda topic: names.resolve(topic, namespace)  # noqa: E731
    errors = [
        (
            _field(t(names.terms_topic(j)), layouts.TERMS_FIELDS, "e_rad"),
            f"e {j}",
            c,
            "receiveTime",
        )
        for j, c in zip(JOINT_NAMES, JOINT_COLORS)
    ]
    torques = [
        (f"{t(names.command_topic(j))}.effort[0]", f"u {j}", c, "headerStamp")
        for j, c in zip(JOINT_NAMES, JOINT_COLORS)
    ]
    forces = [
        (_field(t(names.INTERACTION_TOPIC), layouts.INTERACTION_FIELDS, f), f, c, "receiveTime")
        for f, c in zip(FORCE_FIELDS, FORCE_COLORS)
    ]
    markers = t(names.MARKERS_TOPIC)
    config = {
        "3D!markers": {
            **_title(f"robot ({markers}, frame {FRAME_ID})"),
            "cameraState": {
                "perspective": False,
                "distance": 3.5,
                "phi": 0.0,
                "thetaOffset": 0.0,
                "target": [0.0, 0.6, 0.0],
                "targetOffset": [0.0, 0.0, 0.0],
                "targetOrientation": [0.0, 0.0, 0.0, 1.0],
                "fovy": 45,
                "near": 0.01,
                "far": 100,
            },
            "followMode": "follow-none",
            "followTf": FRAME_ID,
            "scene": {"enableStats": False},
            "transforms": {},
            "topics": {markers: {"visible": True}},
            "layers": {
                "grid": {
                    "visible": True,
                    "layerId": "foxglove.Grid",
                    "frameId": FRAME_ID,
                    "size": 4,
                    "divisions": 40,
                    "position": [0.0, 0.6, -0.01],
                    "rotation": [0.0, 0.0, 0.0],
                    "order": 1,
                }
            },
            "publish": {"type": "point"},
            "imageMode": {},
        },
        "Plot!errors": _plot("joint errors e = q_ref - q (rad)", errors, "rad"),
        "Plot!torques": _plot("control torques u (N m)", torques, "N m"),
        "Plot!forces": _plot("interaction forces and friction margin (N)", forces, "N"),
        "RawMessages!events": {
            **_title("plant events"),
            "topicPath": f"{t(names.EVENTS_TOPIC)}.data",
            "diffEnabled": False,
            "diffMethod": "custom",
            "diffTopicPath": "",
            "showFullMessageForDiff": False,
        },
    }
    plots = _split(
        "Plot!errors", _split("Plot!torques", "Plot!forces", "column", 50.0), "column", 33.3
    )
    tree = _split(_split("3D!markers", "RawMessages!events", "column", 75.0), plots, "row", 55.0)
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 0.2},
        "layout": tree,
    }


def layout_topics(namespace: str = "/") -> tuple[str, ...]:
    """The topics the layout's panels read (fully qualified): what Foxglove subscribes to when it
    shows the layout on a live connection."""
    t = lambda topic: names.resolve(topic, namespace)  # noqa: E731
    per_joint = [f(j) for j in JOINT_NAMES for f in (names.terms_topic, names.command_topic)]
    fixed = (names.INTERACTION_TOPIC, names.MARKERS_TOPIC, names.EVENTS_TOPIC)
    return tuple(t(x) for x in (*per_joint, *fixed))


def layout_text(namespace: str = "/") -> str:
    return json.dumps(layout(namespace), indent=2) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m dualarm_recording.foxglove", description=__doc__)
    p.add_argument("--namespace", default="/", help="the graph's ROS namespace (default /)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path, metavar="FILE", help="write the layout to FILE")
    g.add_argument("--check", type=Path, metavar="FILE", help="exit 1 unless FILE is up to date")
    a = p.parse_args(argv)
    text = layout_text(a.namespace)
    if a.write:
        a.write.parent.mkdir(parents=True, exist_ok=True)
        a.write.write_text(text)
        print(a.write)
        return 0
    if not a.check.is_file() or a.check.read_text() != text:
        print(
            f"{a.check}: out of date; run python -m dualarm_recording.foxglove --write {a.check}"
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
