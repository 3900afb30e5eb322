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
from dualarm_fuzzy_control.params import ControllerParams
from dualarm_msgs_util.names import CONTROLLER_NODES
from dualarm_msgs_util.params import WILDCARD, resolve_node_params
from dualarm_msgs_util.robot import RobotParams, TaskParams, TASK_SCHEMA
from dualarm_msgs_util.timing import step_time
from dualarm_sim.disturbances import DisturbanceGenerator, DisturbanceParams
from dualarm_sim.params import PlantParams
from dualarm_sim.plant import make_plant
from dualarm_trajectory.params import TrajectoryParams
from dualarm_trajectory.reference import TrajectoryGenerator

from .timeseries import TimeSeriesBuilder


def node_overrides(
    plant_model: str | None = None, controller: str | None = None, t_end: float | None = None
) -> dict[str, dict[str, Any]]:
    """Per-node parameter overrides of a run (``'/**'`` for all nodes): what ``dualarm-run``
    options
    change. The orchestrator passes the same values as ``-p name:=value`` to each process."""
    out: dict[str, dict[str, Any]] = {}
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

    @classmethod
    def from_files(
        cls, files: Sequence[str | Path], overrides: Mapping[str, Mapping[str, Any]] | None = None
    ) -> "Components":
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
        )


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
        inter = plant.interaction(u, d.total)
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
            events.extend(event_dict(ev) for ev in plant.step(u, d.total))
        if progress is not None and k % 100 == 0:
            progress(t)
    wall = time.perf_counter() - wall0
    return EngineResult(
        series=builder.finish(),
        events=events,
        wall_s=wall,
        info={"saturation": saturation_info(controllers)},
    )


def saturation_info(controllers) -> dict:
    """Each joint's effort limit (N m, None = none) and how many samples were saturated and held
    the PI part (anti-windup), in joint order: the same numbers from either engine."""
    lims = [c.effort_limit for c in controllers]
    return {
        "effort_limit_N_m": [None if lim == float("inf") else lim for lim in lims],
        "saturated_samples": [c.saturated_samples for c in controllers],
        "windup_held_samples": [c.windup_held_samples for c in controllers],
    }
