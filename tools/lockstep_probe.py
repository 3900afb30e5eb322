"""A no-compute lockstep probe of the graph's shape: the floor of a lockstep step. Not a test.

    python -m tools.lockstep_probe [--composed] [--steps 4000] [--domain-id D]

The same nodes, topics, message types and sizes as a lockstep run (docs/interfaces.md) -- a plant
publishing ``joint_states`` and ``plant/interaction`` (and ``/clock`` every 10 steps), four
controllers answering with ``fuzzy/<joint>/command`` and ``fuzzy/<joint>/terms``, a disturbance
node with ``disturbance/torques`` and ``disturbance/components``, a trajectory node with one
``reference/joint_states`` per state, and a collector subscribed to the 13 data topics -- but every
callback only takes the serialized message and publishes a pre-built one: no parsing, no numerics.
The plant publishes state k + 1 once the four commands and the disturbance of step k are in, on
the same executor (EventsExecutor) and QoS as the real nodes. What is left is rclpy, the executor
and DDS: the floor the real graph's steps per second are compared with in ``make bench``.

Composed: every node in this process on one executor. Separate: each node its own process (this
module with ``--role``). Prints one JSON line ``{"steps", "wall_s", "steps_per_s"}``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

STEPS = 4000
ROLES = ("collector", "trajectory", "disturbance", "c0", "c1", "c2", "c3", "plant")


def _nodes(role_names, steps: int, context=None):
    """The probe nodes of ``role_names`` (rclpy must be initialised)."""
    import rclpy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from dualarm_msgs_util.conversions import JointStateCodec, clock_msg, labelled_msg
    from dualarm_msgs_util.layouts import DISTURBANCE_FIELDS, INTERACTION_FIELDS, TERMS_FIELDS
    from dualarm_msgs_util.names import (
        CLOCK_TOPIC,
        DISTURBANCE_COMPONENTS_TOPIC,
        DISTURBANCE_TORQUES_TOPIC,
        INTERACTION_TOPIC,
        JOINT_NAMES,
        JOINT_STATES_TOPIC,
        REFERENCE_TOPIC,
        command_topic,
        terms_topic,
    )
    from dualarm_msgs_util.qos import CLOCK_QOS, DATA_QOS
    from rclpy.serialization import serialize_message

    four = JointStateCodec(JOINT_NAMES)
    state = four.encode(0, [0.1] * 4, [0.2] * 4, [0.3] * 4)

    def fma(fields):
        return serialize_message(labelled_msg(fields, [0.5] * len(fields)))

    out = {}
    for role in role_names:
        node = rclpy.create_node(f"probe_{role}", context=context)
        out[role] = node
        if role == "plant":
            pubs = {
                "js": node.create_publisher(JointState, JOINT_STATES_TOPIC, DATA_QOS),
                "inter": node.create_publisher(Float64MultiArray, INTERACTION_TOPIC, DATA_QOS),
                "clock": node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS),
            }
            inter = fma(INTERACTION_FIELDS)
            st = {"k": -1, "got": 0, "t0": None, "t1": None}
            node.probe = st

            def publish_state(pubs=pubs, st=st, inter=inter):
                st["k"] += 1
                st["got"] = 0
                if st["k"] % 10 == 0:
                    pubs["clock"].publish(clock_msg(st["k"] * 1_000_000))
                pubs["js"].publish(state)

            def answer(_buf, st=st, pubs=pubs, inter=inter, publish_state=publish_state):
                st["got"] += 1
                if st["got"] == 5:
                    pubs["inter"].publish(inter)
                    if st["k"] == 100:
                        st["t0"] = time.monotonic()
                    if st["k"] >= steps + 100:
                        st["t1"] = time.monotonic()
                        return
                    publish_state()

            node.probe_start = publish_state
            for j in JOINT_NAMES:
                node.create_subscription(JointState, command_topic(j), answer, DATA_QOS, raw=True)
            node.create_subscription(
                JointState, DISTURBANCE_TORQUES_TOPIC, answer, DATA_QOS, raw=True
            )
        elif role in ("c0", "c1", "c2", "c3"):
            j = JOINT_NAMES[int(role[1])]
            cmd = JointStateCodec([j]).encode(0, None, None, [1.0])
            terms = fma(TERMS_FIELDS)
            pc = node.create_publisher(JointState, command_topic(j), DATA_QOS)
            pt = node.create_publisher(Float64MultiArray, terms_topic(j), DATA_QOS)

            def on_state(_buf, pc=pc, pt=pt, cmd=cmd, terms=terms):
                pc.publish(cmd)
                pt.publish(terms)

            node.create_subscription(JointState, JOINT_STATES_TOPIC, on_state, DATA_QOS, raw=True)
            node.create_subscription(
                JointState, REFERENCE_TOPIC, lambda _b: None, DATA_QOS, raw=True
            )
        elif role == "disturbance":
            tq = four.encode(0, None, None, [0.0] * 4)
            comp = fma(DISTURBANCE_FIELDS)
            ptq = node.create_publisher(JointState, DISTURBANCE_TORQUES_TOPIC, DATA_QOS)
            pcomp = node.create_publisher(
                Float64MultiArray, DISTURBANCE_COMPONENTS_TOPIC, DATA_QOS
            )

            def on_state(_buf, ptq=ptq, pcomp=pcomp, tq=tq, comp=comp):
                ptq.publish(tq)
                pcomp.publish(comp)

            node.create_subscription(JointState, JOINT_STATES_TOPIC, on_state, DATA_QOS, raw=True)
        elif role == "trajectory":
            pref = node.create_publisher(JointState, REFERENCE_TOPIC, DATA_QOS)

            def on_state(_buf, pref=pref):
                pref.publish(state)

            node.create_subscription(JointState, JOINT_STATES_TOPIC, on_state, DATA_QOS, raw=True)
        elif role == "collector":
            topics = [(JointState, JOINT_STATES_TOPIC), (JointState, REFERENCE_TOPIC)]
            topics += [(JointState, command_topic(j)) for j in JOINT_NAMES]
            topics += [(Float64MultiArray, terms_topic(j)) for j in JOINT_NAMES]
            topics += [
                (Float64MultiArray, DISTURBANCE_COMPONENTS_TOPIC),
                (Float64MultiArray, INTERACTION_TOPIC),
            ]
            for typ, t in topics:
                node.create_subscription(typ, t, lambda _b: None, DATA_QOS, raw=True)
    return out


def _wait_matched(node, n_subs: int, timeout_s: float = 30.0) -> None:
    from dualarm_msgs_util.names import JOINT_STATES_TOPIC

    t0 = time.monotonic()
    while node.count_subscribers(JOINT_STATES_TOPIC) < n_subs:
        if time.monotonic() - t0 > timeout_s:
            raise RuntimeError("probe graph not connected")
        time.sleep(0.05)
    time.sleep(1.0)  # the endpoints match a moment after the graph shows them


def run_role(role: str, steps: int) -> int:
    import rclpy

    from dualarm_msgs_util.runtime import make_executor

    rclpy.init(args=[])
    nodes = _nodes([role], steps)
    ex = make_executor()
    for n in nodes.values():
        ex.add_node(n)
    plant = nodes.get("plant")
    try:
        if plant is not None:
            _wait_matched(plant, 7)
            plant.probe_start()
            while plant.probe["t1"] is None:
                ex.spin_once(timeout_sec=0.1)
            st = plant.probe
            wall = st["t1"] - st["t0"]
            print(json.dumps({"steps": steps, "wall_s": wall, "steps_per_s": steps / wall}))
        else:
            while True:
                ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown()
        rclpy.try_shutdown()
    return 0


def run_composed(steps: int) -> dict:
    import rclpy

    from dualarm_msgs_util.runtime import make_executor

    rclpy.init(args=[])
    nodes = _nodes(ROLES, steps)
    ex = make_executor()
    for n in nodes.values():
        ex.add_node(n)
    plant = nodes["plant"]
    t_end = time.monotonic() + 60.0
    while plant.count_subscribers("joint_states") < 7 and time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.05)
    plant.probe_start()
    while plant.probe["t1"] is None:
        ex.spin_once(timeout_sec=0.1)
    st = plant.probe
    ex.shutdown()
    rclpy.try_shutdown()
    wall = st["t1"] - st["t0"]
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall}


def run_separate(steps: int, env: dict) -> dict:
    procs = []
    try:
        for role in ROLES[:-1]:
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "tools.lockstep_probe", "--role", role],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    start_new_session=True,
                )
            )
        plant = subprocess.run(
            [sys.executable, "-m", "tools.lockstep_probe", "--role", "plant"]
            + ["--steps", str(steps)],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        return json.loads(plant.stdout.strip().splitlines()[-1])
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--composed", action="store_true")
    ap.add_argument("--steps", type=int, default=STEPS)
    ap.add_argument("--role", choices=ROLES)
    ap.add_argument("--domain-id", type=int, default=None)
    a = ap.parse_args(argv)
    if a.role is not None:
        return run_role(a.role, a.steps)
    from dualarm_msgs_util.dds import graph_env

    env = graph_env(a.domain_id if a.domain_id is not None else 150 + os.getpid() % 50)
    if a.composed:
        os.environ.update(env)
        res = run_composed(a.steps)
    else:
        res = run_separate(a.steps, env)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
