"""``trajectory_node``: the joint references (``dualarm_trajectory.reference``) as a ROS 2 node.

    trajectory_node --ros-args --params-file params/robot.yaml --params-file
    params/trajectory.yaml \
                    --params-file params/scenarios/paper.yaml

Publishes ``/reference/joint_states`` (position q_ref rad, velocity dq_ref rad/s, effort = grip
feed-forward N m, stamped with the time t_k it is the reference for). The reference depends only on
time, so it is not a hop of the control loop: on the state of step k (``/joint_states``) the node
makes sure the references of steps k .. k+lookahead_steps are out, sending them in batches (when
fewer than lookahead_steps/2 steps are left ahead). A state seen again (the plant resends after a
lost message) makes it send k .. k+lookahead again; the controllers keep one reference per stamp.

The task is checked (``TrajectoryGenerator.check``) at start-up: a task out of reach stops the node
with the error.
"""

from __future__ import annotations

import sys

from sensor_msgs.msg import JointState

from dualarm_msgs_util.conversions import JointStateCodec, MessageError, step_of_ns
from dualarm_msgs_util.names import (
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    TRAJECTORY_NODE,
)
from dualarm_msgs_util.qos import DATA_QOS, LATEST_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import GraphNode, main_for
from dualarm_msgs_util.timing import stamp_ns, step_time

from .params import TRAJECTORY_NODE_SCHEMA, TrajectoryParams
from .reference import TrajectoryGenerator


class TrajectoryNode(GraphNode):
    SCHEMA = TRAJECTORY_NODE_SCHEMA
    ROLE = "trajectory"
    DEFAULT_NAME = TRAJECTORY_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        self.task = TaskParams.from_values(v)
        self.gen = TrajectoryGenerator(
            RobotParams.from_values(v), self.task, TrajectoryParams.from_values(v)
        )
        self.gen.check()
        self.dt, self.n = self.task.dt, self.task.n_steps
        self.lookahead = v["lookahead_steps"]
        self._w = JointStateCodec(JOINT_NAMES)
        self.pub = self.create_publisher(JointState, REFERENCE_TOPIC, DATA_QOS)
        latest = v["state_policy"] == "latest"
        self.create_subscription(
            JointState,
            JOINT_STATES_TOPIC,
            self._on_state,
            LATEST_QOS if latest else DATA_QOS,
            raw=True,
        )
        self.sent_upto = -1  # highest step whose reference was published
        self.last_state = -1
        self.published = 0
        # The reference depends on time only: the messages of the first PRECOMPUTE_STEPS steps
        # are serialized before the run, so no sample is computed while the loop runs.
        self._refs: dict[int, bytes] = {}
        for k in range(min(self.n, self.PRECOMPUTE_STEPS) + 1):
            self._refs[k] = self._reference_bytes(k)

    #: Steps whose reference message is computed at start-up (the rest as the run gets there).
    PRECOMPUTE_STEPS = 20000

    def _reference_bytes(self, k: int) -> bytes:
        r = self.gen.sample(step_time(k, self.dt))
        return self._w.encode(stamp_ns(k, self.dt), r.q, r.dq, r.tau_ff)

    def publish_reference(self, k: int) -> None:
        msg = self._refs.get(k)
        self.send(self.pub, msg if msg is not None else self._reference_bytes(k))
        self.published += 1

    def _on_state(self, buf: bytes) -> None:
        try:
            ns, _, _, _ = self._w.decode(buf, ())
            k = step_of_ns(ns, self.dt)
        except MessageError as exc:
            self.reject(JOINT_STATES_TOPIC, exc)
            return
        if k > self.n:
            self.reject(
                JOINT_STATES_TOPIC,
                MessageError("stamp", f"step {k} is beyond t_end (step {self.n})"),
            )
            return
        if k <= self.last_state:
            first = k  # a resend: send k .. again
        elif self.sent_upto - k > self.lookahead // 2:
            first = None  # enough references are out
        else:
            first = max(k, self.sent_upto + 1)
        if first is not None:
            last = min(k + self.lookahead, self.n)
            for kk in range(first, last + 1):
                self.publish_reference(kk)
            self.sent_upto = max(self.sent_upto, last)
        if k == self.n and self.last_state < self.n:
            self.publish_diagnostics(
                stamp_ns(k, self.dt), message="reference complete", final=True
            )
        self.last_state = max(self.last_state, k)

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d.update({"published": self.published, "sent_upto": self.sent_upto})
        return d


def main(argv=None) -> int:
    return main_for(TrajectoryNode, argv)


if __name__ == "__main__":
    sys.exit(main())
