"""``fuzzy_controller_node``: one joint's PI+PD (or PD-only) fuzzy controller as a ROS 2 node.

    fuzzy_controller_node --ros-args -r __node:=arm1_joint1_controller \
        --params-file params/controllers.yaml --params-file params/scenarios/paper.yaml -p
        joint:=arm1_joint1

One process per joint (parameter ``joint``). Subscribes to ``joint_states`` (s_k) and
``reference/joint_states`` (r_k), matches them by stamp, and for each step k runs
:meth:`FuzzyJointController.step` once with e = q_ref - q, de = dq_ref - dq, u_ff = the
reference's effort. Publishes ``fuzzy/<joint>/command`` (name [joint], effort [u] N m, stamped
with the state it answers) and, while anyone subscribes, ``fuzzy/<joint>/terms`` (u_pd, u_pi,
u_ff, e, de). A state seen again (the plant resends it) is answered again from the cache, never
stepped twice; older states are counted as stale.

``state_policy: latest`` (realtime and hardware runs): the state is read keep-last 1, so the node
always answers the newest state; one overtaken before it was answered is dropped and counted
(``dropped_states``), never answered late. States and references are read from their serialized
bytes (``JointStateCodec``) and the command is published as bytes: a fraction of the cost of
Python message objects at 1 kHz.
"""

from __future__ import annotations

import sys

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import JointStateCodec, LabelledCodec, MessageError, step_of_ns
from dualarm_msgs_util.layouts import TERMS_FIELDS
from dualarm_msgs_util.params import ParamError
from dualarm_msgs_util.names import (
    CONTROLLER_NODES,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    command_topic,
    joint_index,
    terms_topic,
)
from dualarm_msgs_util.qos import DATA_QOS, LATEST_QOS
from dualarm_msgs_util.robot import TaskParams
from dualarm_msgs_util.runtime import GraphNode, StateResponder, main_for
from dualarm_msgs_util.timing import stamp_ns, step_time

from .controller import FuzzyJointController
from .params import CONTROLLER_NODE_SCHEMA, ControllerParams


class FuzzyControllerNode(StateResponder, GraphNode):
    SCHEMA = CONTROLLER_NODE_SCHEMA
    ROLE = "controller"
    DEFAULT_NAME = CONTROLLER_NODES[0]

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        self.task = TaskParams.from_values(v)
        self.dt, self.n = self.task.dt, self.task.n_steps
        params = ControllerParams.from_values(v)
        self.joint = params.joint
        self.j = joint_index(self.joint)
        name = self.get_name()
        if name in CONTROLLER_NODES and CONTROLLER_NODES.index(name) != self.j:
            raise ParamError(
                f"{name}.joint = {self.joint!r}: node {name!r} drives "
                f"{JOINT_NAMES[CONTROLLER_NODES.index(name)]!r}"
            )
        self.ctrl = FuzzyJointController(params)
        self.ctrl.reset()
        self.max_pending = v["max_pending_steps"]
        self._w = JointStateCodec([self.joint])
        self._in = JointStateCodec(JOINT_NAMES)
        self._terms = LabelledCodec(TERMS_FIELDS)
        self.pub_cmd = self.create_publisher(JointState, command_topic(self.joint), DATA_QOS)
        self.pub_terms = self.create_publisher(
            Float64MultiArray, terms_topic(self.joint), DATA_QOS
        )
        self.latest = v["state_policy"] == "latest"
        self.create_subscription(
            JointState,
            JOINT_STATES_TOPIC,
            self._on_state,
            LATEST_QOS if self.latest else DATA_QOS,
            raw=True,
        )
        self.create_subscription(
            JointState, REFERENCE_TOPIC, self._on_reference, DATA_QOS, raw=True
        )
        self.states: dict[int, tuple[float, float]] = {}
        self.refs: dict[int, tuple[float, float, float]] = {}
        self.counts = {
            "answered": 0,
            "stale": 0,
            "skipped": 0,
            "reanswered": 0,
            "dropped_states": 0,
        }
        self._newest_k = -1
        self.get_logger().info(
            f"{params.controller_type} controller of {self.joint}, dt {self.dt:g} s"
        )

    def _on_state(self, buf: bytes) -> None:
        try:
            ns, q, dq, _ = self._in.decode(buf, ("position", "velocity"))
            k = step_of_ns(ns, self.dt)
            if k > self.n:  # never answered: a stamp past t_end is not of this run
                raise MessageError("future", f"step {k} is past the last step {self.n}")
        except MessageError as exc:
            self.reject(JOINT_STATES_TOPIC, exc)
            return
        if self.answered_before(k):
            return
        if self.latest:
            if self._newest_k >= 0 and k > self._newest_k + 1:
                self.counts["dropped_states"] += k - self._newest_k - 1
            self._newest_k = max(self._newest_k, k)
            if self.states:  # a state still waiting for its reference is overtaken
                self.counts["dropped_states"] += len(self.states)
                self.states.clear()
        self.states[k] = (q[self.j], dq[self.j])
        self._try(k)

    def _on_reference(self, buf: bytes) -> None:
        try:
            ns, qr, dqr, ff = self._in.decode(buf, ("position", "velocity", "effort"))
            k = step_of_ns(ns, self.dt)
            if k > self.n:  # never answered: a stamp past t_end is not of this run
                raise MessageError("future", f"step {k} is past the last step {self.n}")
        except MessageError as exc:
            self.reject(REFERENCE_TOPIC, exc)
            return
        if k <= self.last_k or k in self.refs:
            return  # already used, or sent again after a resend
        self.refs[k] = (qr[self.j], dqr[self.j], ff[self.j])
        if len(self.refs) > self.max_pending:
            del self.refs[min(self.refs)]
            self.counts["skipped"] += 1
        if k in self.states:
            self._try(k)

    def _try(self, k: int) -> None:
        if k not in self.states or k not in self.refs:
            if len(self.states) > self.max_pending:
                del self.states[min(self.states)]
                self.counts["skipped"] += 1
            return
        q, dq = self.states.pop(k)
        q_ref, dq_ref, ff = self.refs.pop(k)
        # states older than k that never got their reference are given up (realtime only)
        for old in [kk for kk in self.states if kk < k]:
            del self.states[old]
            self.counts["skipped"] += 1
        for old in [kk for kk in self.refs if kk < k]:
            del self.refs[old]
        e = q_ref - q
        de = dq_ref - dq
        out = self.ctrl.step(e, de, ff)
        self.answer(k, out.u, [step_time(k, self.dt), out.u_pd, out.u_pi, out.u_ff, e, de])
        if k == self.n:
            self.publish_diagnostics(stamp_ns(k, self.dt), message="run complete", final=True)

    def _publish(self, k: int, u: float, terms) -> None:
        ns = stamp_ns(k, self.dt)
        self.send(self.pub_cmd, self._w.encode(ns, effort=(u,)))
        # The terms are for the record: built while someone subscribes (the collector, a
        # recorder, ros2 topic echo), not at all otherwise.
        if not self.wanted(self.pub_terms):
            return
        self.send(self.pub_terms, self._terms.encode(terms))

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        lim = self.ctrl.effort_limit
        d.update(
            {
                "joint": self.joint,
                "last_step": self.last_k,
                "state_policy": "latest" if self.latest else "every",
                "effort_limit_N_m": lim if lim != float("inf") else None,
                "saturated_samples": self.ctrl.saturated_samples,
                "windup_held_samples": self.ctrl.windup_held_samples,
                **self.counts,
            }
        )
        return d


def main(argv=None) -> int:
    return main_for(FuzzyControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
