"""The ``mujoco`` plant model: both arms and the load on the MuJoCo physics engine. No rclpy.

The MJCF model is generated at start-up (:func:`build_mjcf`) from the robot and task parameters
(masses, inertias, lengths, centres of mass, joint damping, base positions, load mass and width,
mu, g) and the plant's ``mujoco_*`` settings; no number is written twice. Two planar two-link arms
on hinge joints about z move in the horizontal plane z = 0, gravity along -z. Each fingertip is a
sphere of radius r centred on the paper's tip point (the end of link 2), the load a box whose
x-faces are d1 - 2 r apart: with both spheres touching, the tip points are exactly d1 apart, as in
the paper's kinematics (Eq. 8), and the contact normals pass through the tip points. The load is
welded to the world (the support it rests on) until the grasp engages at t_grasp; from then on only
the friction of the two soft contacts holds it. Torques are held over dt (``ctrl`` of four motor
actuators) and integrated with ``dt / mujoco_timestep_s`` physics steps.

Sign conventions as in :mod:`dualarm_sim.plant`: the load exerts phi_1 = (F1, -Fs1y, -Fs1z) on
tip 1 and phi_2 = (-F2, -Fs2y, -Fs2z) on tip 2; Fs_iz > 0 carries the load's weight.
"""

from __future__ import annotations

import math
import numpy as np

from dualarm_msgs_util.robot import RobotParams, TaskParams
from dualarm_model.kinematics import fk

from .params import PlantParams
from .plant import INF, Event, Interaction, Plant, PlantState, total_torque

JOINTS = ("arm1_joint1", "arm1_joint2", "arm2_joint1", "arm2_joint2")
TIP_GEOMS = ("arm1_tip", "arm2_tip")


def _f(x: float) -> str:
    return repr(float(x))


def _v(*xs) -> str:
    return " ".join(_f(x) for x in xs)


def substeps_of(task: TaskParams, params: PlantParams) -> int:
    """Physics steps per control period: dt / mujoco_timestep_s, which must be an integer."""
    n = task.dt / params.mujoco_timestep_s
    ni = int(round(n))
    if ni < 1 or abs(n - ni) > 1e-9 * max(1.0, n):
        raise ValueError(
            f"plant.mujoco_timestep_s = {params.mujoco_timestep_s!r} s does not divide "
            f"dt_s = {task.dt!r} s"
        )
    return ni


def build_mjcf(robot: RobotParams, task: TaskParams, params: PlantParams) -> str:
    """The MJCF (XML) of the two arms and the load, from the parameters alone."""
    r = params.mujoco_fingertip_radius_m
    hx = 0.5 * robot.d1 - r
    if hx <= 0.0:
        raise ValueError(
            f"plant.mujoco_fingertip_radius_m = {r!r} m: must be below load_width_m / 2 "
            f"= {0.5 * robot.d1!r} m"
        )
    for i, inertia in enumerate(robot.inertia):
        if inertia <= 0.0:
            raise ValueError(
                f"link_inertia_kg_m2[{i}] = {inertia!r}: the mujoco model needs a positive "
                "link inertia"
            )
    hy, hz = 0.5 * params.mujoco_load_depth_m, 0.5 * params.mujoco_load_height_m
    h = task.dt / substeps_of(task, params)
    tc, dr = params.mujoco_solref
    solref = _v(tc, dr)
    solimp = _v(*params.mujoco_solimp)
    wtc, wdr = params.mujoco_weld_solref
    arms = []
    for arm in (0, 1):
        i, j = 2 * arm, 2 * arm + 1
        b = robot.base(arm)
        n = arm + 1
        # only I_zz acts on a hinge about z; I_xx = I_yy = I_i make a valid body
        in1 = _v(*[robot.inertia[i]] * 3)
        in2 = _v(*[robot.inertia[j]] * 3)
        arms.append(f"""
    <body name="arm{n}_link1" pos="{_v(b[0], b[1], 0.0)}">
      <joint name="arm{n}_joint1" type="hinge" axis="0 0 1" damping="{_f(robot.b[i])}"/>
      <inertial pos="{_v(robot.a[i], 0, 0)}" mass="{_f(robot.m[i])}" diaginertia="{in1}"/>
      <body name="arm{n}_link2" pos="{_v(robot.L[i], 0, 0)}">
        <joint name="arm{n}_joint2" type="hinge" axis="0 0 1" damping="{_f(robot.b[j])}"/>
        <inertial pos="{_v(robot.a[j], 0, 0)}" mass="{_f(robot.m[j])}" diaginertia="{in2}"/>
        <body name="arm{n}_fingertip" pos="{_v(robot.L[j], 0, 0)}">
          <geom name="arm{n}_tip" type="sphere" size="{_f(r)}" contype="1" conaffinity="2"
                mass="0"/>
          <site name="arm{n}_tip"/>
        </body>
      </body>
    </body>""")
    p0 = task.load_initial
    actuators = "\n".join(f'    <motor name="{jn}" joint="{jn}" gear="1"/>' for jn in JOINTS)
    friction = _v(robot.mu, params.mujoco_torsional_friction_m, 0)
    return f"""<mujoco model="dualarm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(h)}" gravity="{_v(0, 0, -robot.g)}"
          integrator="{params.mujoco_integrator}" cone="{params.mujoco_cone}"
          impratio="{_f(params.mujoco_impratio)}"
          noslip_iterations="{params.mujoco_noslip_iterations}"
          iterations="{params.mujoco_solver_iterations}"
          tolerance="{_f(params.mujoco_solver_tolerance)}"/>
  <default>
    <geom condim="{params.mujoco_condim}" friction="{friction}" solref="{solref}"
          solimp="{solimp}" contype="0" conaffinity="0"/>
  </default>
  <worldbody>{"".join(arms)}
    <body name="load" pos="{_v(p0[0], p0[1], 0.0)}">
      <freejoint name="load"/>
      <geom name="load" type="box" size="{_v(hx, hy, hz)}" mass="{_f(robot.load_mass)}"
            contype="2" conaffinity="1"/>
    </body>
  </worldbody>
  <equality>
    <weld name="load_support" body1="load" solref="{_v(wtc, wdr)}" solimp="{solimp}"/>
  </equality>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <force name="arm1_tip_force" site="arm1_tip"/>
    <torque name="arm1_tip_torque" site="arm1_tip"/>
    <force name="arm2_tip_force" site="arm2_tip"/>
    <torque name="arm2_tip_torque" site="arm2_tip"/>
  </sensor>
</mujoco>
"""


class MujocoPlant(Plant):
    """Both arms and the load on MuJoCo (docs/plant.md, "mujoco model").

    Same interface as the other models. ``grasped``: the support has been removed (t >= t_grasp)
    and the load has not dropped; ``released``: it dropped (fell ``mujoco_drop_height_m`` below
    the grasp height, or nothing touched it for ``mujoco_contact_loss_s``). ``interaction`` reports
    the actual contact forces of MuJoCo's constraint solver at the current state with the given
    torques (``mj_forward``; the first physics step of :meth:`step` applies exactly these forces).
    Events: ``grasp_engaged`` when the support is removed, ``slip`` / ``slip_end`` when the
    largest tangential speed at a tip contact crosses ``mujoco_slip_speed_m_s``, ``drop``.
    """

    model = "mujoco"

    def __init__(self, robot: RobotParams, task: TaskParams, params: PlantParams):
        import mujoco

        self._mj = mujoco
        self.n_physics = substeps_of(task, params)
        self.xml = build_mjcf(robot, task, params)
        self.m = mujoco.MjModel.from_xml_string(self.xml)
        self.d = mujoco.MjData(self.m)
        m = self.m
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINTS]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._vadr = np.array([m.jnt_dofadr[j] for j in jid])
        lj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "load")
        self._lq, self._lv = int(m.jnt_qposadr[lj]), int(m.jnt_dofadr[lj])
        self._load_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "load")
        self._tip_geoms = tuple(
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in TIP_GEOMS
        )
        self._tip_sites = tuple(
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in TIP_GEOMS
        )
        self._elliptic = params.mujoco_cone == "elliptic"
        self._lost_after = max(1, int(round(params.mujoco_contact_loss_s / task.dt)))
        self._f6 = np.zeros(6)
        super().__init__(robot, task, params)

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> PlantState:
        mj, m, d = self._mj, self.m, self.d
        mj.mj_resetData(m, d)
        d.qpos[self._qadr] = self.task.q0
        d.qpos[self._lq : self._lq + 7] = (
            self.task.load_initial[0],
            self.task.load_initial[1],
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
        )
        d.eq_active[0] = 1
        mj.mj_forward(m, d)
        self._k = 0
        self._grasped = self._released = self._engaged = False
        self._holding = True
        self._z_grasp = 0.0
        self._wrench = np.zeros((2, 6))
        self._first_contact_t = [None, None]
        self._free_periods = 0  # control periods in a row without any load-tip force
        self._cache_key = None
        self._cache_val = None
        self._contacts = None
        return self.state

    @property
    def state(self) -> PlantState:
        d = self.d
        lq, lv = self._lq, self._lv
        return PlantState(
            t=self.t,
            k=self._k,
            q=d.qpos[self._qadr].copy(),
            dq=d.qvel[self._vadr].copy(),
            load_pos=d.qpos[lq : lq + 2].copy(),
            load_vel=d.qvel[lv : lv + 2].copy(),
            grasped=self._grasped,
            released=self._released,
            load_z=float(d.qpos[lq + 2]),
        )

    def set_state(self, state: PlantState) -> None:
        """Put the plant in ``state``: arms as given, the load upright at (load_pos, load_z)
        moving with (load_vel, 0); the support holds it unless the state is grasped or released."""
        d = self.d
        self._k = int(state.k)
        d.qpos[self._qadr] = np.asarray(state.q, dtype=float)
        d.qvel[:] = 0.0
        d.qvel[self._vadr] = np.asarray(state.dq, dtype=float)
        lp = np.asarray(state.load_pos, dtype=float)
        z = float(getattr(state, "load_z", 0.0))
        d.qpos[self._lq : self._lq + 7] = (lp[0], lp[1], z, 1.0, 0.0, 0.0, 0.0)
        d.qvel[self._lv : self._lv + 2] = np.asarray(state.load_vel, dtype=float)
        self._grasped, self._released = bool(state.grasped), bool(state.released)
        self._engaged = self._grasped or self._released
        d.eq_active[0] = 0 if self._engaged else 1
        self._z_grasp = z
        self._free_periods = 0
        self._holding = True
        self._wrench = np.zeros((2, 6))
        self._cache_key = None
        self._contacts = None
        self._mj.mj_forward(self.m, d)

    def tips(self) -> np.ndarray:
        """Tip points (2, 2) m: the paper's FK of the current joint angles (the sphere centres)."""
        q = self.d.qpos[self._qadr]
        return np.array([fk(self.robot, 0, q[0:2]), fk(self.robot, 1, q[2:4])])

    def tip_wrench(self) -> np.ndarray:
        """(2, 6) [fx, fy, fz, tx, ty, tz]: force (N) the load exerted on each tip and its moment
        about the tip point (N m), in the tip's sensor frame, averaged over the last period."""
        return self._wrench.copy()

    # --- contacts ----------------------------------------------------------------------------
    def _read_contacts(self):
        """Per tip [touching, force on the tip (3,) N world, normal N, tangential N, sliding
        speed m/s] from the current constraint solution (a tip's contacts summed, speed max)."""
        mj, m, d = self._mj, self.m, self.d
        out = [[False, np.zeros(3), 0.0, 0.0, 0.0], [False, np.zeros(3), 0.0, 0.0, 0.0]]
        n = d.ncon
        if n == 0:
            return out
        con = d.contact
        geom, frames, adrs = con.geom, con.frame, con.efc_address
        v = d.efc_vel
        f6 = self._f6
        load = self._load_geom
        for c in range(n):
            g1, g2 = int(geom[c, 0]), int(geom[c, 1])
            other = g2 if g1 == load else g1 if g2 == load else -1
            if other not in self._tip_geoms:
                continue
            rec = out[self._tip_geoms.index(other)]
            # the force geom1 exerts on geom2 in the contact frame (normal from geom1 to geom2)
            mj.mj_contactForce(m, d, c, f6)
            if not f6[0] > 0.0:
                continue  # in the contact list, but no force
            f_on_g2 = frames[c].reshape(3, 3).T @ f6[0:3]
            rec[0] = True
            rec[1] = rec[1] + (-f_on_g2 if g2 == load else f_on_g2)
            rec[2] += float(f6[0])
            rec[3] += math.hypot(float(f6[1]), float(f6[2]))
            adr = int(adrs[c])
            if int(con.dim[c]) == 1:  # frictionless: no tangential rows
                sp = 0.0
            elif self._elliptic:
                sp = math.hypot(float(v[adr + 1]), float(v[adr + 2]))
            else:  # pyramid edges n +- mu t_j: v_tj = (v_+ - v_-) / (2 mu)
                mu = float(con.friction[c, 0])
                v1, v2 = float(v[adr] - v[adr + 1]), float(v[adr + 2] - v[adr + 3])
                sp = math.hypot(v1, v2) / (2.0 * mu)
            rec[4] = max(rec[4], sp)
        return out

    # --- interaction ---------------------------------------------------------------------------
    def _interaction(self, tau) -> Interaction:
        key = (self._k, tau, self._grasped)
        if key == self._cache_key:
            return self._cache_val
        d = self.d
        d.ctrl[:] = tau
        self._mj.mj_forward(self.m, d)
        cs = self._read_contacts()
        self._contacts = cs
        f1, f2 = cs[0][1], cs[1][1]
        F1, Fs1y, Fs1z = float(f1[0]), -float(f1[1]), -float(f1[2])
        F2, Fs2y, Fs2z = -float(f2[0]), -float(f2[1]), -float(f2[2])
        if self._grasped:
            mu = self.robot.mu
            margin = min(mu * cs[0][2] - cs[0][3], mu * cs[1][2] - cs[1][3])
        else:
            margin = INF
        out = Interaction(
            F1=F1,
            F2=F2,
            Fs1y=Fs1y,
            Fs2y=Fs2y,
            friction_margin=margin,
            mismatch=self.mismatch(),
            Fs1z=Fs1z,
            Fs2z=Fs2z,
        )
        self._cache_key, self._cache_val = key, out
        return out

    # --- stepping ------------------------------------------------------------------------------
    def step(self, tau_c, tau_d) -> list[Event]:
        """Advance one control period dt with ``tau_c + tau_d`` (4,) N m held (ZOH) over
        ``dt / mujoco_timestep_s`` physics steps; checks slip and drop at the current state
        first."""
        tau = total_torque(tau_c, tau_d)
        events: list[Event] = []
        self._interaction(tau)
        cs = self._contacts
        for i in (0, 1):
            if cs[i][0] and self._first_contact_t[i] is None:
                self._first_contact_t[i] = self.t
        if self._grasped:
            self._check_contacts(cs, events)
        mj, m, d = self._mj, self.m, self.d
        d.ctrl[:] = tau
        # The force/torque sensors (sites at the tip points, massless fingertip bodies) give the
        # force the link exerts on the fingertip = minus the load's force on it, in the sensor
        # frame; a physics step's values are those it applied: their mean is the period's average.
        acc = np.zeros(12)
        sd = d.sensordata
        step = mj.mj_step
        for _ in range(self.n_physics):
            step(m, d)
            acc += sd
        self._wrench = acc.reshape(2, 6) * (-1.0 / self.n_physics)
        free = not (np.any(acc[0:3]) or np.any(acc[6:9]))
        self._free_periods = self._free_periods + 1 if free else 0
        self._k += 1
        self._cache_key = None
        self._contacts = None
        if not self._engaged and self._k >= self.k_grasp:
            self._engaged = self._grasped = True
            self._holding = True
            d.eq_active[0] = 0
            self._z_grasp = float(d.qpos[self._lq + 2])
            self._free_periods = 0  # contact loss counts from the grasp on
            events.append(
                Event(
                    self.t,
                    "grasp_engaged",
                    {
                        "model": self.model,
                        "support": "removed",
                        "first_contact_t_s": list(self._first_contact_t),
                        "load_pos_m": [float(v) for v in d.qpos[self._lq : self._lq + 3]],
                        "mismatch_m": [float(v) for v in self.mismatch()],
                    },
                )
            )
        return events

    def _check_contacts(self, cs, events) -> None:
        d = self.d
        z = float(d.qpos[self._lq + 2])
        fall = self._z_grasp - z
        lost = self._free_periods >= self._lost_after
        if fall > self.params.mujoco_drop_height_m or lost:
            self._grasped = False
            self._released = True
            self._cache_key = None
            lp = d.qpos[self._lq : self._lq + 3]
            events.append(
                Event(
                    self.t,
                    "drop",
                    {
                        "fall_m": fall,
                        "lost_contact": lost,
                        "free_periods": self._free_periods,
                        "load_pos_m": [float(v) for v in lp],
                        "load_vel_m_s": [float(v) for v in d.qvel[self._lv : self._lv + 3]],
                    },
                )
            )
            return
        speed = max(cs[0][4], cs[1][4])
        slipping = speed > self.params.mujoco_slip_speed_m_s
        if slipping and self._holding:
            self._holding = False
            events.append(
                Event(
                    self.t,
                    "slip",
                    {
                        "speed_m_s": [cs[0][4], cs[1][4]],
                        "fall_m": fall,
                        "normal_N": [cs[0][2], cs[1][2]],
                        "tangential_N": [cs[0][3], cs[1][3]],
                    },
                )
            )
        elif not slipping and not self._holding:
            self._holding = True
            events.append(
                Event(self.t, "slip_end", {"speed_m_s": [cs[0][4], cs[1][4]], "fall_m": fall})
            )

    def load_height(self) -> float:
        """Height z (m) of the load's centre above the arms' plane."""
        return float(self.d.qpos[self._lq + 2])
