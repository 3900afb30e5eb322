"""docs/foxglove/dualarm.json: up to date with its generator, and every message path in it names a
recorded topic and a real field of that topic's message type (read from the rosbags Jazzy type
store, not from our code)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

from rosbags.typesys import Stores, get_typestore

from dualarm_recording.bag import graph_topics
from dualarm_recording.foxglove import layout, layout_text
from layout import ROOT

DOC = ROOT / "docs" / "foxglove" / "dualarm.json"
PATH = re.compile(r"^(/[\w/]+)\.(\w+)(?:\[(\d+)\])?$")


def panels_in(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return panels_in(tree["first"]) + panels_in(tree["second"])


def message_paths(doc: dict) -> list[str]:
    out = []
    for cfg in doc["configById"].values():
        out += [p["value"] for p in cfg.get("paths", [])]
        if "topicPath" in cfg:
            out.append(cfg["topicPath"])
    return out


def test_the_committed_layout_is_the_generated_one():
    assert DOC.read_text() == layout_text()
    run = lambda *a: subprocess.run(  # noqa: E731
        [sys.executable, "-m", "dualarm_recording.foxglove", *a], capture_output=True, text=True
    )
    assert run("--check", str(DOC)).returncode == 0


def test_check_refuses_a_stale_layout(tmp_path):
    stale = tmp_path / "dualarm.json"
    stale.write_text(DOC.read_text().replace('"speed": 0.2', '"speed": 1.0'))
    r = subprocess.run(
        [sys.executable, "-m", "dualarm_recording.foxglove", "--check", str(stale)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "out of date" in r.stdout


def test_every_panel_is_placed_and_every_path_is_a_recorded_field():
    doc = json.loads(DOC.read_text())
    assert sorted(panels_in(doc["layout"])) == sorted(doc["configById"])
    kinds = {k.split("!")[0] for k in doc["configById"]}
    assert kinds == {"3D", "Plot", "RawMessages"}
    types = {t.name: t.msgtype for t in graph_topics()}
    store = get_typestore(Stores.ROS2_JAZZY)
    paths = message_paths(doc)
    assert len(paths) == 4 + 4 + 5 + 1
    for p in paths:
        m = PATH.match(p)
        assert m, p
        topic, fieldname = m[1], m[2]
        assert topic in types, f"{p}: {topic} is not recorded"
        fields = [f[0] for f in store.fielddefs[types[topic]][1]]
        assert fieldname in fields, f"{p}: {types[topic]} has no field {fieldname}"
    (scene,) = [c for k, c in doc["configById"].items() if k.startswith("3D!")]
    assert list(scene["topics"]) == ["/visualization/markers"]
    assert types["/visualization/markers"] == "visualization_msgs/msg/MarkerArray"
    assert scene["followTf"] == "world"


def test_a_namespaced_layout_names_the_namespaced_topics():
    doc = layout("/cell1")
    assert all(p.startswith("/cell1/") for p in message_paths(doc))
    assert list(doc["configById"]["3D!markers"]["topics"]) == ["/cell1/visualization/markers"]
