"""``grip_controller_node``: the grip-force controller (``grip_control.GripController``) as a node.

    grip_controller_node --ros-args --params-file params/robot.yaml \
        --params-file params/controllers.yaml --params-file params/scenarios/paper.yaml

Subscribes to ``joint_states`` (s_k) and the two tips' force/torque sensors ``arm1/tip_wrench``
and ``arm2/tip_wrench`` (``geometry_msgs/WrenchStamped`` in the tip frames, stamped t_k: what was
measured over the period that ended at t_k), matches the three by stamp, and for each step k runs
:meth:`GripController.step` once with s_k's joint angles, the load's reference acceleration at
t_k (Eqs. 29-30: a function of time only, so the node evaluates it itself rather than waiting for
a fourth message) and the wrenches turned into world axes. Publishes ``grip/torques`` (the
internal-force torques J_1^T h_1 + J_2^T h_2, N m, in ``JOINT_NAMES`` order, stamped with the state
they answer; the plant adds them to the joint commands when ``grip_torques_enabled`` is set and
waits for them in lockstep) and, while anyone subscribes, ``grip/terms`` (F_req, F_des, sensed
squeeze and shear, commanded f and s, N). A state seen again (a resend) is answered again from the
cache, never stepped twice.

The sensor delay is honest: the answer to s_k uses the wrenches published with s_k, i.e. forces up
to t_k, never those that this answer will cause. With ``command_decoupling_gain`` > 0 the node also
subscribes to the four joint commands ``fuzzy/<joint>/command`` and answers s_k once the four that
answer s_k are in: it takes out the internal wrench that the rigid closed-chain model predicts for
them (a model's prediction, not a measurement).
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import (
    JointStateCodec,
    LabelledCodec,
    MessageError,
    ns_of,
    read_wrench,
    step_of_ns,
)
from dualarm_msgs_util.layouts import GRIP_TERMS_FIELDS
from dualarm_msgs_util.names import (
    GRIP_NODE,
    GRIP_TERMS_TOPIC,
    GRIP_TORQUES_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    TIP_FRAMES,
    TIP_WRENCH_TOPICS,
    command_topic,
)
from dualarm_msgs_util.qos import DATA_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import GraphNode, StateResponder, main_for
from dualarm_msgs_util.timing import stamp_ns, step_time

from .grip_control import GripController, sensor_to_world
from .params import GRIP_NODE_SCHEMA, GripParams


class GripControllerNode(StateResponder, GraphNode):
    SCHEMA = GRIP_NODE_SCHEMA
    ROLE = "grip"
    DEFAULT_NAME = GRIP_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        self.task = TaskParams.from_values(v)
        self.dt, self.n = self.task.dt, self.task.n_steps
        self.ctrl = GripController(
            RobotParams.from_values(v), self.task, GripParams.from_values(v)
        )
        self.ctrl.reset()
        self.max_pending = v["max_pending_steps"]
        self._js = JointStateCodec(JOINT_NAMES)
        self._terms = LabelledCodec(GRIP_TERMS_FIELDS)
        self.pub_torques = self.create_publisher(JointState, GRIP_TORQUES_TOPIC, DATA_QOS)
        self.pub_terms = self.create_publisher(Float64MultiArray, GRIP_TERMS_TOPIC, DATA_QOS)
        self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_state, DATA_QOS, raw=True
        )
        for i, topic in enumerate(TIP_WRENCH_TOPICS):
            self.create_subscription(
                WrenchStamped, topic, lambda m, i=i: self._on_wrench(i, m), DATA_QOS
            )
        #: with command decoupling, each answer also waits for the four joint commands of its state
        self.decoupling = self.ctrl.params.decoupling_gain > 0.0
        self._state_fields = ("position", "velocity") if self.decoupling else ("position",)
        if self.decoupling:
            self._cmd_codecs = [JointStateCodec([j]) for j in JOINT_NAMES]
            for j, joint in enumerate(JOINT_NAMES):
                self.create_subscription(
                    JointState,
                    command_topic(joint),
                    lambda m, j=j: self._on_command(j, m),
                    DATA_QOS,
                    raw=True,
                )
        self.states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.wrenches: tuple[dict[int, np.ndarray], dict[int, np.ndarray]] = ({}, {})
        self.commands: dict[int, list] = {}
        self.counts = {"answered": 0, "stale": 0, "skipped": 0, "reanswered": 0}
        self.get_logger().info(
            f"grip-force controller, dt {self.dt:g} s, squeeze target "
            f"{self.ctrl.params.safety_factor:g} x the friction cones' need"
        )

    def _step_of(self, ns: int) -> int:
        k = step_of_ns(ns, self.dt)
        if k > self.n:  # never answered: a stamp past t_end is not of this run
            raise MessageError("future", f"step {k} is past the last step {self.n}")
        return k

    def _on_state(self, buf: bytes) -> None:
        try:
            # the rates only for the decoupling's model (a state without them is fine otherwise)
            ns, q, dq, _ = self._js.decode(buf, self._state_fields)
            k = self._step_of(ns)
        except MessageError as exc:
            self.reject(JOINT_STATES_TOPIC, exc)
            return
        if self.answered_before(k):
            return
        self.states[k] = (np.array(q), np.array(dq))
        self._try(k)

    def _on_command(self, j: int, buf: bytes) -> None:
        topic = command_topic(JOINT_NAMES[j])
        try:
            ns, _, _, effort = self._cmd_codecs[j].decode(buf, ("effort",))
            k = self._step_of(ns)
        except MessageError as exc:
            self.reject(topic, exc)
            return
        if k <= self.last_k:
            return  # already used, or sent again with a resent state
        u = self.commands.setdefault(k, [None] * 4)
        if u[j] is None:
            u[j] = float(effort[0])
        if len(self.commands) > self.max_pending:
            del self.commands[min(self.commands)]
            self.counts["skipped"] += 1
        self._try(k)

    def _on_wrench(self, i: int, msg: WrenchStamped) -> None:
        try:
            w = read_wrench(msg, TIP_FRAMES[i])
            k = self._step_of(ns_of(msg.header.stamp))
        except MessageError as exc:
            self.reject(TIP_WRENCH_TOPICS[i], exc)
            return
        if k <= self.last_k or k in self.wrenches[i]:
            return  # already used, or sent again with a resent state
        self.wrenches[i][k] = w
        if len(self.wrenches[i]) > self.max_pending:
            del self.wrenches[i][min(self.wrenches[i])]
            self.counts["skipped"] += 1
        self._try(k)

    def _commands_in(self, k: int) -> bool:
        if not self.decoupling:
            return True
        u = self.commands.get(k)
        return u is not None and all(x is not None for x in u)

    def _try(self, k: int) -> None:
        if (
            k not in self.states
            or any(k not in w for w in self.wrenches)
            or not self._commands_in(k)
        ):
            if len(self.states) > self.max_pending:
                del self.states[min(self.states)]
                self.counts["skipped"] += 1
            return
        if k != self.last_k + 1:
            # The controller's PIs and noise estimate take every sample in order: a gap means a
            # state or a wrench never came (lockstep publishes every one, so it never happens).
            self.counts["skipped"] += k - self.last_k - 1
        q, dq = self.states.pop(k)
        w = np.stack([self.wrenches[0].pop(k), self.wrenches[1].pop(k)])
        u = np.array(self.commands.pop(k), dtype=float) if self.decoupling else None
        for pending in (self.states, *self.wrenches, self.commands):
            for old in [kk for kk in pending if kk < k]:
                del pending[old]
        g = self.ctrl.step(k, q, self.ctrl.load_acc(k), sensor_to_world(w, q), dq, u)
        terms = [
            step_time(k, self.dt),
            g.squeeze_req,
            g.squeeze_des,
            g.squeeze,
            g.shear,
            g.squeeze_cmd,
            g.shear_cmd,
        ]
        self.answer(k, g.tau, terms)
        if k == self.n:
            self.publish_diagnostics(stamp_ns(k, self.dt), message="run complete", final=True)

    def _publish(self, k: int, tau, terms) -> None:
        self.send(self.pub_torques, self._js.encode(stamp_ns(k, self.dt), effort=tau))
        if not self.wanted(self.pub_terms):  # for the record only: built when someone listens
            return
        self.send(self.pub_terms, self._terms.encode(terms))

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d.update({"last_step": self.last_k, **self.counts})
        return d


def main(argv=None) -> int:
    return main_for(GripControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
