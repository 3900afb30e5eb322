"""Grip-force controller: regulates the grasp's internal wrench from measured tip forces.

No rclpy (the node is ``grip_controller_node``). The paper's per-joint controllers track their
joints; nothing in them controls how hard the two tips squeeze the load. With the load held, the
tip forces split into an *external* part (their sum, which moves the load) and an *internal* part
(Uchiyama's symmetric formulation), which a torque ``J_1^T h_1 + J_2^T h_2`` with ``h_1 = -h_2``
changes without changing any motion (MODEL-NOTES item 2). This controller closes a loop on it.

Sign conventions (MODEL-NOTES): the load exerts ``phi_1 = (F1, -Fs1y)`` on tip 1 and
``phi_2 = (-F2, -Fs2y)`` on tip 2 (world frame, N); F1, F2 > 0 squeeze, Fs1y, Fs2y are the
in-plane friction forces on the load. The internal wrench is

* the squeeze ``F_int = (F1 + F2) / 2`` (N), and
* the shear ``S_int = (Fs1y - Fs2y) / 2`` (N): equal and opposite in-plane friction at the two
  faces, a moment ``d1 S_int`` on the load that a translating load cannot take (Eq. 1 wants
  Fs1y = Fs2y).

The command is the internal force pair ``h_1 = (-f, s)``, ``h_2 = (f, -s)`` (forces the tips
exert on the load): F1 and F2 both grow by f, the shear by s; the torques are ``J_i(q_i)^T h_i``
at the measured joint angles.

Targets, per sample, from the load's reference acceleration ``a`` (m/s^2):

* ``F_req = (F1 + F2) / 2`` of the minimum-grip law (``min_grip_forces``), ``f_min + M |a_x| / 2``
  with ``f_min = sqrt((M a_y / 2)^2 + (M g / 2)^2) / mu``: the least squeeze at which the
  less-loaded face just holds (Eqs. 12-13 at equality) while the other also carries ``M a_x``;
* ``F_des = max(s F_req, F_noise)``, s = ``squeeze_safety_factor``. ``F_noise`` keeps both friction
  cones closed against z standard deviations (``noise_allowance_sigmas``) of the measured
  sample-to-sample force fluctuation (:meth:`GripController.targets`); z = 0 gives s F_req;
* the shear target is 0.

Before the grasp (t < t_grasp, the load still on its support) the torques are zero until both
tips sense contact: each tip's measured normal force (F1, F2), averaged over the last
``pregrasp_window_s``, above ``pregrasp_contact_N``. From then on the loop runs with the targets of
t_grasp (the squeeze the cones need the instant the support goes), so the grasp is established
before the load hangs on it, as a gripper closes before it lifts. The target rises from 0 to F_des
over ``pregrasp_ramp_s`` rather than stepping (a 77 N m torque step in one sample otherwise).
Where the tips cannot touch before t_grasp (the closed-chain model: no contact before the chain
closes) nothing changes: the readings are zero (plus sensor noise, which the window's mean keeps
below the threshold).

Law: feed-forward ``f = F_des`` plus, per channel, a fuzzy PI correction: the paper's PI part
(Eqs. 15, 20-22) with its own scaling factors and terms on the force error e (N),
``c(k) = c(k-1) + SFdu F(SFe e, SFde de)``, ``de = (e(k) - e(k-1)) / dt``, the same Mamdani engine
as the joint controllers, the correction clamped to ``correction_limit_N`` (anti-windup, e.g. after
a release). The measured forces are those of the last control period (what a wrist sensor reads at
t_k), never the force that this sample's answer will cause.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from dualarm_model.closed_chain import ClosedChainModel
from dualarm_model.kinematics import jacobian
from dualarm_model.load_reference import LoadReference, min_grip_forces
from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_msgs_util.timing import step_time

from .fuzzy import FuzzySystem
from .params import GripParams

__all__ = [
    "FuzzyPI",
    "GripController",
    "GripOutput",
    "face_forces",
    "internal_torques",
    "internal_wrench",
    "required_squeeze",
    "sensor_to_world",
]


def sensor_to_world(forces, q) -> np.ndarray:
    """World-frame forces (2, 2) N from per-tip sensor-frame forces ``forces`` (2, >= 2) N (fx, fy
    first) at joint angles ``q`` (4,) rad. Tip i's sensor frame is turned by theta_i = q_i1 + q_i2
    (the direction of link 2; docs/interfaces.md, ``arm<i>/tip_wrench``): f_w = R(theta) f_s."""
    f = np.asarray(forces, dtype=float)
    out = np.empty((2, 2))
    for i in (0, 1):
        th = float(q[2 * i]) + float(q[2 * i + 1])
        c, s = math.cos(th), math.sin(th)
        fx, fy = float(f[i, 0]), float(f[i, 1])
        out[i, 0] = c * fx - s * fy
        out[i, 1] = s * fx + c * fy
    return out


def face_forces(phi) -> tuple[float, float, float, float]:
    """(F1, F2, Fs1y, Fs2y) N from the forces ``phi`` (2, 2) N the load exerts on tip 1 and tip 2
    (world)."""
    return float(phi[0][0]), -float(phi[1][0]), -float(phi[0][1]), -float(phi[1][1])


def internal_wrench(F1: float, F2: float, Fs1y: float, Fs2y: float) -> tuple[float, float]:
    """(squeeze (F1 + F2)/2, shear (Fs1y - Fs2y)/2) in N."""
    return 0.5 * (F1 + F2), 0.5 * (Fs1y - Fs2y)


def required_squeeze(robot: RobotParams, load_acc) -> float:
    """(F1 + F2)/2 (N) of the minimum-grip law for a load accelerating at ``load_acc`` (2,)
    m/s^2."""
    g = min_grip_forces(robot, load_acc)
    return 0.5 * (g.F1 + g.F2)


def internal_torques(robot: RobotParams, q, squeeze: float, shear: float) -> np.ndarray:
    """Joint torques (4,) N m, ``J_1^T h_1`` and ``J_2^T h_2`` with h_1 = (-squeeze, shear) =
    -h_2 (N), at joint angles ``q`` (4,) rad: they change the internal wrench only."""
    q = np.asarray(q, dtype=float)
    tau = np.empty(4)
    j1 = jacobian(robot, 0, q[0:2])
    j2 = jacobian(robot, 1, q[2:4])
    hx, hy = -float(squeeze), float(shear)
    tau[0] = j1[0, 0] * hx + j1[1, 0] * hy
    tau[1] = j1[0, 1] * hx + j1[1, 1] * hy
    tau[2] = -(j2[0, 0] * hx + j2[1, 0] * hy)
    tau[3] = -(j2[0, 1] * hx + j2[1, 1] * hy)
    return tau


class FuzzyPI:
    """The paper's fuzzy PI part on one force channel (N):
    ``c(k) = clip(c(k-1) + SFdu F(SFe e, SFde de), +-limit)``."""

    def __init__(
        self, fuzzy: FuzzySystem, sf_e: float, sf_de: float, sf_du: float, dt: float, limit: float
    ):
        self._F = fuzzy.evaluate_scalar
        self.sf_e, self.sf_de, self.sf_du, self.dt, self.limit = sf_e, sf_de, sf_du, dt, limit
        self.reset()

    def reset(self) -> None:
        self.c = 0.0
        self._e_prev = None

    def step(self, e: float) -> float:
        """One sample with force error e (N); returns the correction (N)."""
        de = 0.0 if self._e_prev is None else (e - self._e_prev) / self.dt
        self._e_prev = e
        c = self.c + self.sf_du * self._F(self.sf_e * e, self.sf_de * de)
        lim = self.limit
        self.c = -lim if c < -lim else (lim if c > lim else c)
        return self.c


class GripOutput(NamedTuple):
    """One sample: torques (4,) N m and what they came from (N)."""

    tau: np.ndarray
    squeeze_req: float  # F_req
    squeeze_des: float  # F_des
    squeeze: float  # measured F_int (nan before the loop engages)
    shear: float  # measured S_int
    squeeze_cmd: float  # f
    shear_cmd: float  # s
    sigma_normal: float  # estimated per-sample std of a face's normal force
    sigma_tangential: float
    squeeze_ff: float = 0.0  # -(the squeeze the joint commands cause), in f
    shear_ff: float = 0.0  # -(the shear the joint commands cause), in s


class GripController:
    """Grip-force controller of a task. Call :meth:`step` once per sample k = 0..N."""

    def __init__(self, robot: RobotParams, task: TaskParams, params: GripParams):
        self.robot, self.task, self.params = robot, task, params
        fz = params.fuzzy_system()
        dt = float(task.dt)
        p = params
        #: first sample of the grasp (the plant's: the end of the step that reaches t_grasp)
        self.k_grasp = int(math.ceil(task.t_grasp / task.dt - 1e-9))
        lim = p.correction_limit
        self._pi_sq = FuzzyPI(fz, p.squeeze_sf_e, p.squeeze_sf_de, p.squeeze_sf_du, dt, lim)
        self._pi_sh = FuzzyPI(fz, p.shear_sf_e, p.shear_sf_de, p.shear_sf_du, dt, lim)
        # The reading of sample k_grasp is the engagement period's (the impact): the fluctuation
        # estimate starts with the next one.
        self._k_noise = self.k_grasp + 1
        self._a_min = dt / p.noise_time_constant
        self._load_ref = LoadReference(task)
        self._n_window = max(1, int(round(p.pregrasp_window / dt)))
        self._n_ramp = int(round(p.pregrasp_ramp / dt))
        self._model = ClosedChainModel(robot, task) if p.decoupling_gain > 0.0 else None
        self.reset()

    def load_acc(self, k: int) -> np.ndarray:
        """The load's reference acceleration (2,) m/s^2 at t_k (Eqs. 29-30, a function of time
        only): what the engine and the node both pass to :meth:`step`."""
        return self._load_ref.acceleration(step_time(k, self.task.dt))

    def reset(self) -> None:
        self._pi_sq.reset()
        self._pi_sh.reset()
        self._f_prev = 0.0
        self._s_prev = 0.0
        self._w_prev = None
        self._n = 0
        self.var_n = 0.0
        self.var_t = 0.0
        self._window: list[tuple[float, float]] = []
        #: first sample at which the loop ran (before k_grasp: the pre-grasp squeeze), or None
        self.k_engaged: int | None = None

    def _update_noise(self, F1, F2, Fs1y, Fs2y) -> None:
        # The face forces without this controller's own last command: joint loops + disturbances.
        # Their sample-to-sample difference has variance 2 sigma^2 for white fluctuation.
        w = (F1 - self._f_prev, F2 - self._f_prev, Fs1y - self._s_prev, Fs2y + self._s_prev)
        if self._w_prev is not None:
            d0, d1, d2, d3 = (a - b for a, b in zip(w, self._w_prev))
            self._n += 1
            a = max(self._a_min, 1.0 / self._n)
            self.var_n += a * (0.25 * (d0 * d0 + d1 * d1) - self.var_n)
            self.var_t += a * (0.25 * (d2 * d2 + d3 * d3) - self.var_t)
        self._w_prev = w

    def targets(self, load_acc) -> tuple[float, float]:
        """(F_req, F_des) N for the load's reference acceleration ``load_acc`` (2,) m/s^2.

        F_noise: each face must hold with its tangential force |M a_y / 2| + z sigma_t and its
        normal force z sigma_n below the nominal, i.e. a squeeze of
        ``sqrt((|M a_y|/2 + z sigma_t)^2 + (M g / 2)^2) / mu + z sigma_n + M |a_x| / 2``.
        """
        robot = self.robot
        F_req = required_squeeze(robot, load_acc)
        F_des = self.params.safety_factor * F_req
        z = self.params.noise_sigmas
        if z > 0.0 and self._n > 0:
            M = robot.load_mass
            fs = 0.5 * M * abs(float(load_acc[1])) + z * math.sqrt(self.var_t)
            F_noise = (
                math.hypot(fs, 0.5 * M * robot.g) / robot.mu
                + z * math.sqrt(self.var_n)
                + 0.5 * M * abs(float(load_acc[0]))
            )
            F_des = max(F_des, F_noise)
        return F_req, F_des

    def _contact_sensed(self, F1: float, F2: float) -> bool:
        """Both tips' normal forces, averaged over the window, above the contact threshold."""
        w = self._window
        w.append((F1, F2))
        n = self._n_window
        if len(w) > n:
            del w[0]
        if len(w) < n:
            return False
        lim = self.params.pregrasp_contact
        return sum(a for a, _ in w) / n > lim and sum(b for _, b in w) / n > lim

    def step(self, k: int, q, load_acc, phi, dq=None, u=None) -> GripOutput:
        """Sample k: joint angles ``q`` (4,) rad at t_k, the load's reference acceleration
        ``load_acc`` (2,) m/s^2 at t_k, and ``phi`` (2, 2) N, the forces the load exerted on tip 1
        and tip 2 (world frame) as measured over the last control period. Before the grasp
        (k < k_grasp): zero torque until both tips sense contact (``pregrasp_squeeze_enabled``),
        then the loop with the targets of t_grasp.

        With ``command_decoupling_gain`` kappa > 0, from k_grasp on also ``dq`` (4,) rad/s, the
        joint rates of s_k, and ``u`` (4,) N m, the joint controllers' commands answering s_k:
        kappa times the internal wrench (F_u, S_u) that the rigid closed-chain model predicts for
        u at s_k is taken out of the command (f = F_des - kappa F_u + c_sq, s = -kappa S_u +
        c_sh), so the PIs are left with what the model misses (disturbances, sensor noise, a
        compliant contact)."""
        F1, F2, Fs1y, Fs2y = face_forces(phi)
        if k < self.k_grasp:
            if self.k_engaged is None and not (
                self.params.pregrasp and self._contact_sensed(F1, F2)
            ):
                return GripOutput(np.zeros(4), 0.0, 0.0, math.nan, math.nan, 0.0, 0.0, 0.0, 0.0)
            load_acc = self.load_acc(self.k_grasp)
        if self.k_engaged is None:
            self.k_engaged = k
        sq, sh = internal_wrench(F1, F2, Fs1y, Fs2y)
        if k >= self._k_noise:
            self._update_noise(F1, F2, Fs1y, Fs2y)
        F_req, F_des = self.targets(load_acc)
        n = k - self.k_engaged + 1
        if self.k_engaged < self.k_grasp and n < self._n_ramp:
            F_des *= n / self._n_ramp  # the pre-grasp squeeze's ramp
        ff_f = ff_s = 0.0
        if self._model is not None and k >= self.k_grasp:
            if u is None or dq is None:
                raise ValueError(
                    "command decoupling needs the joint rates dq and the joint commands u of "
                    f"state {k} (command_decoupling_gain 0 runs without them)"
                )
            F_u, S_u = self._model.internal_wrench(q, dq, u)
            kappa = self.params.decoupling_gain
            ff_f, ff_s = -kappa * F_u, -kappa * S_u
        f = F_des + ff_f + self._pi_sq.step(F_des - sq)
        s = ff_s + self._pi_sh.step(-sh)
        self._f_prev, self._s_prev = f, s
        return GripOutput(
            internal_torques(self.robot, q, f, s),
            F_req,
            F_des,
            sq,
            sh,
            f,
            s,
            math.sqrt(self.var_n),
            math.sqrt(self.var_t),
            ff_f,
            ff_s,
        )
