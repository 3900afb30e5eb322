"""The robot at one instant as plain-data markers: arms, tips, load and its paths. No rclpy.

:class:`SceneBuilder` turns one step's state (q, load centre, grasped, released), interaction (F1,
F2, Fs1y, Fs2y, friction margin) and the load reference into :data:`MARKERS_PER_FRAME`
:class:`Marker` values, plain data in the vocabulary of ``visualization_msgs/Marker``. The plant
node converts them with ``dualarm_msgs_util.conversions.marker_array_msg`` and publishes them on
``visualization/markers``; the report's animation (``dualarm_reporting.animation``) draws the same
markers with matplotlib, so a bag in Foxglove and ``animation.gif`` show one geometry.

Frame :data:`FRAME_ID` (``world``): x, y the plane of the robot (origin midway between the bases,
arm 1's base at (+d2/2, 0)), z up; everything lies at z = 0. Lengths m, forces N, times s.

Friction state of the load (:func:`friction_state`), from the friction margin
m = min_i (mu F_i - sqrt(Fs_iy^2 + (M g / 2)^2)) (N):

* ``slipping``: m < -slip_tolerance_N (the plant's own slip test, ``plant.slip_tolerance_N``);
* ``at the limit``: -slip_tolerance_N <= m <= band, band = :data:`LIMIT_BAND_FRACTION` x M g / 2
  (10 % of one tip's share of the weight: 0.74 N for the paper's load);
* ``held``: m > band;
* ``free``: not grasped (before t_grasp; margin +inf); ``released``: let go after a slip.

Contact forces (namespace ``contact_forces``): per tip an arrow of the tip's in-plane force on the
load, arm 1 (-F1, Fs1y), arm 2 (F2, Fs2y), :data:`FORCE_SCALE_M_PER_N` m per N, whose head is the
contact point (the tip) -- the arrow pushes on the load's face. The vertical friction share M g / 2
per tip (out of the plane) is not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .load_reference import LoadReference

#: Frame of every marker (no TF is published: it is the only frame).
FRAME_ID = "world"
#: Length of a contact-force arrow per newton (m/N): 5 mm/N, so Mg/2mu = 18.4 N is 9 cm.
FORCE_SCALE_M_PER_N = 0.005
#: Upper end of the "at the limit" band of the friction margin, as a fraction of M g / 2.
LIMIT_BAND_FRACTION = 0.1

FREE = "free"
HELD = "held"
LIMIT = "at the limit"
SLIPPING = "slipping"
RELEASED = "released"
FRICTION_STATES = (FREE, HELD, LIMIT, SLIPPING, RELEASED)

#: RGBA (0..1) of the load per friction state.
STATE_COLOR = {
    FREE: (0.55, 0.55, 0.6, 0.9),
    HELD: (0.17, 0.63, 0.17, 0.9),
    LIMIT: (1.0, 0.6, 0.0, 0.9),
    SLIPPING: (0.84, 0.15, 0.16, 0.9),
    RELEASED: (0.84, 0.15, 0.16, 0.3),
}
#: Arm 1 orange, arm 2 green (as in Fig. 8).
ARM_COLOR = ((1.0, 0.5, 0.05, 1.0), (0.17, 0.63, 0.17, 1.0))
JOINT_COLOR = (0.15, 0.15, 0.15, 1.0)
TIP_COLOR = (0.12, 0.47, 0.71, 1.0)
FORCE_COLOR = (0.12, 0.47, 0.71, 1.0)
REFERENCE_COLOR = (0.0, 0.0, 0.0, 0.8)
PATH_COLOR = (0.58, 0.4, 0.74, 1.0)
TEXT_COLOR = (0.1, 0.1, 0.1, 1.0)

LINK_WIDTH_M = 0.04
JOINT_DIAMETER_M = 0.07
TIP_DIAMETER_M = 0.05
PATH_WIDTH_M = 0.01
#: Most points the load's path so far keeps (``SceneBuilder``): even, so that halving keeps the
#: stride aligned; 1000 frames are 20 s of sim time at the default 50 Hz.
MAX_PATH_POINTS = 1000
#: ARROW scale: shaft diameter, head diameter, head length (m).
ARROW_SCALE_M = (0.02, 0.04, 0.05)
TEXT_HEIGHT_M = 0.06

#: Namespaces of a frame and how many markers each holds (ids 0..n-1), in frame order.
NAMESPACES = {
    "links": 2,  # LINE_STRIP per arm (id 0 arm 1, id 1 arm 2): base, elbow, tip
    "joints": 1,  # SPHERE_LIST: both bases and both elbows
    "fingertips": 1,  # SPHERE_LIST: tip of arm 1, tip of arm 2
    "load": 1,  # CUBE d1 x d1 x d1 at the load centre, coloured by friction state
    "contact_forces": 2,  # ARROW per tip (DELETE while there is no contact force)
    "load_reference": 1,  # LINE_STRIP: the load reference path (Eqs. 29-30) from t_grasp to t_end
    "load_path": 1,  # LINE_STRIP: the load centre at every frame so far (at most MAX_PATH_POINTS)
    "status": 1,  # TEXT_VIEW_FACING above the load: sim time, friction margin, state
}
MARKERS_PER_FRAME = sum(NAMESPACES.values())

Point3 = tuple[float, float, float]


@dataclass(frozen=True)
class Marker:
    """One marker as plain data (the fields of ``visualization_msgs/Marker`` we use).

    ``kind``: ``line_strip``, ``sphere_list``, ``cube``, ``arrow`` (``points`` = tail, head) or
    ``text``; ``points`` m; ``position`` the centre of a cube or text (m); ``scale`` as the
    message's (m); ``color`` RGBA 0..1; ``action`` ``add`` or ``delete``.
    """

    ns: str
    id: int
    kind: str
    points: tuple[Point3, ...] = ()
    position: Point3 = (0.0, 0.0, 0.0)
    scale: Point3 = (1.0, 1.0, 1.0)
    color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    text: str = ""
    action: str = "add"


def friction_state(
    margin_N: float, grasped: bool, released: bool, band_N: float, slip_tolerance_N: float = 1e-6
) -> str:
    """The load's friction state, one of :data:`FRICTION_STATES` (thresholds: module docstring).

    ``margin_N``: friction margin (N; +inf while not grasped); NaN counts as slipping.
    """
    if released:
        return RELEASED
    if not grasped or margin_N == math.inf:
        return FREE
    if not margin_N >= -slip_tolerance_N:
        return SLIPPING
    return LIMIT if margin_N <= band_N else HELD


def arm_points(bases, L, q) -> np.ndarray:
    """(2, 3, 2): per arm its base, elbow and tip (m) at joint angles q (4,) rad.

    ``bases`` (2, 2) m, ``L`` (4,) link lengths m, both in joint order (arm 1 first).
    """
    q = np.asarray(q, dtype=float)
    out = np.empty((2, 3, 2))
    for arm in (0, 1):
        q1, q12 = q[2 * arm], q[2 * arm] + q[2 * arm + 1]
        b = np.asarray(bases[arm], dtype=float)
        el = b + L[2 * arm] * np.array([math.cos(q1), math.sin(q1)])
        out[arm] = (b, el, el + L[2 * arm + 1] * np.array([math.cos(q12), math.sin(q12)]))
    return out


def reference_path(
    position: Callable[[float], Sequence[float]], t_grasp: float, t_end: float, n: int = 101
) -> np.ndarray:
    """(n, 2): the load reference ``position(t)`` (m) at n times from t_grasp to t_end (s)."""
    return np.array([np.asarray(position(t), dtype=float) for t in np.linspace(t_grasp, t_end, n)])


def _p3(p) -> Point3:
    return (float(p[0]), float(p[1]), 0.0)


@dataclass
class SceneBuilder:
    """The markers of both arms, the tips, the load and its paths, frame by frame.

    Args:
        bases: (2, 2) base of arm 1 and arm 2 (m). L: (4,) link lengths (m), joint order.
        load_width_m: d1, the edge of the load's cube (m). half_weight_N: M g / 2 (N), which
            sets the "at the limit" band. reference: (n, 2) load reference path (m).
        slip_tolerance_N: the plant's slip tolerance (N). force_scale_m_per_N: arrow length per N.

    :meth:`frame` adds the load centre to the path so far: call it once per frame, in time order,
    and :meth:`reset` before a new run. The path keeps at most :data:`MAX_PATH_POINTS` points:
    past that it keeps every other one and from then on every other frame (and so on), so a long
    run's markers stay the same size and the whole path keeps its shape; the newest point is
    always drawn.
    """

    bases: np.ndarray
    L: np.ndarray
    load_width_m: float
    half_weight_N: float
    reference: np.ndarray
    slip_tolerance_N: float = 1e-6
    force_scale_m_per_N: float = FORCE_SCALE_M_PER_N
    path: list = field(default_factory=list)
    _stride: int = 1  # frames per stored path point
    _frames: int = 0

    @classmethod
    def for_robot(cls, robot, task, slip_tolerance_N: float = 1e-6) -> "SceneBuilder":
        """From ``RobotParams`` and ``TaskParams`` (reference: Eqs. 29-30, t_grasp to t_end)."""
        return cls(
            np.array([robot.base(0), robot.base(1)]),
            np.array(robot.L, dtype=float),
            float(robot.d1),
            robot.load_mass * robot.g / 2.0,
            reference_path(LoadReference(task).position, task.t_grasp, task.t_end),
            slip_tolerance_N=float(slip_tolerance_N),
        )

    @property
    def band_N(self) -> float:
        """Upper end of the "at the limit" band of the friction margin (N)."""
        return LIMIT_BAND_FRACTION * self.half_weight_N

    def reset(self) -> None:
        self.path.clear()
        self._stride, self._frames = 1, 0

    def _add_to_path(self, load: Point3) -> tuple[Point3, ...]:
        """Store ``load`` (every ``_stride``-th frame) and return the path to draw."""
        if self._frames % self._stride == 0:
            self.path.append(load)
            if len(self.path) > MAX_PATH_POINTS:
                del self.path[1::2]
                self._stride *= 2
        self._frames += 1
        path = tuple(self.path)
        if path[-1] != load:
            path += (load,)
        return path if len(path) > 1 else (load, load)

    def force_arrows(self, tips, F1: float, F2: float, Fs1y: float, Fs2y: float) -> np.ndarray:
        """(2, 2, 2): per tip the arrow (tail, head) in m, head at the tip (module docstring)."""
        forces = np.array([[-F1, Fs1y], [F2, Fs2y]], dtype=float)
        heads = np.asarray(tips, dtype=float)
        return np.stack([heads - self.force_scale_m_per_N * forces, heads], axis=1)

    def frame(
        self,
        t: float,
        q: Sequence[float],
        load_pos: Sequence[float],
        grasped: bool,
        released: bool,
        F1: float,
        F2: float,
        Fs1y: float,
        Fs2y: float,
        friction_margin: float,
        load_z: float = 0.0,
    ) -> list[Marker]:
        """The :data:`MARKERS_PER_FRAME` markers at time t (s), in :data:`NAMESPACES` order;
        ``load_z`` (m): the load's height above the plane (the mujoco model's load can fall)."""
        geo = arm_points(self.bases, self.L, q)
        load = (float(load_pos[0]), float(load_pos[1]), float(load_z))
        path = self._add_to_path(load)
        state = friction_state(
            friction_margin, grasped, released, self.band_N, self.slip_tolerance_N
        )
        d1 = float(self.load_width_m)
        out = [
            Marker(
                "links",
                arm,
                "line_strip",
                tuple(_p3(p) for p in geo[arm]),
                scale=(LINK_WIDTH_M, 0.0, 0.0),
                color=ARM_COLOR[arm],
            )
            for arm in (0, 1)
        ]
        out.append(
            Marker(
                "joints",
                0,
                "sphere_list",
                tuple(_p3(p) for arm in (0, 1) for p in geo[arm, :2]),
                scale=(JOINT_DIAMETER_M,) * 3,
                color=JOINT_COLOR,
            )
        )
        out.append(
            Marker(
                "fingertips",
                0,
                "sphere_list",
                (_p3(geo[0, 2]), _p3(geo[1, 2])),
                scale=(TIP_DIAMETER_M,) * 3,
                color=TIP_COLOR,
            )
        )
        out.append(
            Marker("load", 0, "cube", position=load, scale=(d1, d1, d1), color=STATE_COLOR[state])
        )
        arrows = self.force_arrows(geo[:, 2], F1, F2, Fs1y, Fs2y)
        for i, (fn, fs) in enumerate(((F1, Fs1y), (F2, Fs2y))):
            on = (
                grasped
                and not released
                and math.isfinite(fn)
                and math.isfinite(fs)
                and (fn, fs) != (0.0, 0.0)
            )
            out.append(
                Marker(
                    "contact_forces",
                    i,
                    "arrow",
                    (_p3(arrows[i, 0]), _p3(arrows[i, 1])) if on else (),
                    scale=ARROW_SCALE_M,
                    color=FORCE_COLOR,
                    action="add" if on else "delete",
                )
            )
        out.append(
            Marker(
                "load_reference",
                0,
                "line_strip",
                tuple(_p3(p) for p in self.reference),
                scale=(PATH_WIDTH_M, 0.0, 0.0),
                color=REFERENCE_COLOR,
            )
        )
        out.append(
            Marker(
                "load_path",
                0,
                "line_strip",
                path,
                scale=(PATH_WIDTH_M, 0.0, 0.0),
                color=PATH_COLOR,
            )
        )
        out.append(
            Marker(
                "status",
                0,
                "text",
                position=(load[0], load[1] + d1, 0.0),
                scale=(0.0, 0.0, TEXT_HEIGHT_M),
                color=TEXT_COLOR,
                text=status_text(t, friction_margin, state),
            )
        )
        return out


def status_text(t: float, margin_N: float, state: str) -> str:
    """``t = 2.08 s; friction margin -22.36 N; slipping`` (margin ``-`` while not grasped)."""
    m = f"{margin_N:+.2f} N" if math.isfinite(margin_N) else "-"
    return f"t = {t:.2f} s; friction margin {m}; {state}"


def marker_every(period_s: float, dt: float) -> int:
    """Control steps between two marker frames for a sim-time period (s); 0: no markers."""
    return 0 if period_s <= 0.0 else max(1, int(round(period_s / dt)))


def marker_steps(n_steps: int, every: int) -> list[int]:
    """Steps k of 0..n_steps with a marker frame: the multiples of ``every`` and n_steps."""
    if every <= 0:
        return []
    ks = list(range(0, n_steps + 1, every))
    return ks if ks[-1] == n_steps else ks + [n_steps]
