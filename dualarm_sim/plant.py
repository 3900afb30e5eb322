"""The plant: both arms and the load, integrated over one control period at a time. No rclpy.

One interface for every interaction model (``dualarm_sim.plants.make_plant`` picks one):

* free phase (before the grasp, and after a release): two independent arms, Eqs. 3-6 with F = 0;
  the load rests at ``task.load_initial`` (or stays where it was let go);
* ``paper`` (:class:`PaperPlant`): while grasped, the tip forces follow the minimum-grip law
  (``dualarm_model.load_reference.min_grip_forces``) of the load's *reference* acceleration;
  each arm is integrated on its own, the tips are not tied to the load; the grasp mismatch
  (tip1.x - tip2.x - d1, tip1.y - tip2.y) is that model's inconsistency and is reported;
* ``closed_chain`` (:class:`ClosedChainPlant`): while grasped, the tips are rigidly on the load
faces
  (tip1 = p + (d1/2, 0), tip2 = p - (d1/2, 0)), the load translates only; the state is (p, dp) and
  the contact forces come out of the reduced dynamics (MODEL-NOTES §2). At engagement the state is
  projected onto the constraint by an inelastic impact. Every step checks F_i >= 0 and Eqs. 12-13.

Torques are held over the control period (zero-order hold) and integrated with ``substeps`` fixed
RK4 steps, in the compiled core (``kernels.py``, numba) that the in-process engine's fused loop
calls too, so a plant node and the engine agree to the last bit. Time is t_k = k dt from the step
counter. Sign conventions (MODEL-NOTES): the load exerts phi_1 = (F1, -Fs1y) on tip 1 and
phi_2 = (-F2, -Fs2y) on tip 2; F1, F2 > 0 squeeze.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.timing import step_time
from dualarm_model import kernels as model_kernels
from dualarm_model.kinematics import WorkspaceError, fk, jacobian
from dualarm_model.load_reference import LoadReference

from . import kernels
from .dynamics import ArmModel, mass_matrix
from .params import PlantParams

INF = math.inf


@dataclass(frozen=True)
class PlantState:
    """Plant state at t_k = k dt. q, dq (4,) rad, rad/s in joint order; load_pos, load_vel (2,) m,
    m/s.

    ``grasped``: the load is held (forces act); ``released``: it was let go after a slip (it has
    left the plane; its position is frozen where it was released). ``load_z`` (m): the height of
    the load's centre above the arms' plane (0 except in the mujoco model, where it can fall).
    """

    t: float
    k: int
    q: np.ndarray
    dq: np.ndarray
    load_pos: np.ndarray
    load_vel: np.ndarray
    grasped: bool
    released: bool
    load_z: float = 0.0


@dataclass(frozen=True)
class Interaction:
    """Contact forces at one state and torque (N): F1, F2 squeeze (>= 0 when pushing), Fs1y, Fs2y
    in-plane
    friction on the load; friction_margin = min_i (mu F_i - sqrt(Fs_iy^2 + (Mg/2)^2)) (N, +inf
    when not
    grasped); mismatch (2,) m = (tip1.x - tip2.x - d1, tip1.y - tip2.y), geometric, at every
    state; Fs1z, Fs2z (N) the out-of-plane friction on the load, upwards > 0 (Mg/2 each while
    grasped in the paper and closed_chain models, Eq. 2; contact forces in the mujoco model)."""

    F1: float
    F2: float
    Fs1y: float
    Fs2y: float
    friction_margin: float
    mismatch: np.ndarray
    Fs1z: float = 0.0
    Fs2z: float = 0.0


@dataclass(frozen=True)
class Event:
    """Something the plant did at sim time t (s): kind "grasp_engaged" | "slip" | "slip_end" |
    "release" | "drop" (mujoco)."""

    t: float
    kind: str
    detail: dict = field(default_factory=dict)


def total_torque(tau_c, tau_d) -> tuple[float, float, float, float]:
    """The torque of each joint (N m): the controllers' plus the disturbance's, as floats."""
    c, d = tau_c, tau_d
    return (
        float(c[0]) + float(d[0]),
        float(c[1]) + float(d[1]),
        float(c[2]) + float(d[2]),
        float(c[3]) + float(d[3]),
    )


class Plant:
    """Common part: state, free-arm integration, grasp timing, friction check and slip policy.

    Subclasses implement the grasped phase: ``_forces_now(tau)`` (contact forces at the current
    state), ``_integrate_grasped(tau)`` and ``_engage()``.
    """

    model = "free"
    #: The compiled core (``kernels.py``) runs this model's grasped phase.
    compiled = False

    def __init__(self, robot: RobotParams, task: TaskParams, params: PlantParams):
        if params.substeps < 1:
            raise ValueError(f"substeps = {params.substeps!r}: must be >= 1")
        self.robot, self.task, self.params = robot, task, params
        self.arms = (ArmModel(robot, 0), ArmModel(robot, 1))
        self._c = model_kernels.arm_constants(robot)  # the compiled core's constants
        self._tc = model_kernels.task_constants(robot, task)
        self.dt = float(task.dt)
        self.h = self.dt / params.substeps
        # first step index whose state is grasped: the end of the step that arrives at t >= t_grasp
        self.k_grasp = int(math.ceil(task.t_grasp / task.dt - 1e-9))
        self._half_mg = 0.5 * robot.load_mass * robot.g
        self.reset()
        if self.compiled:
            self._load_kernels()

    def _load_kernels(self) -> None:
        """Call every kernel of this model once on scratch data: numba compiles or loads them
        from its cache now (up to a second), not at the first control step of a run."""
        x, tau, z = self._x.copy(), np.zeros(4), np.zeros(4)
        kernels.free_integrate(self._c, x, tau, self.h, 0)
        kernels.friction_margin(1.0, 1.0, 1.0, 1.0, 0.0, 0.0)
        model_kernels.min_grip(self._tc, 0.0, 0.0)
        model_kernels.ref_position(self._tc, 0.0)
        model_kernels.ref_velocity(self._tc, 0.0)
        model_kernels.ref_acceleration(self._tc, 0.0)
        li = self.task.load_initial
        if self.model == "closed_chain":
            model_kernels.cc_solve(self._c, self._tc, li[0], li[1], 0.0, 0.0, tau, np.empty(8), z)
            kernels.cc_integrate(
                self._c, self._tc, z.copy(), tau, self.h, 0, x, self._wrench.copy(), self.dt
            )
        elif self.model == "paper":
            kernels.paper_integrate(
                self._c, self._tc, x, tau, 0.0, self.h, 0, self._wrench.copy(), self.dt
            )

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> PlantState:
        """Initial state: q0 from the task, at rest, load at rest at load_initial, not grasped."""
        q0 = self.task.q0
        self._k = 0
        self._x = np.array([q0[0], q0[1], q0[2], q0[3], 0.0, 0.0, 0.0, 0.0], dtype=float)
        li = self.task.load_initial
        self._load = np.array([li[0], li[1], 0.0, 0.0], dtype=float)
        self._grasped = False
        self._released = False
        self._engaged = False  # the grasp has engaged once (no re-grasp after a release)
        self._holding = True  # friction condition currently met (slip onset detection)
        self._cache_key = None
        self._cache_val = None
        self._wrench = np.zeros((2, 6))
        return self.state

    @property
    def t(self) -> float:
        return step_time(self._k, self.dt)

    @property
    def state(self) -> PlantState:
        x = self._x
        lp = self._load_now()
        return PlantState(
            t=self.t,
            k=self._k,
            q=np.array(x[0:4]),
            dq=np.array(x[4:8]),
            load_pos=np.array(lp[0:2]),
            load_vel=np.array(lp[2:4]),
            grasped=self._grasped,
            released=self._released,
        )

    def set_state(self, state: PlantState) -> None:
        """Put the plant in ``state`` (tests, restarts). A grasped state counts as already
        engaged."""
        self._k = int(state.k)
        q, dq = np.asarray(state.q, dtype=float), np.asarray(state.dq, dtype=float)
        self._x = np.concatenate([q, dq])
        self._load = np.concatenate(
            [np.asarray(state.load_pos, dtype=float), np.asarray(state.load_vel, dtype=float)]
        )
        self._grasped, self._released = bool(state.grasped), bool(state.released)
        self._engaged = self._grasped or self._released
        self._holding = True
        self._cache_key = None
        self._wrench = np.zeros((2, 6))

    def tip_wrench(self) -> np.ndarray:
        """(2, 6) [fx, fy, fz, tx, ty, tz]: the force (N) the load exerted on tip 1 and tip 2 and
        its moment about the tip point (N m; 0 for these point contacts), in each tip's sensor
        frame (``dualarm_sim.sensing``), averaged over the last control period (the RK4
        quadrature of the stage forces, plus an engagement impulse / dt); 0 at k = 0 and while not
        grasped."""
        return self._wrench.copy()

    def _load_now(self):
        """(x, y, vx, vy) of the load at the current state."""
        return self._load

    def tips(self) -> np.ndarray:
        """Tip positions (2, 2) m of arm 1 and arm 2 at the current state."""
        x = self._x
        return np.array([fk(self.robot, 0, x[0:2]), fk(self.robot, 1, x[2:4])])

    def mismatch(self) -> np.ndarray:
        """(tip1.x - tip2.x - d1, tip1.y - tip2.y) m at the current state."""
        t = self.tips()
        return np.array([t[0, 0] - t[1, 0] - self.robot.d1, t[0, 1] - t[1, 1]])

    # --- interaction ---------------------------------------------------------------------------
    def interaction(self, tau_c, tau_d) -> Interaction:
        """Contact forces at the current state under control torque ``tau_c`` and disturbance
        ``tau_d``
        (4,) N m. Does not change the state."""
        tau = total_torque(tau_c, tau_d)
        return self._interaction(tau)

    def _interaction(self, tau) -> Interaction:
        key = (self._k, tau, self._grasped)
        if key == self._cache_key:
            return self._cache_val
        if self._grasped:
            F1, F2, Fs1y, Fs2y = self._forces_now(tau)
            margin = self.friction_margin(F1, F2, Fs1y, Fs2y)
            Fsz = self._half_mg
        else:
            F1 = F2 = Fs1y = Fs2y = Fsz = 0.0
            margin = INF
        out = Interaction(
            F1=F1,
            F2=F2,
            Fs1y=Fs1y,
            Fs2y=Fs2y,
            friction_margin=margin,
            mismatch=self.mismatch(),
            Fs1z=Fsz,
            Fs2z=Fsz,
        )
        self._cache_key, self._cache_val = key, out
        return out

    def friction_margin(self, F1, F2, Fs1y, Fs2y) -> float:
        """min_i (mu F_i - sqrt(Fs_iy^2 + (Mg/2)^2)) in N (Eqs. 12-13; negative: the grasp cannot
        hold)."""
        return kernels.friction_margin(self.robot.mu, self._half_mg, F1, F2, Fs1y, Fs2y)

    # --- stepping ------------------------------------------------------------------------------
    def step(self, tau_c, tau_d) -> list[Event]:
        """Advance one control period dt with ``tau_c + tau_d`` (4,) N m held (ZOH).

        Checks the grasp at the current state first (the forces that :meth:`interaction` reports
        for
        these torques), applies the slip policy, integrates, and engages the grasp at the end of
        the
        step that reaches t_grasp. Returns the events of this step.
        """
        tau = total_torque(tau_c, tau_d)
        events: list[Event] = []
        if self._grasped:
            self._check_grasp(tau, events)
        self._wrench = np.zeros((2, 6))
        if self._grasped:
            self._integrate_grasped(tau)
        else:
            self._integrate_free(tau)
        self._k += 1
        self._cache_key = None
        if not self._engaged and self._k >= self.k_grasp:
            events.append(self._engage_now())
        return events

    def _engage_now(self) -> Event:
        """The grasp engages at the current state (the end of the step that reaches t_grasp)."""
        self._engaged = True
        self._grasped = True
        self._holding = True
        return self._engage()

    def _check_grasp(self, tau, events) -> None:
        it = self._interaction(tau)
        tol = self.params.slip_tolerance_N
        slipping = it.friction_margin < -tol
        if slipping and self._holding:
            self._holding = False
            detail = {
                "F1_N": it.F1,
                "F2_N": it.F2,
                "Fs1y_N": it.Fs1y,
                "Fs2y_N": it.Fs2y,
                "friction_margin_N": it.friction_margin,
                "separation": bool(it.F1 < 0.0 or it.F2 < 0.0),
                "policy": self.params.slip_policy,
            }
            events.append(Event(self.t, "slip", detail))
            if self.params.slip_policy == "release":
                lp = self._load_now()
                self._load = np.array([lp[0], lp[1], 0.0, 0.0], dtype=float)
                self._grasped = False
                self._released = True
                self._cache_key = None
                events.append(
                    Event(
                        self.t,
                        "release",
                        {
                            "load_pos_m": [lp[0], lp[1]],
                            "load_vel_m_s": [lp[2], lp[3]],
                            "friction_margin_N": it.friction_margin,
                        },
                    )
                )
        elif not slipping and not self._holding:
            self._holding = True
            events.append(Event(self.t, "slip_end", {"friction_margin_N": it.friction_margin}))

    def _integrate_free(self, tau) -> None:
        kernels.free_integrate(
            self._c, self._x, np.array(tau, dtype=float), self.h, self.params.substeps
        )

    def _forces_now(self, tau):  # pragma: no cover - abstract
        raise NotImplementedError

    def _integrate_grasped(self, tau):  # pragma: no cover - abstract
        raise NotImplementedError

    def _engage(self) -> Event:  # pragma: no cover - abstract
        raise NotImplementedError


class PaperPlant(Plant):
    """Paper model: minimum-grip tip forces from the load's reference acceleration, arms
    separate."""

    model = "paper"
    compiled = True

    def __init__(self, robot: RobotParams, task: TaskParams, params: PlantParams):
        self.reference = LoadReference(task)
        super().__init__(robot, task, params)

    def _grip(self, t: float):
        """(F1, F2, Fs1y, Fs2y) N of the minimum-grip law at the reference acceleration at time
        t (s)."""
        ax, ay = model_kernels.ref_acceleration(self._tc, t)
        return model_kernels.min_grip(self._tc, ax, ay)

    def _load_now(self):
        if self._grasped:
            t = self.t
            return model_kernels.ref_position(self._tc, t) + model_kernels.ref_velocity(
                self._tc, t
            )
        return self._load

    def _forces_now(self, tau):
        return self._grip(self.t)

    def _integrate_grasped(self, tau) -> None:
        # The law has a kink where the reference x-acceleration changes sign (the squeezing arm
        # switches); the kernel splits that substep at the root so that RK4 keeps its order. The
        # stage forces' quadrature goes into the tip wrench (tip_wrench()).
        kernels.paper_integrate(
            self._c,
            self._tc,
            self._x,
            np.array(tau, dtype=float),
            self.t,
            self.h,
            self.params.substeps,
            self._wrench,
            self.dt,
        )

    def _engage(self) -> Event:
        mm = self.mismatch()
        return Event(
            self.t,
            "grasp_engaged",
            {
                "model": self.model,
                "impulse_N_s": [[0.0, 0.0], [0.0, 0.0]],
                "impulse_norm_N_s": 0.0,
                "position_correction_m": 0.0,
                "mismatch_m": [float(mm[0]), float(mm[1])],
            },
        )


class ClosedChainPlant(Plant):
    """Closed-chain model: tips rigidly on the load faces while grasped; state (p, dp), q from
    IK."""

    model = "closed_chain"
    compiled = True

    def reset(self) -> PlantState:
        self._p = None  # (px, py, vx, vy) while grasped
        return super().reset()

    def set_state(self, state: PlantState) -> None:
        """As :meth:`Plant.set_state`; a grasped state is defined by load_pos and load_vel: q and
        dq are
        recomputed from them (IK of the faces, dq = J^-1 dp), the given q, dq are ignored."""
        super().set_state(state)
        self._p = None
        if self._grasped:
            self._p = np.concatenate(
                [np.asarray(state.load_pos, dtype=float), np.asarray(state.load_vel, dtype=float)]
            )
            self._sync_joints()

    def _load_now(self):
        return self._p if self._grasped else self._load

    def _solve(self, px, py, vx, vy, tau):
        """Reduced closed-chain dynamics at load state (p, dp) m, m/s with torques tau (4,) N m.

        Returns (ax, ay, q(4), dq(4), forces (F1, F2, Fs1y, Fs2y) N).
        (M I + Lambda_1 + Lambda_2) p'' = h_1 + h_2, phi_i = Lambda_i p'' - h_i.
        """
        qw, forces = np.empty(8), np.empty(4)
        tau = np.array(tau, dtype=float)
        ax, ay, ok = model_kernels.cc_solve(self._c, self._tc, px, py, vx, vy, tau, qw, forces)
        if not ok:
            self._workspace_error(px, py)
        return ax, ay, tuple(qw[:4]), tuple(qw[4:]), tuple(forces)

    def _workspace_error(self, px, py):
        half = 0.5 * self.robot.d1
        self.arms[0].ik(px + half, py)  # raises WorkspaceError naming the arm and the point
        self.arms[1].ik(px - half, py)
        raise WorkspaceError(f"load at ({px:.6g}, {py:.6g}) m: a face is out of reach")

    def _sync_joints(self) -> None:
        """q, dq of the arms from the load state (constraint exact to IK precision)."""
        px, py, vx, vy = self._p
        _, _, q, dq, _ = self._solve(px, py, vx, vy, (0.0, 0.0, 0.0, 0.0))
        self._x = np.array(q + dq, dtype=float)

    def _forces_now(self, tau):
        px, py, vx, vy = self._p
        return self._solve(px, py, vx, vy, tau)[4]

    def _integrate_grasped(self, tau) -> None:
        tau = np.array(tau, dtype=float)
        if not kernels.cc_integrate(
            self._c, self._tc, self._p, tau, self.h, self.params.substeps, self._x, self._wrench,
            self.dt,
        ):  # fmt: skip
            self._workspace_error(self._p[0], self._p[1])

    def _engage(self) -> Event:
        """Project onto the constraint: the load stays where it rests, q_i = IK of its faces, and
        an
        inelastic impact (generalized momentum conserved) gives dp+ = (M I + sum Lambda_i)^-1 (M
        dp- +
        sum J_i^-T M_i dq_i-)."""
        robot = self.robot
        px, py, lvx, lvy = self._load
        half = 0.5 * robot.d1
        tips_before = self.tips()
        x = self._x
        dq_minus = (np.array(x[4:6]), np.array(x[6:8]))
        q_new = (
            np.array(self.arms[0].ik(px + half, py)),
            np.array(self.arms[1].ik(px - half, py)),
        )
        M = robot.load_mass
        A = M * np.eye(2)
        b = M * np.array([lvx, lvy])
        Jinv, Ms = [], []
        for i in range(2):
            Ji = jacobian(robot, i, q_new[i])
            Ki = np.linalg.inv(Ji)
            Mi = mass_matrix(robot, i, q_new[i])
            A += Ki.T @ Mi @ Ki
            b += Ki.T @ Mi @ dq_minus[i]
            Jinv.append(Ki)
            Ms.append(Mi)
        dp = np.linalg.solve(A, b)
        ke_before = 0.5 * M * (lvx * lvx + lvy * lvy) + sum(
            0.5 * dq_minus[i] @ mass_matrix(robot, i, q_new[i]) @ dq_minus[i] for i in range(2)
        )
        impulses = []
        for i in range(2):
            dq_plus = Jinv[i] @ dp
            impulses.append(
                Jinv[i].T @ Ms[i] @ (dq_plus - dq_minus[i])
            )  # impulse of the load on tip i
        self._p = np.array([px, py, dp[0], dp[1]], dtype=float)
        self._sync_joints()
        ke_after = 0.5 * float(dp @ A @ dp)
        faces = np.array([[px + half, py], [px - half, py]])
        corr = faces - tips_before
        for i in range(2):  # the impulse belongs to the period that ended here (sensor frame)
            th = float(q_new[i][0] + q_new[i][1])
            c, sn = math.cos(th), math.sin(th)
            jx, jy = float(impulses[i][0]) / self.dt, float(impulses[i][1]) / self.dt
            self._wrench[i, 0] += c * jx + sn * jy
            self._wrench[i, 1] += -sn * jx + c * jy
        return Event(
            self.t,
            "grasp_engaged",
            {
                "model": self.model,
                "impulse_N_s": [[float(v) for v in impulses[0]], [float(v) for v in impulses[1]]],
                "impulse_norm_N_s": float(
                    max(np.linalg.norm(impulses[0]), np.linalg.norm(impulses[1]))
                ),
                "load_impulse_N_s": [float(M * dp[0] - M * lvx), float(M * dp[1] - M * lvy)],
                "position_correction_m": float(
                    max(np.linalg.norm(corr[0]), np.linalg.norm(corr[1]))
                ),
                "tip_correction_m": [[float(v) for v in corr[0]], [float(v) for v in corr[1]]],
                "joint_correction_rad": [
                    float(v) for v in np.concatenate(q_new) - np.array(x[0:4])
                ],
                "load_vel_m_s": [float(dp[0]), float(dp[1])],
                "energy_loss_J": float(ke_before - ke_after),
            },
        )
