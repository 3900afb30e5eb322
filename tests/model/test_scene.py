"""The marker core (``dualarm_model.scene``): geometry against the kinematics, the friction
states at their thresholds, the force arrows' direction and scale, the paths. No rclpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dualarm_model import kinematics
from dualarm_model.load_reference import LoadReference
from dualarm_model.scene import (
    FORCE_SCALE_M_PER_N,
    FREE,
    FRICTION_STATES,
    HELD,
    LIMIT,
    MARKERS_PER_FRAME,
    NAMESPACES,
    RELEASED,
    SLIPPING,
    STATE_COLOR,
    SceneBuilder,
    arm_points,
    friction_state,
    marker_every,
    marker_steps,
)
from dualarm_msgs_util.robot import RobotParams, TaskParams

ROBOT, TASK = RobotParams.default(), TaskParams.default()
Q = np.array([0.3, 1.9, 2.8, -1.7])


def frame(builder, t=2.5, q=Q, load=(0.1, 1.0), grasped=True, released=False, forces=None, m=5.0):
    F1, F2, Fs1y, Fs2y = forces if forces is not None else (20.0, 25.0, 3.0, 4.0)
    return builder.frame(t, q, load, grasped, released, F1, F2, Fs1y, Fs2y, m)


def by_key(markers):
    return {(m.ns, m.id): m for m in markers}


def test_arm_points_are_the_kinematics_of_both_arms():
    pts = arm_points([ROBOT.base(0), ROBOT.base(1)], ROBOT.L, Q)
    for arm in (0, 1):
        q2 = Q[2 * arm : 2 * arm + 2]
        np.testing.assert_allclose(pts[arm, 0], ROBOT.base(arm), atol=1e-15)
        np.testing.assert_allclose(
            pts[arm, 1], kinematics.elbow_position(ROBOT, arm, q2), atol=1e-15
        )
        np.testing.assert_allclose(pts[arm, 2], kinematics.fk(ROBOT, arm, q2), atol=1e-15)


def test_a_frame_has_every_namespace_in_order_with_its_ids():
    markers = frame(SceneBuilder.for_robot(ROBOT, TASK))
    assert len(markers) == MARKERS_PER_FRAME == 10
    assert [(m.ns, m.id) for m in markers] == [
        (ns, i) for ns, n in NAMESPACES.items() for i in range(n)
    ]
    m = by_key(markers)
    tips = [kinematics.fk(ROBOT, a, Q[2 * a : 2 * a + 2]) for a in (0, 1)]
    np.testing.assert_allclose(np.array(m["fingertips", 0].points)[:, :2], tips, atol=1e-15)
    np.testing.assert_allclose(m["links", 0].points[-1][:2], tips[0], atol=1e-15)
    assert len(m["joints", 0].points) == 4
    assert m["load", 0].kind == "cube" and m["load", 0].position == (0.1, 1.0, 0.0)
    assert m["load", 0].scale == (ROBOT.d1,) * 3
    assert all(p[2] == 0.0 for x in markers for p in x.points)


def test_force_arrows_push_on_the_faces_with_the_documented_scale():
    """Arm 1 touches the right face: its normal force on the load points to -x; arm 2's to +x.
    The head is the tip, the length |F| * 5 mm/N."""
    b = SceneBuilder.for_robot(ROBOT, TASK)
    F1, F2, Fs1y, Fs2y = 20.0, 30.0, 4.0, -2.0
    m = by_key(frame(b, forces=(F1, F2, Fs1y, Fs2y)))
    tips = [kinematics.fk(ROBOT, a, Q[2 * a : 2 * a + 2]) for a in (0, 1)]
    for i, (fx, fy) in enumerate(((-F1, Fs1y), (F2, Fs2y))):
        a = m["contact_forces", i]
        assert a.kind == "arrow" and a.action == "add"
        tail, head = np.array(a.points[0][:2]), np.array(a.points[1][:2])
        np.testing.assert_allclose(head, tips[i], atol=1e-15)
        np.testing.assert_allclose(
            head - tail, FORCE_SCALE_M_PER_N * np.array([fx, fy]), atol=1e-15
        )
    assert (
        m["contact_forces", 0].points[0][0] > m["contact_forces", 0].points[1][0]
    )  # from +x side
    assert m["contact_forces", 1].points[0][0] < m["contact_forces", 1].points[1][0]
    assert math.hypot(F1, Fs1y) * FORCE_SCALE_M_PER_N == pytest.approx(
        float(np.linalg.norm(np.subtract(*m["contact_forces", 0].points)))
    )


@pytest.mark.parametrize(
    "grasped,released,forces", [(False, False, (0.0, 0.0, 0.0, 0.0)), (True, True, (5, 5, 0, 0))]
)
def test_no_arrow_without_a_contact(grasped, released, forces):
    m = by_key(
        frame(
            SceneBuilder.for_robot(ROBOT, TASK),
            grasped=grasped,
            released=released,
            forces=forces,
            m=math.inf,
        )
    )
    for i in (0, 1):
        assert m["contact_forces", i].action == "delete" and m["contact_forces", i].points == ()


def test_friction_states_at_their_thresholds():
    band, tol = 0.1 * ROBOT.load_mass * ROBOT.g / 2.0, 1e-6
    assert band == pytest.approx(0.73575)
    cases = [
        (math.inf, False, False, FREE),
        (math.inf, True, False, FREE),
        (5.0, True, True, RELEASED),
        (band * 1.0001, True, False, HELD),
        (band, True, False, LIMIT),
        (0.0, True, False, LIMIT),
        (-tol, True, False, LIMIT),
        (-2 * tol, True, False, SLIPPING),
        (-30.0, True, False, SLIPPING),
        (math.nan, True, False, SLIPPING),
    ]
    for margin, grasped, released, want in cases:
        assert friction_state(margin, grasped, released, band, tol) == want, (margin, grasped)
    b = SceneBuilder.for_robot(ROBOT, TASK, slip_tolerance_N=tol)
    assert b.band_N == pytest.approx(band)
    colors = {by_key(frame(b, m=m))["load", 0].color for m in (5.0, 0.2, -1.0)}
    assert colors == {STATE_COLOR[HELD], STATE_COLOR[LIMIT], STATE_COLOR[SLIPPING]}
    assert len({STATE_COLOR[s] for s in FRICTION_STATES}) == len(FRICTION_STATES)
    assert by_key(frame(b, m=-1.0))["status", 0].text == (
        "t = 2.50 s; friction margin -1.00 N; slipping"
    )


def test_the_path_so_far_grows_by_one_point_per_frame_and_resets():
    b = SceneBuilder.for_robot(ROBOT, TASK)
    loads = [(0.3, 0.8), (0.2, 0.9), (0.1, 1.0)]
    for i, p in enumerate(loads):
        path = by_key(frame(b, load=p))["load_path", 0].points
        want = [(x, y, 0.0) for x, y in loads[: i + 1]]
        assert list(path) == (want if i else want * 2)  # a line strip needs two points
    b.reset()
    assert by_key(frame(b, load=(0.0, 0.0)))["load_path", 0].points == ((0.0, 0.0, 0.0),) * 2


def test_a_long_runs_path_stays_bounded_keeps_its_shape_and_ends_at_the_load():
    """Past MAX_PATH_POINTS frames the path is thinned (every other point, then every other
    frame): a 10-minute run's markers stay the size of a 20 s one's (flat memory, issue 11)."""
    from dualarm_model.scene import MAX_PATH_POINTS

    b = SceneBuilder.for_robot(ROBOT, TASK)
    n = 5 * MAX_PATH_POINTS + 7
    xs = np.linspace(-0.3, 0.3, n)
    for i, x in enumerate(xs):
        path = by_key(frame(b, load=(float(x), 1.0 - x * x)))["load_path", 0].points
        if i < MAX_PATH_POINTS:  # short runs: every frame, as before
            assert len(path) == max(2, i + 1)
    assert len(path) <= MAX_PATH_POINTS + 1
    assert path[0] == (xs[0], 1.0 - xs[0] ** 2, 0.0)  # where it started
    assert path[-1] == (xs[-1], 1.0 - xs[-1] ** 2, 0.0)  # the newest point is drawn
    px = np.array([p[0] for p in path])
    assert np.all(np.diff(px) > 0)  # in time order, no point twice
    gaps = np.round(np.diff(px) / (xs[1] - xs[0]))  # frames between drawn points: one stride
    assert gaps[:-1].max() == gaps[:-1].min() == 8 and gaps[-1] <= 8
    for p in path:  # every drawn point is a frame's load centre
        assert p[1] == pytest.approx(1.0 - p[0] ** 2, abs=1e-12)


def test_the_reference_path_is_eqs_29_30_from_the_grasp_to_the_end():
    ref = by_key(frame(SceneBuilder.for_robot(ROBOT, TASK)))["load_reference", 0].points
    lr = LoadReference(TASK)
    assert len(ref) == 101
    assert ref[0][:2] == tuple(TASK.load_initial)
    assert ref[50][:2] == pytest.approx(
        tuple(lr.position(TASK.t_grasp + 0.5 * (TASK.t_end - 2.0)))
    )
    # x_f + (x_i - x_f) exp(-a (t_end - t_grasp)^2): exp(-80), the final point
    assert ref[-1][:2] == pytest.approx(tuple(TASK.load_final), abs=1e-30)


def test_marker_steps():
    assert marker_every(0.02, 0.001) == 20 and marker_every(0.0, 0.001) == 0
    assert marker_every(1e-5, 0.001) == 1
    ks = marker_steps(4000, 20)
    assert len(ks) == 201 and ks[:2] == [0, 20] and ks[-1] == 4000
    assert marker_steps(10, 3) == [0, 3, 6, 9, 10]
    assert marker_steps(10, 0) == []
