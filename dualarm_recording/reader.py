"""Reading a run's bag back: its messages decoded (rosbags), and the run's time series rebuilt
from them (the columns of docs/architecture.md, as the engines write them). No rclpy."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from dualarm_engine.timeseries import COLUMNS
from dualarm_msgs_util import layouts, names
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import RobotParams, TaskParams


class BagReadError(ValueError):
    """A bag that cannot give what was asked of it (names the bag and what is missing)."""


def header_stamp_ns(stamp) -> int:
    """A ROS time (``sec``, ``nanosec``) in ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def vector_fields(msg, default: Sequence[str]) -> list[str]:
    """Field names of a labelled Float64MultiArray (its layout label, else ``default``)."""
    dims = getattr(msg.layout, "dim", None) or []
    if dims and dims[0].label:
        return dims[0].label.split(",")
    return list(default)


def read_bag(bag: str | Path) -> tuple[dict[str, list], list[dict]]:
    """{topic: [(log_time_ns, message)]} and the events (``plant/events``) of a rosbag2 bag; topics
    by the graph's relative names (:data:`dualarm_msgs_util.names`)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    msgs: dict[str, list] = {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t_ns, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append((t_ns, reader.deserialize(raw, conn.msgtype)))
    # Keyed by the graph's relative names, whatever namespace the run had (dualarm-run
    # --namespace).
    ns = names.namespace_of(msgs)
    msgs = {names.relative_to(t, ns): v for t, v in msgs.items()}
    events = [json.loads(m.data) for _t, m in msgs.get(names.EVENTS_TOPIC, [])]
    return msgs, events


def series_from_bag(
    bag: str | Path, robot: RobotParams, task: TaskParams
) -> tuple[dict[str, np.ndarray], list[dict]]:
    """The time series (columns of docs/architecture.md) and events rebuilt from a bag.

    Messages are matched by step k = round(stamp / dt) (header stamp, or the ``stamp_s`` field of a
    labelled vector); a row is kept for every k present on every data topic of the bag (so a bag
    cut
    short by an interrupted run gives the steps it completed). Tips come from forward kinematics of
    q, the load reference from Eqs. 29-30. Columns of topics absent from the bag are NaN.
    ``/joint_states`` effort = applied torque; ``/reference/joint_states`` effort = grip
    feed-forward.
    """
    from dualarm_model.kinematics import fk
    from dualarm_model.load_reference import LoadReference

    msgs, events = read_bag(bag)
    dt_ns = task.dt * 1e9
    per_topic: dict[str, dict[int, dict[str, float]]] = {}

    def put(topic, k, values):
        per_topic.setdefault(topic, {})[k] = values

    def k_of(ns):
        return int(round(ns / dt_ns))

    for _t, m in msgs.get(names.JOINT_STATES_TOPIC, []):
        v = {}
        for i, j in enumerate(JOINT_NAMES):
            v[f"q_{j}"], v[f"dq_{j}"] = m.position[i], m.velocity[i]
            if len(m.effort) == 4:
                v[f"u_{j}"] = m.effort[i]
        put("state", k_of(header_stamp_ns(m.header.stamp)), v)
    for _t, m in msgs.get(names.REFERENCE_TOPIC, []):
        v = {}
        for i, j in enumerate(JOINT_NAMES):
            v[f"q_ref_{j}"], v[f"dq_ref_{j}"] = m.position[i], m.velocity[i]
            v[f"u_ff_{j}"] = m.effort[i] if len(m.effort) == 4 else 0.0
        put("reference", k_of(header_stamp_ns(m.header.stamp)), v)
    for j in JOINT_NAMES:
        for _t, m in msgs.get(names.command_topic(j), []):
            put(f"command_{j}", k_of(header_stamp_ns(m.header.stamp)), {f"u_{j}": m.effort[0]})
        rename = {
            "u_pd_N_m": f"u_pd_{j}",
            "u_pi_N_m": f"u_pi_{j}",
            "u_ff_N_m": f"u_ff_{j}",
            "e_rad": f"e_{j}",
            "de_rad_s": f"de_{j}",
        }
        for _t, m in msgs.get(names.terms_topic(j), []):
            f = vector_fields(m, layouts.TERMS_FIELDS)
            d = dict(zip(f, m.data))
            put(
                f"terms_{j}", k_of(d["stamp_s"] * 1e9), {rename[a]: d[a] for a in rename if a in d}
            )
    for _t, m in msgs.get(names.DISTURBANCE_COMPONENTS_TOPIC, []):
        d = dict(zip(vector_fields(m, layouts.DISTURBANCE_FIELDS), m.data))
        v = {}
        for j in JOINT_NAMES:
            v[f"tau_noise_{j}"], v[f"tau_elastic_{j}"] = d[f"noise_{j}_N_m"], d[f"elastic_{j}_N_m"]
        put("disturbance", k_of(d["stamp_s"] * 1e9), v)
    for _t, m in msgs.get(names.INTERACTION_TOPIC, []):
        d = dict(zip(vector_fields(m, layouts.INTERACTION_FIELDS), m.data))
        put(
            "interaction",
            k_of(d["stamp_s"] * 1e9),
            {a: d[a] for a in layouts.INTERACTION_FIELDS if a != "stamp_s"},
        )
    if "state" not in per_topic:
        raise BagReadError(
            f"{bag}: no {names.JOINT_STATES_TOPIC} messages; cannot rebuild the time series"
        )
    ks = set(per_topic["state"])
    for rows in per_topic.values():
        ks &= set(rows)
    ks = sorted(ks)
    series = {c: np.full(len(ks), np.nan) for c in COLUMNS}
    for rows in per_topic.values():
        for i, k in enumerate(ks):
            for col, val in rows[k].items():
                series[col][i] = float(val)
    series["t_s"] = np.array([k * task.dt for k in ks])
    for j in JOINT_NAMES:  # e, de when no controller terms were recorded
        if np.all(np.isnan(series[f"e_{j}"])):
            series[f"e_{j}"] = series[f"q_ref_{j}"] - series[f"q_{j}"]
            series[f"de_{j}"] = series[f"dq_ref_{j}"] - series[f"dq_{j}"]
    q = np.column_stack([series[f"q_{j}"] for j in JOINT_NAMES])
    tips = np.array(
        [np.concatenate([fk(robot, 0, r[0:2]), fk(robot, 1, r[2:4])]) for r in q]
    ).reshape(-1, 4)
    for i, col in enumerate(("tip1_x_m", "tip1_y_m", "tip2_x_m", "tip2_y_m")):
        series[col] = tips[:, i]
    lr = LoadReference(task)
    ref = np.array([lr.position(t) for t in series["t_s"]]).reshape(-1, 2)
    series["load_ref_x_m"], series["load_ref_y_m"] = ref[:, 0], ref[:, 1]
    return series, events
