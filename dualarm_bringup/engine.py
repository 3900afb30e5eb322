"""The in-process closed loop: the same core classes the ROS nodes wrap, composed in one loop.

It is the fast path and the golden reference of the ROS graph: one control step here is exactly
"One control step" of docs/architecture.md, with the same float inputs a lockstep ROS run gives
its nodes, so both produce the same metrics to the last bit. No rclpy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from dualarm_fuzzy_control.controller import FuzzyJointController
from dualarm_fuzzy_control.grip_control import GripController, sensor_to_world
from dualarm_fuzzy_control.params import ControllerParams, GripParams
from dualarm_msgs_util.names import CONTROLLER_NODES, GRIP_NODE
from dualarm_msgs_util.params import WILDCARD, resolve_node_params
from dualarm_msgs_util.robot import RobotParams, TaskParams, TASK_SCHEMA
from dualarm_msgs_util.timing import step_time
from dualarm_sim.disturbances import DisturbanceGenerator, DisturbanceParams
from dualarm_sim.params import PlantParams
from dualarm_sim.plant import make_plant
from dualarm_trajectory.params import TrajectoryParams
from dualarm_trajectory.reference import TrajectoryGenerator

from .timeseries import GRIP_COLUMNS, TimeSeriesBuilder


def node_overrides(
    plant_model: str | None = None,
    controller: str | None = None,
    t_end: float | None = None,
    grip: bool = False,
) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides of a run (``'/**'`` for all nodes): what ``dualarm-run``
    options change. The orchestrator passes the same values as ``-p name:=value`` to each
    process. ``grip``: grip-force control on; the trajectory's open-loop grip feed-forward is
    then off (the grip controller sets the squeeze)."""
    out: dict[str, dict[str, Any]] = {}
    if grip:
        out["trajectory"] = {"grip_feedforward_enabled": False}
    if t_end is not None:
        out[WILDCARD] = {"t_end_s": float(t_end)}
    if plant_model is not None:
        out["plant"] = {"model": plant_model}
    if controller is not None:
        for n in CONTROLLER_NODES:
            out[n] = {"controller_type": controller}
    return out


def overrides_for(node: str, overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The overrides that apply to ``node``: the wildcard ones, then its own."""
    return {**overrides.get(WILDCARD, {}), **overrides.get(node, {})}


def _own(node: str, schema, overrides) -> dict[str, Any]:
    """Only the overrides that ``schema`` knows (wildcard keys belong to other nodes too)."""
    names = {s.name for s in schema}
    return {k: v for k, v in overrides_for(node, overrides).items() if k in names}


@dataclass
class Components:
    """Everything one run is made of, built from parameter files."""

    files: list[Path]
    robot: RobotParams
    task: TaskParams
    plant_params: PlantParams
    trajectory_params: TrajectoryParams
    disturbance_params: DisturbanceParams
    controller_params: list[ControllerParams]
    #: the grip-force controller's values; None: grip control off
    grip_params: GripParams | None = None

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
        grip: bool = False,
    ) -> "Components":
        """The components of a run from parameter ``files`` and per-node ``overrides``; with
        ``grip``, the grip controller's values from its node section (``grip_controller``)."""
        from dualarm_fuzzy_control.params import CONTROLLER_SCHEMA
        from dualarm_sim.disturbances import DISTURBANCE_SCHEMA
        from dualarm_sim.params import PLANT_SCHEMA
        from dualarm_trajectory.params import TRAJECTORY_SCHEMA

        ov = overrides or {}
        files = [Path(f) for f in files]
        task_values = resolve_node_params(
            files, "plant", TASK_SCHEMA, _own("plant", TASK_SCHEMA, ov), partial=True
        ).values
        return cls(
            files=files,
            robot=RobotParams.from_files(files, node="plant"),
            task=TaskParams.from_values(task_values),
            plant_params=PlantParams.from_files(
                files, node="plant", overrides=_own("plant", PLANT_SCHEMA, ov)
            ),
            trajectory_params=TrajectoryParams.from_files(
                files, node="trajectory", overrides=_own("trajectory", TRAJECTORY_SCHEMA, ov)
            ),
            disturbance_params=DisturbanceParams.from_files(
                files, node="disturbance", overrides=_own("disturbance", DISTURBANCE_SCHEMA, ov)
            ),
            controller_params=[
                ControllerParams.from_files(
                    files, node=n, overrides=_own(n, CONTROLLER_SCHEMA, ov)
                )
                for n in CONTROLLER_NODES
            ],
            grip_params=(
                GripParams.from_files(files, node=GRIP_NODE, overrides=_own_grip(ov))
                if grip
                else None
            ),
        )


def _own_grip(ov) -> dict[str, Any]:
    from dualarm_fuzzy_control.params import GRIP_SCHEMA

    return _own(GRIP_NODE, GRIP_SCHEMA, ov)


@dataclass
class EngineResult:
    """One controller's run: the time series ({column: array}), plant events (dicts), wall time
    (s)."""

    series: dict[str, np.ndarray]
    events: list[dict]
    wall_s: float
    info: dict = field(default_factory=dict)


def event_dict(ev) -> dict:
    """A plant event as ``{"t_s", "kind", "detail"}``."""
    if isinstance(ev, Mapping):
        return dict(ev)
    return {"t_s": float(ev.t), "kind": str(ev.kind), "detail": dict(ev.detail or {})}


def run_inprocess(
    comp: Components, progress: Callable[[float], None] | None = None
) -> EngineResult:
    """Run the closed loop from t = 0 to t_end in this process.

    ``progress``, when given, is called with the sim time (s) every 100 steps.
    """
    robot, task = comp.robot, comp.task
    trajectory = TrajectoryGenerator(robot, task, comp.trajectory_params)
    trajectory.check()
    plant = make_plant(robot, task, comp.plant_params)
    disturbance = DisturbanceGenerator(robot, task, comp.disturbance_params)
    controllers = [FuzzyJointController(p) for p in comp.controller_params]
    plant.reset()
    disturbance.reset()
    for c in controllers:
        c.reset()
    grip = None if comp.grip_params is None else GripController(robot, task, comp.grip_params)
    sensor = _TipSensor(plant, comp.plant_params) if grip is not None else None
    grip_rows: list[list[float]] = []
    builder = TimeSeriesBuilder(robot, task)
    events: list[dict] = []
    n = task.n_steps
    wall0 = time.perf_counter()
    for k in range(n + 1):
        t = step_time(k, task.dt)
        s = plant.state
        r = trajectory.sample(t)
        d = disturbance.step(k, s.q, s.dq)
        outs = [
            controllers[j].step(r.q[j] - s.q[j], r.dq[j] - s.dq[j], r.tau_ff[j]) for j in range(4)
        ]
        u = np.array([o.u for o in outs])
        tau_c = u
        if grip is not None:
            g = grip.step(k, s.q, r.load_acc, sensor.read(k, s.q))
            tau_c = u + g.tau
            grip_rows.append([*g.tau, g.squeeze_req, g.squeeze_des, g.squeeze, g.shear])
        inter = plant.interaction(tau_c, d.total)
        builder.add_row(
            k,
            q=s.q,
            dq=s.dq,
            q_ref=r.q,
            dq_ref=r.dq,
            u=u,
            u_pd=[o.u_pd for o in outs],
            u_pi=[o.u_pi for o in outs],
            u_ff=[o.u_ff for o in outs],
            noise=d.noise,
            elastic=d.elastic,
            F1=inter.F1,
            F2=inter.F2,
            Fs1y=inter.Fs1y,
            Fs2y=inter.Fs2y,
            friction_margin=inter.friction_margin,
            mismatch=inter.mismatch,
            grasped=s.grasped,
            load_pos=s.load_pos,
            Fs1z=inter.Fs1z,
            Fs2z=inter.Fs2z,
            load_z=s.load_z,
        )
        if k < n:
            events.extend(event_dict(ev) for ev in plant.step(tau_c, d.total))
        if progress is not None and k % 100 == 0:
            progress(t)
    wall = time.perf_counter() - wall0
    series = builder.finish()
    if grip is not None:
        cols = np.array(grip_rows, dtype=float).reshape(len(grip_rows), len(GRIP_COLUMNS))
        series.update({c: cols[:, i].copy() for i, c in enumerate(GRIP_COLUMNS)})
    return EngineResult(series=series, events=events, wall_s=wall)


class _TipSensor:
    """What the grip controller reads at t_k: the forces (world frame, (2, 2) N) the load exerted
    on the tips over the last control period, as the plant node publishes them on
    ``arm<i>/tip_wrench``: the plant's ``tip_wrench()`` with ``dualarm_sim.sensing``'s noise,
    turned from each tip's sensor frame into the world frame."""

    def __init__(self, plant, params):
        from dualarm_sim.sensing import TipWrenchSensor

        self.plant = plant
        self.meter = TipWrenchSensor.from_params(params)

    def read(self, k: int, q) -> np.ndarray:
        return sensor_to_world(self.meter.measure(k, self.plant.tip_wrench()), q)
