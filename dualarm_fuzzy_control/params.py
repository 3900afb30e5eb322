"""Parameters of one fuzzy joint controller (node ``<joint>_controller``), schema and loader.

The four controller nodes ``arm1_joint1_controller`` ... ``arm2_joint2_controller`` share the
values in the ``/**`` section of ``params/controllers.yaml`` and override per joint in their own
sections. The sample time is the task's ``dt_s`` (``dualarm_msgs_util.robot.TASK_SCHEMA``, set in
``params/scenarios/paper.yaml``): the same ParamSpec object is part of this schema so the node
accepts it from ``/**``. Imports without rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from dualarm_msgs_util.names import CONTROLLER_NODES, CONTROLLER_TYPES, GRIP_NODE, JOINT_NAMES
from dualarm_msgs_util.params import ParamError, ParamSpec, merge_schemas, resolve_node_params
from dualarm_msgs_util.robot import ROBOT_SCHEMA, TASK_SCHEMA

from .fuzzy import (
    DEFAULT_INPUT_CENTERS,
    DEFAULT_INPUT_SIGMA,
    DEFAULT_OUTPUT_CENTERS,
    DEFAULT_OUTPUT_SIGMA,
    DEFAULT_UNIVERSE_POINTS,
    FuzzySystem,
)

_DT_SPEC = next(s for s in TASK_SCHEMA if s.name == "dt_s")

CONTROLLER_SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec(
        "controller_type",
        "string",
        "pi_pd",
        "pi_pd: PI+PD fuzzy controller (Eq. 16); pd: the paper's conventional controller, the PD "
        "part alone",
        choices=CONTROLLER_TYPES,
    ),
    ParamSpec(
        "joint",
        "string",
        JOINT_NAMES[0],
        "joint this controller instance drives",
        choices=JOINT_NAMES,
    ),
    # PD part, Eqs. 17-19
    ParamSpec(
        "pd_sf_e",
        "double",
        10.0,
        "SF1: PD-part error scaling, e_N = SF1 e (1/rad)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pd_sf_de",
        "double",
        1.0,
        "SF2: PD-part error-rate scaling, de_N = SF2 de (s/rad)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pd_sf_u_N_m",
        "double",
        1500.0,
        "SFu: PD-part output scaling, u_PD = SFu u_N (N m)",
        min=0.0,
    ),
    # PI part, Eqs. 20-22 and 15
    ParamSpec(
        "pi_sf_e",
        "double",
        10.0,
        "SF3: PI-part error scaling, e_N = SF3 e (1/rad)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pi_sf_de",
        "double",
        1.0,
        "SF4: PI-part error-rate scaling, de_N = SF4 de (s/rad)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pi_sf_du_N_m",
        "double",
        20.0,
        "SFdu: PI-part increment scaling per sample, Delta u_PI = SFdu Delta u_N (N m per sample)",
        min=0.0,
    ),
    # Membership functions (Fig. 5; widths not given by the paper)
    ParamSpec(
        "input_term_centers",
        "double_array",
        list(DEFAULT_INPUT_CENTERS),
        "centres of the input terms NB NS Z PS PB of e_N and de_N (normalized, strictly "
        "increasing)",
        min=-1.0,
        max=1.0,
        length=5,
    ),
    ParamSpec(
        "input_term_sigmas",
        "double_array",
        [DEFAULT_INPUT_SIGMA] * 5,
        "standard deviations of the Gaussian input terms NB NS Z PS PB (normalized)",
        min=0.0,
        exclusive_min=True,
        length=5,
    ),
    ParamSpec(
        "output_term_centers",
        "double_array",
        list(DEFAULT_OUTPUT_CENTERS),
        "centres of the output terms NB NM NS Z PS PM PB of u_N and Delta u_N (normalized, "
        "strictly increasing)",
        min=-1.0,
        max=1.0,
        length=7,
    ),
    ParamSpec(
        "output_term_sigmas",
        "double_array",
        [DEFAULT_OUTPUT_SIGMA] * 7,
        "standard deviations of the Gaussian output terms NB NM NS Z PS PM PB (normalized)",
        min=0.0,
        exclusive_min=True,
        length=7,
    ),
    ParamSpec(
        "universe_points",
        "int",
        DEFAULT_UNIVERSE_POINTS,
        "number of points of the discretized output universe [-1, 1] used by the centroid",
        min=3,
        max=100001,
    ),
    ParamSpec(
        "effort_limit_N_m",
        "double",
        0.0,
        "saturation of the joint's command, as a URDF <limit effort=...>: u = clip(u_PD + u_PI + "
        "u_ff, -limit, limit), with conditional integration of the PI part (anti-windup); 0 = no "
        "limit (N m)",
        min=0.0,
    ),
    _DT_SPEC,
)


#: Parameters only the controller node has.
_NODE_ONLY = (
    ParamSpec(
        "max_pending_steps",
        "int",
        1000,
        "states or references waiting for their partner (matched by stamp) that are kept; older "
        "ones are "
        "dropped and counted",
        min=1,
    ),
    ParamSpec(
        "state_policy",
        "string",
        "every",
        "every: answer every joint_states message in order (lockstep: the plant waits for each "
        "answer); latest: answer the newest state only -- the state is read keep-last 1, so a "
        "state overtaken before it was answered is dropped and counted (dropped_states), never "
        "answered late, as a free-running robot needs (realtime and hardware runs)",
        choices=("every", "latest"),
    ),
)

#: Full schema of a controller node.
CONTROLLER_NODE_SCHEMA = merge_schemas(ROBOT_SCHEMA, TASK_SCHEMA, CONTROLLER_SCHEMA, _NODE_ONLY)


def controller_schemas() -> dict[str, tuple[ParamSpec, ...]]:
    """``{node name: CONTROLLER_SCHEMA}`` for the four controller nodes (for ``check_files``)."""
    return {node: CONTROLLER_SCHEMA for node in CONTROLLER_NODES}


@dataclass(frozen=True)
class ControllerParams:
    """Values of one controller node. Scaling factors as in the paper, torques in N m."""

    controller_type: str  # "pi_pd" | "pd"
    joint: str  # one of JOINT_NAMES
    pd_sf_e: float  # SF1, 1/rad
    pd_sf_de: float  # SF2, s/rad
    pd_sf_u: float  # SFu, N m
    pi_sf_e: float  # SF3, 1/rad
    pi_sf_de: float  # SF4, s/rad
    pi_sf_du: float  # SFdu, N m per sample
    input_term_centers: tuple[float, ...]
    input_term_sigmas: tuple[float, ...]
    output_term_centers: tuple[float, ...]
    output_term_sigmas: tuple[float, ...]
    universe_points: int
    dt: float  # s; the PI part's integral gain is SFdu/dt per unit of Delta u_N
    effort_limit: float = 0.0  # N m, |u| <= effort_limit; 0 = no limit

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "ControllerParams":
        """From a mapping of parameter name to (already validated) value, e.g.
        ``ResolvedParams.values``.

        Checks what a single ParamSpec cannot: term centres strictly increasing (ParamError).
        """
        p = cls(
            controller_type=str(v["controller_type"]),
            joint=str(v["joint"]),
            pd_sf_e=float(v["pd_sf_e"]),
            pd_sf_de=float(v["pd_sf_de"]),
            pd_sf_u=float(v["pd_sf_u_N_m"]),
            pi_sf_e=float(v["pi_sf_e"]),
            pi_sf_de=float(v["pi_sf_de"]),
            pi_sf_du=float(v["pi_sf_du_N_m"]),
            input_term_centers=tuple(float(x) for x in v["input_term_centers"]),
            input_term_sigmas=tuple(float(x) for x in v["input_term_sigmas"]),
            output_term_centers=tuple(float(x) for x in v["output_term_centers"]),
            output_term_sigmas=tuple(float(x) for x in v["output_term_sigmas"]),
            universe_points=int(v["universe_points"]),
            dt=float(v["dt_s"]),
            effort_limit=float(v.get("effort_limit_N_m", 0.0)),
        )
        for key in ("input_term_centers", "output_term_centers"):
            c = getattr(p, key)
            if np.any(np.diff(c) <= 0):
                raise ParamError(
                    f"{key} = {list(c)!r}: centres must be strictly increasing (NB ... PB)"
                )
        return p

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = CONTROLLER_NODES[0],
        overrides: Mapping[str, Any] | None = None,
    ) -> "ControllerParams":
        """Load node ``node``'s values from ROS 2 parameter ``files`` (later wins), then
        ``overrides``
        (e.g. ``{"controller_type": "pd"}``). Errors (:class:`ParamError`) name file, key and
        value.

        For the four fixed controller node names, ``joint`` must be the node's own joint.
        """
        r = resolve_node_params(files, node, CONTROLLER_SCHEMA, overrides)
        try:
            p = cls.from_values(r.values)
        except ParamError as exc:
            key = str(exc).split(" ", 1)[0]
            raise ParamError(f"{r.origin.get(key, '?')}: {node}.{exc}") from None
        if node in CONTROLLER_NODES and p.joint != JOINT_NAMES[CONTROLLER_NODES.index(node)]:
            raise ParamError(
                f"{r.origin['joint']}: {node}.joint = {p.joint!r}: node {node!r} drives "
                f"{JOINT_NAMES[CONTROLLER_NODES.index(node)]!r}"
            )
        return p

    @classmethod
    def default(cls) -> "ControllerParams":
        """Schema defaults: the paper's values (PI+PD, arm1_joint1, dt = 1 ms)."""
        return cls.from_values({s.name: s.default for s in CONTROLLER_SCHEMA})

    def fuzzy_system(self) -> FuzzySystem:
        """The Mamdani system with these terms and resolution (shared by the PD and PI parts)."""
        return FuzzySystem(
            self.input_term_centers,
            self.input_term_sigmas,
            self.output_term_centers,
            self.output_term_sigmas,
            self.universe_points,
        )

    @property
    def pi_integral_gain_N_m_s(self) -> float:
        """SFdu / dt: the PI part adds SFdu Delta u_N per sample, i.e. integrates SFdu/dt Delta
        u_N (N m/s)."""
        return self.pi_sf_du / self.dt


# --- the grip-force controller (node ``grip_controller``, docs/controller.md, "Grip control") ---

#: The grip controller's own fuzzy PI terms (normalized): NS/PS of the inputs at +-0.7 and
#: NS/PS of the output at +-0.1, NM/PM at +-0.9, so the surface is flat near zero (force noise
#: is integrated slowly) and steep for large errors (the shear jump at engagement is removed in
#: a few samples). Same rule table, Gaussian widths and centroid as the joint controllers.
GRIP_INPUT_TERM_CENTERS = (-1.0, -0.7, 0.0, 0.7, 1.0)
GRIP_OUTPUT_TERM_CENTERS = (-1.0, -0.9, -0.1, 0.0, 0.1, 0.9, 1.0)

GRIP_SCHEMA: tuple[ParamSpec, ...] = (
    ParamSpec(
        "squeeze_safety_factor",
        "double",
        1.5,
        "s: the squeeze target is F_des = s x F_req, F_req the squeeze (F1 + F2)/2 that the "
        "friction cones need for the load's reference motion (minimum-grip law)",
        min=1.0,
    ),
    ParamSpec(
        "squeeze_sf_e_per_N",
        "double",
        0.05,
        "SFe of the squeeze PI: e_N = SFe (F_des - F_int) (1/N)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "squeeze_sf_de_s_per_N",
        "double",
        0.0,
        "SFde of the squeeze PI: de_N = SFde d(error)/dt (s/N); 0 leaves out the proportional "
        "action, which on this static force plant only passes the sensed noise on",
        min=0.0,
    ),
    ParamSpec(
        "squeeze_sf_du_N",
        "double",
        12.0,
        "SFdu of the squeeze PI: its correction changes by SFdu Delta u_N per sample (N)",
        min=0.0,
    ),
    ParamSpec(
        "shear_sf_e_per_N",
        "double",
        0.05,
        "SFe of the shear PI: e_N = SFe (0 - S_int) (1/N)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec("shear_sf_de_s_per_N", "double", 0.0, "SFde of the shear PI (s/N)", min=0.0),
    ParamSpec(
        "shear_sf_du_N",
        "double",
        24.0,
        "SFdu of the shear PI: its correction changes by SFdu Delta u_N per sample (N)",
        min=0.0,
    ),
    ParamSpec(
        "correction_limit_N",
        "double",
        200.0,
        "largest |PI correction| of each channel (N): anti-windup, e.g. after a release",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "noise_allowance_sigmas",
        "double",
        5.0,
        "z: F_des is at least the squeeze that keeps both friction cones closed against z "
        "standard deviations of the measured sample-to-sample force fluctuation; "
        "0: F_des = s F_req",
        min=0.0,
    ),
    ParamSpec(
        "noise_time_constant_s",
        "double",
        0.1,
        "time constant of the running estimate of the force fluctuation (s)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pregrasp_squeeze_enabled",
        "bool",
        True,
        "squeeze before the grasp (the load still on its support) once both tips sense contact: "
        "F_des is then the squeeze needed at t_grasp; false: nothing before t_grasp",
    ),
    ParamSpec(
        "pregrasp_contact_N",
        "double",
        2.0,
        "contact is sensed when a tip's measured normal force, averaged over "
        "pregrasp_window_s, exceeds this (N)",
        min=0.0,
        exclusive_min=True,
    ),
    ParamSpec(
        "pregrasp_window_s",
        "double",
        0.005,
        "averaging window of the contact test (s; at least one sample): its mean keeps sensor "
        "noise from faking a contact",
        min=0.0,
    ),
    ParamSpec(
        "pregrasp_ramp_s",
        "double",
        0.005,
        "when the pre-grasp squeeze starts, its target F_des rises linearly from 0 over this time "
        "(s) instead of jumping (the torque step an actuator would see); 0: it jumps",
        min=0.0,
    ),
    ParamSpec(
        "command_decoupling_gain",
        "double",
        0.0,
        "kappa: from the grasp on, take kappa x the internal wrench that the joint controllers' "
        "commands u_k cause at s_k, as the rigid closed-chain model predicts it, out of the "
        "command (> 0: the node also waits for the four fuzzy/<joint>/command of each state); "
        "0: the fuzzy PIs alone reject it. A property of the grasp: 1 for a load that cannot "
        "turn between the tips (params/grasps/closed_chain.yaml); above about 0.8 a grasp whose "
        "load can turn (mujoco) loses it (docs/results.md)",
        min=0.0,
        max=1.0,
    ),
    ParamSpec(
        "input_term_centers",
        "double_array",
        list(GRIP_INPUT_TERM_CENTERS),
        "centres of the input terms NB NS Z PS PB of the grip PIs (normalized, increasing)",
        min=-1.0,
        max=1.0,
        length=5,
    ),
    ParamSpec(
        "output_term_centers",
        "double_array",
        list(GRIP_OUTPUT_TERM_CENTERS),
        "centres of the output terms NB NM NS Z PS PM PB of the grip PIs (normalized, increasing)",
        min=-1.0,
        max=1.0,
        length=7,
    ),
)

_GRIP_NODE_ONLY = (
    ParamSpec(
        "max_pending_steps",
        "int",
        1000,
        "states or wrenches waiting for their partner (matched by stamp) that are kept; older "
        "ones are dropped and counted",
        min=1,
    ),
)

#: Full schema of the grip controller node.
GRIP_NODE_SCHEMA = merge_schemas(ROBOT_SCHEMA, TASK_SCHEMA, GRIP_SCHEMA, _GRIP_NODE_ONLY)


@dataclass(frozen=True)
class GripParams:
    """Values of the grip controller (see :data:`GRIP_SCHEMA`). Forces in N."""

    safety_factor: float = 1.5
    squeeze_sf_e: float = 0.05  # 1/N
    squeeze_sf_de: float = 0.0  # s/N
    squeeze_sf_du: float = 12.0  # N per sample
    shear_sf_e: float = 0.05  # 1/N
    shear_sf_de: float = 0.0  # s/N
    shear_sf_du: float = 24.0  # N per sample
    correction_limit: float = 200.0  # N
    noise_sigmas: float = 5.0
    noise_time_constant: float = 0.1  # s
    pregrasp: bool = True
    pregrasp_contact: float = 2.0  # N
    pregrasp_window: float = 0.005  # s
    pregrasp_ramp: float = 0.005  # s
    decoupling_gain: float = 0.0  # kappa
    input_term_centers: tuple[float, ...] = GRIP_INPUT_TERM_CENTERS
    output_term_centers: tuple[float, ...] = GRIP_OUTPUT_TERM_CENTERS

    @classmethod
    def from_values(cls, v: Mapping[str, Any]) -> "GripParams":
        """From validated values (names of :data:`GRIP_SCHEMA`); ParamError if term centres are
        not strictly increasing."""
        p = cls(
            safety_factor=float(v["squeeze_safety_factor"]),
            squeeze_sf_e=float(v["squeeze_sf_e_per_N"]),
            squeeze_sf_de=float(v["squeeze_sf_de_s_per_N"]),
            squeeze_sf_du=float(v["squeeze_sf_du_N"]),
            shear_sf_e=float(v["shear_sf_e_per_N"]),
            shear_sf_de=float(v["shear_sf_de_s_per_N"]),
            shear_sf_du=float(v["shear_sf_du_N"]),
            correction_limit=float(v["correction_limit_N"]),
            noise_sigmas=float(v["noise_allowance_sigmas"]),
            noise_time_constant=float(v["noise_time_constant_s"]),
            pregrasp=bool(v["pregrasp_squeeze_enabled"]),
            pregrasp_contact=float(v["pregrasp_contact_N"]),
            pregrasp_window=float(v["pregrasp_window_s"]),
            pregrasp_ramp=float(v["pregrasp_ramp_s"]),
            decoupling_gain=float(v["command_decoupling_gain"]),
            input_term_centers=tuple(float(x) for x in v["input_term_centers"]),
            output_term_centers=tuple(float(x) for x in v["output_term_centers"]),
        )
        for key in ("input_term_centers", "output_term_centers"):
            c = getattr(p, key)
            if np.any(np.diff(c) <= 0):
                raise ParamError(
                    f"{key} = {list(c)!r}: centres must be strictly increasing (NB ... PB)"
                )
        return p

    @classmethod
    def from_files(
        cls,
        files: Sequence[str | Path],
        node: str = GRIP_NODE,
        overrides: Mapping[str, Any] | None = None,
    ) -> "GripParams":
        """Node ``node``'s values from ROS 2 parameter ``files`` (later wins), then ``overrides``;
        errors (:class:`ParamError`) name file, key and value."""
        r = resolve_node_params(files, node, GRIP_NODE_SCHEMA, overrides)
        try:
            return cls.from_values(r.values)
        except ParamError as exc:
            key = str(exc).split(" ", 1)[0]
            raise ParamError(f"{r.origin.get(key, '?')}: {node}.{exc}") from None

    @classmethod
    def default(cls) -> "GripParams":
        """Schema defaults."""
        return cls.from_values({s.name: s.default for s in GRIP_SCHEMA})

    def fuzzy_system(self) -> FuzzySystem:
        """The Mamdani system of both grip PIs (the joint controllers' widths and resolution)."""
        return FuzzySystem(
            self.input_term_centers,
            DEFAULT_INPUT_SIGMA,
            self.output_term_centers,
            DEFAULT_OUTPUT_SIGMA,
            DEFAULT_UNIVERSE_POINTS,
        )
