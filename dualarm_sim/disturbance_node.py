"""``disturbance_node``: the disturbance torques (``dualarm_sim.disturbances``) as a ROS 2 node.

    disturbance_node --ros-args --params-file params/robot.yaml --params-file
    params/disturbances.yaml \
                     --params-file params/scenarios/paper.yaml

On each state s_k (``/joint_states``) it runs :meth:`DisturbanceGenerator.step` once (the elastic
element needs the arm state; the noise is a function of (seed, k)) and publishes
``/disturbance/torques`` (effort = noise + elastic, N m, stamped with the state it answers) and
``/disturbance/components`` (noise and elastic per joint). A state seen again is answered again
from the cache; older states are counted as stale.
"""

from __future__ import annotations

import sys

import numpy as np

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from dualarm_msgs_util.conversions import JointStateCodec, LabelledCodec, MessageError, step_of_ns
from dualarm_msgs_util.layouts import DISTURBANCE_FIELDS
from dualarm_msgs_util.names import (
    DISTURBANCE_COMPONENTS_TOPIC,
    DISTURBANCE_NODE,
    DISTURBANCE_TORQUES_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
)
from dualarm_msgs_util.qos import DATA_QOS
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.runtime import GraphNode, StateResponder, main_for
from dualarm_msgs_util.timing import stamp_ns, step_time

from .disturbances import DISTURBANCE_NODE_SCHEMA, DisturbanceGenerator, DisturbanceParams


class DisturbanceNode(StateResponder, GraphNode):
    SCHEMA = DISTURBANCE_NODE_SCHEMA
    ROLE = "disturbance"
    DEFAULT_NAME = DISTURBANCE_NODE

    def __init__(self, ros_args=(), *, context=None):
        super().__init__(ros_args, context=context)
        v = self.values
        self.task = TaskParams.from_values(v)
        self.dt, self.n = self.task.dt, self.task.n_steps
        self.gen = DisturbanceGenerator(
            RobotParams.from_values(v), self.task, DisturbanceParams.from_values(v)
        )
        self.gen.reset()
        self._w = JointStateCodec(JOINT_NAMES)
        self._comp = LabelledCodec(DISTURBANCE_FIELDS)
        self.pub_torques = self.create_publisher(JointState, DISTURBANCE_TORQUES_TOPIC, DATA_QOS)
        self.pub_components = self.create_publisher(
            Float64MultiArray, DISTURBANCE_COMPONENTS_TOPIC, DATA_QOS
        )
        self.create_subscription(
            JointState, JOINT_STATES_TOPIC, self._on_state, DATA_QOS, raw=True
        )
        self.counts = {"answered": 0, "stale": 0, "reanswered": 0}

    def _on_state(self, buf: bytes) -> None:
        try:
            ns, q, dq, _ = self._w.decode(buf, ("position", "velocity"))
            k = step_of_ns(ns, self.dt)
            if k > self.n:  # never answered: a stamp past t_end is not of this run
                raise MessageError("future", f"step {k} is past the last step {self.n}")
        except MessageError as exc:
            self.reject(JOINT_STATES_TOPIC, exc)
            return
        if self.answered_before(k):
            return
        d = self.gen.step(k, np.array(q), np.array(dq))
        self.answer(k, d.total, [step_time(k, self.dt), *d.noise, *d.elastic])
        if k == self.n:
            self.publish_diagnostics(stamp_ns(k, self.dt), message="run complete", final=True)

    def _publish(self, k: int, total, components) -> None:
        self.send(self.pub_torques, self._w.encode(stamp_ns(k, self.dt), effort=total))
        if not self.wanted(self.pub_components):  # for the record only: built when someone listens
            return
        self.send(self.pub_components, self._comp.encode(components))

    def diagnostics(self) -> dict:
        d = super().diagnostics()
        d.update({"last_step": self.last_k, **self.counts})
        return d


def main(argv=None) -> int:
    return main_for(DisturbanceNode, argv)


if __name__ == "__main__":
    sys.exit(main())
