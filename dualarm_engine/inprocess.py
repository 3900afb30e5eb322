"""The in-process closed loop: the same core classes the ROS nodes wrap, composed in one loop.

It is the fast path and the golden reference of the ROS graph: one control step here is exactly
"One control step" of docs/architecture.md, with the same float inputs a lockstep ROS run gives
its nodes, so both produce the same metrics to the last bit. No rclpy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from dualarm_fuzzy_control.controller import FuzzyJointController
from dualarm_fuzzy_control.grip_control import GripController, sensor_to_world
from dualarm_fuzzy_control.params import ControllerParams, GripParams
from dualarm_msgs_util.names import JOINT_NAMES
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.timing import step_time
from dualarm_sim.disturbances import DisturbanceGenerator, DisturbanceParams
from dualarm_sim.params import PlantParams
from dualarm_sim.plants import make_plant
from dualarm_trajectory.params import TrajectoryParams
from dualarm_trajectory.reference import TrajectoryGenerator

from . import fused
from .config import RunConfig, node_overrides, overrides_for  # noqa: F401 - re-exported
from .timeseries import COLUMNS, TimeSeriesBuilder


def add_cli_overrides(overrides: dict[str, dict[str, Any]], items) -> dict[str, dict[str, Any]]:
    """Add ``NODE.KEY:=VALUE`` items (the study tools' ``-p``; VALUE parsed as YAML, as rcl does)
    to ``overrides``, in place; ValueError naming the item if one is malformed."""
    import yaml

    for item in items:
        key, sep, val = item.partition(":=")
        node, dot, name = key.partition(".")
        if not sep or not dot or not node or not name:
            raise ValueError(
                f"-p {item!r}: expected NODE.KEY:=VALUE (e.g. plant.mujoco_timestep_s:=0.0000625)"
            )
        overrides.setdefault(node, {})[name] = yaml.safe_load(val)
    return overrides


@dataclass
class Components:
    """Everything one run is made of: the typed values of a :class:`RunConfig`."""

    files: list[Path]
    robot: RobotParams
    task: TaskParams
    plant_params: PlantParams
    trajectory_params: TrajectoryParams
    disturbance_params: DisturbanceParams
    controller_params: list[ControllerParams]
    #: the grip-force controller's values; None: grip control off
    grip_params: GripParams | None = None
    #: the run configuration these came from (None: built by hand)
    config: RunConfig | None = None

    @classmethod
    def from_config(cls, config: RunConfig) -> "Components":
        """The components of the run ``config`` resolved (nothing is read or parsed)."""
        return cls(
            files=list(config.files),
            robot=config.robot,
            task=config.task,
            plant_params=config.plant,
            trajectory_params=config.trajectory,
            disturbance_params=config.disturbance,
            controller_params=list(config.controllers),
            grip_params=config.grip,
            config=config,
        )

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        overrides: Mapping[str, Mapping[str, Any]] | None = None,
        grip: bool = False,
    ) -> "Components":
        """The components of a run from parameter ``files`` and per-node ``overrides``; with
        ``grip``, the grip controller's values from its node section (``grip_controller``).
        A thin wrapper of :meth:`RunConfig.from_files` (each file read and parsed once; not
        checked against the whole graph's schemas, as before: callers that want that check
        build the RunConfig themselves)."""
        return cls.from_config(
            RunConfig.from_files([Path(f) for f in files], overrides, grip, check=False)
        )


@dataclass
class EngineResult:
    """One controller's run: the time series ({column: array}), plant events (dicts), wall time
    (s)."""

    series: dict[str, np.ndarray] | None
    events: list[dict]
    wall_s: float
    info: dict = field(default_factory=dict)
    #: The time-series CSV the run streamed its rows to (ROS engine), else None.
    series_path: Path | None = None


def event_dict(ev) -> dict:
    """A plant event as ``{"t_s", "kind", "detail"}``."""
    if isinstance(ev, Mapping):
        return dict(ev)
    return {"t_s": float(ev.t), "kind": str(ev.kind), "detail": dict(ev.detail or {})}


def run_inprocess(
    comp: Components, progress: Callable[[float], None] | None = None
) -> EngineResult:
    """Run the closed loop from t = 0 to t_end in this process.

    Runs the fused loop (:func:`run_fused`: every step compiled, calling the kernels the nodes
    call) for every configuration it covers (:func:`fused_supported`), else :func:`run_stepwise`
    (the classes the nodes wrap, one call per component and step). Both give the same bits.
    ``progress``, when given, is called with the sim time (s) every 100 steps (500 when fused).
    """
    if fused_supported(comp):
        res = run_fused(comp, progress)
        sat = _unsaturated_info(comp, res.series)
        if sat is not None:
            res.info["saturation"] = sat
            return res
        # An effort limit was reached: the fused core has no limits (nor anti-windup), so the run
        # is done again on the step-wise path, whose controllers saturate as the nodes do.
    return run_stepwise(comp, progress)


def _unsaturated_info(comp: Components, series) -> dict | None:
    """:func:`saturation_info` of a fused run whose torques stayed strictly inside every joint's
    effort limit (then the limits changed nothing: same bits as with them), else None."""
    lims = [
        p.effort_limit if p.effort_limit > 0.0 else float("inf") for p in comp.controller_params
    ]
    for j, lim in zip(JOINT_NAMES, lims):
        if np.max(np.abs(series[f"u_{j}"]), initial=0.0) >= lim:
            return None
    return {
        "effort_limit_N_m": [None if lim == float("inf") else lim for lim in lims],
        "saturated_samples": [0] * len(lims),
        "windup_held_samples": [0] * len(lims),
    }


def fused_supported(comp: Components) -> bool:
    """Whether the fused loop covers this run: plant model paper or closed_chain, one fuzzy
    universe size for all joints, and a noise seed below 2**32 (or no noise)."""
    d = comp.disturbance_params
    sizes = {p.universe_points for p in comp.controller_params}
    if getattr(comp, "grip_params", None) is not None:  # a grip-force loop: not in the fused core
        return False
    return (
        comp.plant_params.model in ("paper", "closed_chain")
        and len(sizes) == 1
        and (not (d.noise_enabled and d.noise_std > 0.0) or 0 <= d.seed < 2**32)
    )


def _build(comp: Components):
    """The run's cores as the nodes build them: the trajectory (checked: a target out of reach
    raises TrajectoryError before anything runs), the plant and the disturbance (reset), the four
    joint controllers."""
    robot, task = comp.robot, comp.task
    trajectory = TrajectoryGenerator(robot, task, comp.trajectory_params)
    trajectory.check()
    plant = make_plant(robot, task, comp.plant_params)
    disturbance = DisturbanceGenerator(robot, task, comp.disturbance_params)
    controllers = [FuzzyJointController(p) for p in comp.controller_params]
    plant.reset()
    disturbance.reset()
    return trajectory, plant, disturbance, controllers


def run_fused(
    comp: Components, progress: Callable[[float], None] | None = None, chunk: int = 500
) -> EngineResult:
    """The closed loop in the compiled core (``fused.run_loop``); the plant object's own code
    engages the grasp. Same rows and events as :func:`run_stepwise`, bit for bit."""
    task = comp.task
    trajectory, plant, disturbance, controllers = _build(comp)
    pp = comp.plant_params
    pc = np.array(
        [
            1.0 if pp.model == "closed_chain" else 0.0,
            pp.substeps,
            plant.h,
            pp.slip_tolerance_N,
            1.0 if pp.slip_policy == "release" else 0.0,
            plant.k_grasp,
        ]
    )
    ctl = np.array([c.kernel_constants() for c in controllers])
    tabs = [c.fuzzy._tables for c in controllers]
    width = max(t[2].shape[1] for t in tabs)
    fz = [np.ascontiguousarray(np.stack([t[i] for t in tabs])) for i in (0, 1)]
    rules = np.full((4, tabs[0][2].shape[0], width), -1, dtype=np.int64)
    for j, t in enumerate(tabs):
        rules[j, :, : t[2].shape[1]] = t[2]
    fz += [rules] + [np.ascontiguousarray(np.stack([t[i] for t in tabs])) for i in (3, 4, 5)]
    n = task.n_steps
    series = np.empty((n + 1, fused.NCOL))
    evbuf = np.zeros((64, 11))
    flags = np.array([0, 0, 0, 1], dtype=np.int64)  # grasped, released, engaged, holding
    dstate = np.array([np.nan, -1.0])  # the spring's natural length, its step
    u_pi = np.zeros(4)
    p = np.zeros(4)  # the closed chain's load state once grasped
    dc = disturbance._dc
    events: list[dict] = []
    k = 0
    wall0 = time.perf_counter()
    while True:
        code, k, nev = fused.run_loop(
            k, k + chunk, n, plant._c, plant._tc, trajectory._trc, dc, pc, ctl, *fz,
            plant._x, plant._load, p, flags, dstate, u_pi, series, evbuf, 0,
        )  # fmt: skip
        events.extend(_fused_events(evbuf[:nev], task.dt, pp.slip_policy))
        if code == fused.EXIT_ENGAGE:
            plant._k = k
            events.append(event_dict(plant._engage_now()))
            if plant.model == "closed_chain":
                p = plant._p
            flags[:] = (1, 0, 1, 1)
        elif code == fused.EXIT_WORKSPACE:
            # a target out of reach: the step-wise classes raise the error that names it
            run_stepwise(comp)
            raise RuntimeError(f"fused loop: out of reach at step {k}, the step-wise path not")
        elif code == fused.EXIT_DONE:
            break
        if progress is not None:
            progress(step_time(min(k, n), task.dt))
    wall = time.perf_counter() - wall0
    return EngineResult(
        series={c: series[:, i].copy() for i, c in enumerate(COLUMNS)},
        events=events,
        wall_s=wall,
        info={"engine_path": "fused"},
    )


def warm_up() -> float:
    """Compile (or load from numba's disk cache) every kernel of the compiled core, on both plant
    models, both paths and every entry point the nodes use. Returns the wall time (s).

    ``make venv`` calls it once after installing, and the test session before its first test, so
    that node processes started in parallel load the machine code instead of each compiling it."""
    from dualarm_msgs_util.param_files import default_param_files
    from dualarm_sim.disturbances import noise_sample

    t0 = time.perf_counter()
    files = default_param_files("paper")
    for model in ("paper", "closed_chain"):
        ov = node_overrides(model, "pi_pd", 0.012)
        ov["/**"]["t_grasp_s"] = 0.005
        comp = Components.from_files(files, ov)
        run_fused(comp)
        run_stepwise(comp)
    noise_sample(1, 2, 1.0)
    FuzzyJointController(comp.controller_params[0]).fuzzy.evaluate([0.1, 0.2], [0.3, -0.1])
    return time.perf_counter() - t0


def _fused_events(rows, dt: float, policy: str) -> list[dict]:
    """The fused loop's event records as the plant's event dicts (same keys, same values)."""
    out = []
    for ev in rows:
        t = step_time(int(ev[0]), dt)
        kind = int(ev[1])
        if kind == 1:
            detail = {
                "F1_N": float(ev[2]),
                "F2_N": float(ev[3]),
                "Fs1y_N": float(ev[4]),
                "Fs2y_N": float(ev[5]),
                "friction_margin_N": float(ev[6]),
                "separation": bool(ev[2] < 0.0 or ev[3] < 0.0),
                "policy": policy,
            }
            out.append({"t_s": t, "kind": "slip", "detail": detail})
        elif kind == 2:
            out.append(
                {"t_s": t, "kind": "slip_end", "detail": {"friction_margin_N": float(ev[6])}}
            )
        else:
            detail = {
                "load_pos_m": [float(ev[7]), float(ev[8])],
                "load_vel_m_s": [float(ev[9]), float(ev[10])],
                "friction_margin_N": float(ev[6]),
            }
            out.append({"t_s": t, "kind": "release", "detail": detail})
    return out


class Step(NamedTuple):
    """Step k of the step-wise loop, before the plant integrates it: what each component gave."""

    k: int
    t: float  # s
    state: Any  # PlantState s_k
    ref: Any  # the reference r_k
    dist: Any  # the disturbance d_k (noise, elastic, total; N m)
    outs: list  # the four joint controllers' outputs
    u: np.ndarray  # (4,) N m, their torques
    grip: Any  # GripOutput, or None without grip-force control
    tau: np.ndarray  # (4,) N m, u (+ the grip torques): what the plant applies with dist.total
    plant: Any
    controllers: list  # the four FuzzyJointController (their counters)


def stepwise(comp: Components, events: list | None = None):
    """The closed loop one component call at a time: the classes the nodes wrap, in the order of
    docs/architecture.md, "One control step". Yields each :class:`Step` k = 0..N before the plant
    integrates it (the caller evaluates ``plant.interaction`` as it needs); then steps the plant
    with ``tau`` and ``dist.total`` (k < N), adding its events (:func:`event_dict`) to
    ``events``."""
    robot, task = comp.robot, comp.task
    trajectory, plant, disturbance, controllers = _build(comp)
    for c in controllers:
        c.reset()
    grip = None if comp.grip_params is None else GripController(robot, task, comp.grip_params)
    sensor = _TipSensor(plant, comp.plant_params) if grip is not None else None
    n = task.n_steps
    for k in range(n + 1):
        t = step_time(k, task.dt)
        s = plant.state
        r = trajectory.sample(t)
        d = disturbance.step(k, s.q, s.dq)
        outs = [
            controllers[j].step(r.q[j] - s.q[j], r.dq[j] - s.dq[j], r.tau_ff[j]) for j in range(4)
        ]
        u = np.array([o.u for o in outs])
        g = None
        tau = u
        if grip is not None:
            # the node's inputs: s_k, the tip wrenches published with s_k, t_k, the commands u_k
            g = grip.step(k, s.q, grip.load_acc(k), sensor.read(k, s.q), s.dq, u)
            tau = u + g.tau
        yield Step(k, t, s, r, d, outs, u, g, tau, plant, controllers)
        if k < n:
            stepped = plant.step(tau, d.total)
            if events is not None:
                events.extend(event_dict(ev) for ev in stepped)


def _add_row(builder, k, s, r, d, u, outs, inter, grip_row=None) -> None:
    """Row k of a run: state s_k, reference r_k, disturbance d_k, the torques ``u`` (4,) N m the
    plant applies with d_k and the controller outputs ``outs`` they came from (None: zeros, the
    brakes of :func:`run_delayed`), the interaction at s_k under them."""
    builder.add_row(
        k,
        q=s.q,
        dq=s.dq,
        q_ref=r.q,
        dq_ref=r.dq,
        u=u,
        u_pd=[o.u_pd for o in outs] if outs is not None else [0.0] * 4,
        u_pi=[o.u_pi for o in outs] if outs is not None else [0.0] * 4,
        u_ff=[o.u_ff for o in outs] if outs is not None else [0.0] * 4,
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
        grip=grip_row,
    )


def run_stepwise(
    comp: Components, progress: Callable[[float], None] | None = None
) -> EngineResult:
    """The closed loop one component call at a time (:func:`stepwise`)."""
    builder = TimeSeriesBuilder(comp.robot, comp.task, grip=comp.grip_params is not None)
    events: list[dict] = []
    wall0 = time.perf_counter()
    st = None
    for st in stepwise(comp, events):
        k, s, r, d, outs, g = st.k, st.state, st.ref, st.dist, st.outs, st.grip
        grip_row = (
            None if g is None else [*g.tau, g.squeeze_req, g.squeeze_des, g.squeeze, g.shear]
        )
        inter = st.plant.interaction(st.tau, d.total)
        _add_row(builder, k, s, r, d, st.u, outs, inter, grip_row)
        if progress is not None and k % 100 == 0:
            progress(st.t)
    wall = time.perf_counter() - wall0
    series = builder.finish()
    return EngineResult(
        series=series,
        events=events,
        wall_s=wall,
        info={"saturation": saturation_info(st.controllers)},
    )


def run_delayed(
    comp: Components, delay_updates: int, progress: Callable[[float], None] | None = None
) -> EngineResult:
    """The closed loop of a robot that applies each command ``delay_updates`` updates late: the
    cores of :func:`stepwise` in ``dualarm_hardware.free_running.delayed_loop`` (the torque over
    [t_k, t_k+1] is the answer to s_(k - delay), the disturbance d_k acts at once, brakes before
    the first answer). Row k records s_k and the torques applied over [t_k, t_k+1] (``u_*``,
    ``u_pd_*``, ... of the answer to s_(k - delay); zeros while braked). ``delay_updates`` 0
    gives :func:`run_inprocess`'s series bit for bit. Grip-force control is not covered."""
    from dualarm_hardware.free_running import delayed_loop

    if comp.grip_params is not None:
        raise ValueError("run_delayed: grip-force control is not covered by the delayed loop")
    builder = TimeSeriesBuilder(comp.robot, comp.task)
    trajectory, plant, disturbance, controllers = _build(comp)
    for c in controllers:
        c.reset()
    raw: list = []
    wall0 = time.perf_counter()
    n = comp.task.n_steps
    for up in delayed_loop(trajectory, plant, controllers, delay_updates, n, disturbance, raw):
        inter = plant.interaction(up.u, up.dist.total)
        _add_row(builder, up.i, up.state, up.ref, up.dist, up.u, up.applied, inter)
        if progress is not None and up.i % 100 == 0:
            progress(up.t)
    wall = time.perf_counter() - wall0
    return EngineResult(
        series=builder.finish(),
        events=[event_dict(ev) for ev in raw],
        wall_s=wall,
        info={
            "saturation": saturation_info(controllers),
            "engine_path": "delayed",
            "delay_updates": int(delay_updates),
        },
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
