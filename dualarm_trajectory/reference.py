"""Reference motion of both arms: approach, transport (Eqs. 29-30), joint references. No rclpy.

* Approach, ``0 <= t < t_grasp``: each tip moves on a straight line from its home position
  (``fk`` of ``task.q0``) to its grasp point, time-scaled by a quintic (minimum-jerk) or septic
  polynomial, so it arrives at ``t_grasp`` with zero velocity and acceleration. Arm 1's grasp point
  is the load's right face ``load_initial + (d1/2, 0)``, arm 2's the left face ``- (d1/2, 0)``.
  Because the path is a straight line run monotonically, a tip that starts outside its face (arm 1:
  x >= right face; arm 2: x <= left face) stays outside until contact.
* Transport, ``t >= t_grasp``: tips = load reference (``LoadReference``, analytic) -/+ (d1/2, 0).
  The load reference acceleration jumps at ``t_grasp`` from 0 to ``-2 a (p_i - p_f)`` (the paper's
  Eqs. 29-30 start with non-zero acceleration); position and velocity are continuous.
* Joint references: ``q = ik(tip)`` on each arm's elbow branch, ``dq = J^-1 dtip``,
  ``ddq = J^-1 (ddtip - Jdot dq)``; analytic, no numerical differentiation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams

from dualarm_model import kernels as model_kernels
from dualarm_model.kinematics import WorkspaceError, fk, ik, jacobian, jacobian_dot
from dualarm_model.load_reference import LoadReference

from . import kernels as K
from .grip import GripFeedForward
from .params import TrajectoryParams

PHASES = ("approach", "transport")


class TrajectoryError(ValueError):
    """A reference the arms cannot follow. ``time`` (s), ``point`` (2,) m tip target, ``arm``
    (0/1),
    ``margin`` (m for the workspace, |sin(elbow)| for a singularity), ``required`` (the parameter),
    ``kind`` ("workspace" | "singularity")."""

    def __init__(
        self,
        message: str,
        *,
        time: float,
        point,
        arm: int,
        margin: float,
        required: float,
        kind: str,
    ):
        super().__init__(message)
        self.time = float(time)
        self.point = np.array(point, dtype=float)
        self.arm = int(arm)
        self.margin = float(margin)
        self.required = float(required)
        self.kind = kind


@dataclass(frozen=True)
class Reference:
    """Reference at one time. Joint arrays (4,) in JOINT_NAMES order; tip arrays (2, 2), row =
    arm."""

    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    ddq: np.ndarray  # rad/s^2
    tau_ff: np.ndarray  # N m, grip feed-forward (zero in the approach or when disabled)
    load_pos: np.ndarray  # (2,) m, load centre reference (load_initial during the approach)
    load_vel: np.ndarray  # (2,) m/s
    load_acc: np.ndarray  # (2,) m/s^2
    tips: np.ndarray  # (2, 2) m, tip targets
    phase: str  # "approach" | "transport"
    t: float = 0.0  # s
    tip_vel: np.ndarray | None = None  # (2, 2) m/s
    tip_acc: np.ndarray | None = None  # (2, 2) m/s^2
    squeeze: float = 0.0  # N, grip feed-forward squeeze f


@dataclass(frozen=True)
class CheckReport:
    """What ``check()`` saw over the run: smallest margins (per arm) and where, largest joint
    speeds."""

    times: int  # samples checked
    min_singularity_margin: tuple[float, float]  # min |sin(elbow)| of arm 1, arm 2
    t_min_singularity_margin: tuple[float, float]  # s
    min_workspace_margin: tuple[float, float]  # m
    t_min_workspace_margin: tuple[float, float]  # s
    max_abs_dq: np.ndarray  # (4,) rad/s
    max_abs_ddq: np.ndarray  # (4,) rad/s^2


def _profile(name: str, tau: float) -> tuple[float, float, float]:
    """Time scaling s(tau), ds/dtau, d2s/dtau2 on tau in [0, 1] (clamped)."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    u = 1.0 - tau
    if name == "quintic":
        return (
            tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau),
            30.0 * tau * tau * u * u,
            60.0 * tau * u * (1.0 - 2.0 * tau),
        )
    if name == "septic":
        return (
            tau**4 * (35.0 - 84.0 * tau + 70.0 * tau * tau - 20.0 * tau**3),
            140.0 * tau**3 * u**3,
            420.0 * tau * tau * u * u * (1.0 - 2.0 * tau),
        )
    raise ValueError(f"unknown approach profile {name!r}")


def _solve2(J: np.ndarray, b0: float, b1: float) -> tuple[float, float]:
    """x = J^-1 b for a 2x2 J (explicit inverse: cheaper than numpy.linalg for one tiny system)."""
    a, b, c, d = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
    det = a * d - b * c
    return (d * b0 - b * b1) / det, (a * b1 - c * b0) / det


class TrajectoryGenerator:
    """Reference of the whole task. ``sample(t)`` is deterministic and cheap (a few tens of µs)."""

    def __init__(self, robot: RobotParams, task: TaskParams, params: TrajectoryParams):
        self.robot = robot
        self.task = task
        self.params = params
        self.load_ref = LoadReference(task)
        self.grip = GripFeedForward(robot, task, params)
        self.t_grasp = float(task.t_grasp)
        q0 = np.asarray(task.q0, dtype=float)
        #: (2, 2) m: home tips (fk of q0) and grasp points (load faces at load_initial).
        self.home_tips = np.array([fk(robot, 0, q0[0:2]), fk(robot, 1, q0[2:4])])
        half = np.array([0.5 * robot.d1, 0.0])
        p_i = np.asarray(task.load_initial, dtype=float)
        self.grasp_tips = np.array([p_i + half, p_i - half])
        self._half = half
        _profile(params.approach_profile, 0.5)  # fail early on a bad name
        self._arms = model_kernels.arm_constants(robot)  # the compiled core's constants
        self._tc = model_kernels.task_constants(robot, task)
        self._trc = K.traj_constants(self)
        K.traj_sample(self._arms, self._tc, self._trc, 0.0, np.empty(K.O_N))  # load the kernel now

    # -- tip space
    # ---------------------------------------------------------------------------------
    def tip_targets(self, t: float):
        """Tip positions, velocities, accelerations (each (2, 2), row = arm), load pos/vel/acc
        (2,), phase."""
        lr = self.load_ref
        if t < self.t_grasp:
            T = self.t_grasp
            s, ds, dds = _profile(self.params.approach_profile, t / T)
            d = self.grasp_tips - self.home_tips
            tips = self.home_tips + s * d
            vel = (ds / T) * d
            acc = (dds / (T * T)) * d
            p = lr.p_i.copy()
            return tips, vel, acc, p, np.zeros(2), np.zeros(2), "approach"
        p, v, a = lr.position(t), lr.velocity(t), lr.acceleration(t)
        tips = np.array([p + self._half, p - self._half])
        return tips, np.array([v, v]), np.array([a, a]), p, v, a, "transport"

    # -- joint space
    # -------------------------------------------------------------------------------
    def _arm_joints(self, t: float, arm: int, p, v, a):
        try:
            q = ik(self.robot, arm, p)
        except WorkspaceError as exc:
            raise TrajectoryError(
                f"t = {t:.6g} s: {exc}",
                time=t,
                point=p,
                arm=arm,
                margin=self._workspace_margin(arm, p),
                required=self.params.workspace_margin,
                kind="workspace",
            ) from None
        J = jacobian(self.robot, arm, q)
        dq = _solve2(J, v[0], v[1])
        Jd = jacobian_dot(self.robot, arm, q, dq)
        ddq = _solve2(
            J,
            a[0] - Jd[0, 0] * dq[0] - Jd[0, 1] * dq[1],
            a[1] - Jd[1, 0] * dq[0] - Jd[1, 1] * dq[1],
        )
        return q, dq, ddq

    def sample(self, t: float) -> Reference:
        """Reference at time t (s). Raises TrajectoryError if a tip target is out of reach.

        Computed by the compiled core (``kernels.traj_sample``, numba), the function the in-process
        engine's fused loop calls, so a trajectory node and the engine give the same bits."""
        o = np.empty(K.O_N)
        arm = K.traj_sample(self._arms, self._tc, self._trc, float(t), o)
        if arm >= 0:
            tips = self.tip_targets(t)[0]
            self._arm_joints(t, arm, tips[arm], (0.0, 0.0), (0.0, 0.0))  # raises TrajectoryError
        return Reference(
            q=o[K.O_Q : K.O_Q + 4].copy(),
            dq=o[K.O_DQ : K.O_DQ + 4].copy(),
            ddq=o[K.O_DDQ : K.O_DDQ + 4].copy(),
            tau_ff=o[K.O_FF : K.O_FF + 4].copy(),
            load_pos=o[K.O_LP : K.O_LP + 2].copy(),
            load_vel=o[K.O_LV : K.O_LV + 2].copy(),
            load_acc=o[K.O_LA : K.O_LA + 2].copy(),
            tips=o[K.O_TIPS : K.O_TIPS + 4].reshape(2, 2).copy(),
            phase=PHASES[int(o[K.O_PHASE])],
            t=float(t),
            tip_vel=o[K.O_TV : K.O_TV + 4].reshape(2, 2).copy(),
            tip_acc=o[K.O_TA : K.O_TA + 4].reshape(2, 2).copy(),
            squeeze=float(o[K.O_SQ]),
        )

    # -- pre-run check
    # -----------------------------------------------------------------------------
    def _workspace_margin(self, arm: int, p) -> float:
        """Distance (m) of ``p`` from the boundary of the arm's reach annulus; negative outside."""
        L1, L2 = float(self.robot.L[2 * arm]), float(self.robot.L[2 * arm + 1])
        b = self.robot.base(arm)
        r = math.hypot(p[0] - b[0], p[1] - b[1])
        return min(r - abs(L1 - L2), (L1 + L2) - r)

    def check_times(self) -> np.ndarray:
        """Sample times (s) of :meth:`check`: [0, t_end] at check_step, plus t_grasp and t_end."""
        t_end = float(self.task.t_end)
        n = int(math.floor(t_end / self.params.check_step + 1e-9))
        ts = np.arange(n + 1) * self.params.check_step
        ts = np.union1d(
            ts[ts <= t_end], [self.t_grasp, t_end] if self.t_grasp <= t_end else [t_end]
        )
        return ts

    def check(self) -> CheckReport:
        """Sample the whole run; raise TrajectoryError (time, point, margin) at the first sample
        whose tip target is closer to the reach boundary than ``workspace_margin`` or whose elbow
        is closer to a singularity than ``singularity_margin``. Returns what it saw.

        The compiled core computes every sample at once; when one fails, the sample-by-sample
        loop (:meth:`check_stepwise`) runs to name it."""
        pr = self.params
        ts = np.ascontiguousarray(self.check_times(), dtype=float)
        o = np.empty((len(ts), K.O_N))
        if K.traj_batch(self._arms, self._tc, self._trc, ts, o) >= 0:
            return self.check_stepwise()
        w = np.empty((len(ts), 2))
        s = np.abs(np.sin(o[:, [K.O_Q + 1, K.O_Q + 3]]))
        for arm in (0, 1):
            L1, L2 = float(self.robot.L[2 * arm]), float(self.robot.L[2 * arm + 1])
            b = self.robot.base(arm)
            r = np.hypot(o[:, K.O_TIPS + 2 * arm] - b[0], o[:, K.O_TIPS + 2 * arm + 1] - b[1])
            w[:, arm] = np.minimum(r - abs(L1 - L2), (L1 + L2) - r)
        if np.any(w < pr.workspace_margin) or np.any(s < pr.singularity_margin):
            return self.check_stepwise()
        i_s, i_w = np.argmin(s, axis=0), np.argmin(w, axis=0)
        return CheckReport(
            times=len(ts),
            min_singularity_margin=tuple(float(s[i_s[a], a]) for a in (0, 1)),
            t_min_singularity_margin=tuple(float(ts[i_s[a]]) for a in (0, 1)),
            min_workspace_margin=tuple(float(w[i_w[a], a]) for a in (0, 1)),
            t_min_workspace_margin=tuple(float(ts[i_w[a]]) for a in (0, 1)),
            max_abs_dq=np.abs(o[:, K.O_DQ : K.O_DQ + 4]).max(axis=0),
            max_abs_ddq=np.abs(o[:, K.O_DDQ : K.O_DDQ + 4]).max(axis=0),
        )

    def check_stepwise(self) -> CheckReport:
        """:meth:`check` one sample at a time in Python: names the first failing sample."""
        pr = self.params
        ts = self.check_times()
        min_s = [math.inf, math.inf]
        t_s = [0.0, 0.0]
        min_w = [math.inf, math.inf]
        t_w = [0.0, 0.0]
        max_dq = np.zeros(4)
        max_ddq = np.zeros(4)
        for t in ts:
            t = float(t)
            tips, vel, acc, *_ = self.tip_targets(t)
            for arm in (0, 1):
                p = tips[arm]
                w = self._workspace_margin(arm, p)
                if w < pr.workspace_margin:
                    raise TrajectoryError(
                        f"arm {arm + 1} at t = {t:.6g} s: tip target ({p[0]:.6g}, {p[1]:.6g}) m "
                        f"is "
                        f"{w:.6g} m from the boundary of its reach (margin required: "
                        f"{pr.workspace_margin:.6g} m; "
                        f"negative = out of reach)",
                        time=t,
                        point=p,
                        arm=arm,
                        margin=w,
                        required=pr.workspace_margin,
                        kind="workspace",
                    )
                q, dq, ddq = self._arm_joints(t, arm, p, vel[arm], acc[arm])
                s = abs(math.sin(q[1]))
                if s < pr.singularity_margin:
                    raise TrajectoryError(
                        f"arm {arm + 1} at t = {t:.6g} s: tip target ({p[0]:.6g}, {p[1]:.6g}) m "
                        f"needs elbow "
                        f"angle {q[1]:.6g} rad, singularity margin |sin(elbow)| = {s:.6g} < "
                        f"{pr.singularity_margin:.6g} required",
                        time=t,
                        point=p,
                        arm=arm,
                        margin=s,
                        required=pr.singularity_margin,
                        kind="singularity",
                    )
                if s < min_s[arm]:
                    min_s[arm], t_s[arm] = s, t
                if w < min_w[arm]:
                    min_w[arm], t_w[arm] = w, t
                j = 2 * arm
                max_dq[j : j + 2] = np.maximum(max_dq[j : j + 2], np.abs(dq))
                max_ddq[j : j + 2] = np.maximum(max_ddq[j : j + 2], np.abs(ddq))
        return CheckReport(
            times=len(ts),
            min_singularity_margin=tuple(min_s),
            t_min_singularity_margin=tuple(t_s),
            min_workspace_margin=tuple(min_w),
            t_min_workspace_margin=tuple(t_w),
            max_abs_dq=max_dq,
            max_abs_ddq=max_ddq,
        )
