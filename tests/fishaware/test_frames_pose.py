import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fishaware.frames import (
    Frame,
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    frd_to_optical,
    ned_to_enu,
    optical_to_frd,
    wrap_angle,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from fishaware.pose import Pose, matrix_to_quat, quat_slerp, quat_to_matrix, rpy_to_matrix

finite = st.floats(-1e3, 1e3, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
angle = st.floats(-np.pi, np.pi, allow_nan=False)
unit_quat = (
    st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)


def pose(parent: Frame, child: Frame):
    return st.builds(lambda q, t: Pose.from_quat(q, t, parent, child), unit_quat, vec3)


@given(vec3)
def test_ned_enu_round_trip(p):
    np.testing.assert_allclose(enu_to_ned(ned_to_enu(p)), p, atol=1e-12)
    north, east, down = p
    np.testing.assert_allclose(ned_to_enu(p), [east, north, -down])


@given(vec3)
def test_frd_flu_round_trip(v):
    np.testing.assert_allclose(flu_to_frd(frd_to_flu(v)), v, atol=1e-12)
    np.testing.assert_allclose(frd_to_flu(v), [v[0], -v[1], -v[2]])


@given(vec3)
def test_optical_body_round_trip(v):
    np.testing.assert_allclose(frd_to_optical(optical_to_frd(v)), v, atol=1e-12)


def test_optical_axes_map_to_body():
    # optical z (forward) is body x, optical x (right) is body y, optical y (down) is body z
    np.testing.assert_allclose(optical_to_frd([0, 0, 1]), [1, 0, 0])
    np.testing.assert_allclose(optical_to_frd([1, 0, 0]), [0, 1, 0])
    np.testing.assert_allclose(optical_to_frd([0, 1, 0]), [0, 0, 1])


@given(angle)
def test_yaw_conventions_round_trip(yaw):
    back = yaw_enu_to_ned(yaw_ned_to_enu(yaw))
    assert abs(wrap_angle(back - yaw)) < 1e-9
    # North (NED yaw 0) is ENU yaw pi/2; east (NED pi/2) is ENU 0.
    assert abs(yaw_ned_to_enu(0.0) - np.pi / 2) < 1e-12
    assert abs(yaw_ned_to_enu(np.pi / 2)) < 1e-12


@given(unit_quat)
def test_quaternion_matrix_round_trip(q):
    R = quat_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    q2 = matrix_to_quat(R)
    assert min(np.linalg.norm(q2 - q), np.linalg.norm(q2 + q)) < 1e-7


@given(pose(Frame.WORLD_NED, Frame.BODY_FRD), st.lists(vec3, min_size=1, max_size=5))
def test_inverse_round_trip(T, pts):
    P = np.array(pts)
    np.testing.assert_allclose(T.inverse().apply(T.apply(P)), P, atol=1e-6)
    ident = T @ T.inverse()
    np.testing.assert_allclose(ident.matrix, np.eye(4), atol=1e-9)


@given(
    pose(Frame.WORLD_NED, Frame.BODY_FRD),
    pose(Frame.BODY_FRD, Frame.CAM_LEFT_OPTICAL),
    vec3,
)
def test_composition_equals_sequential_application(A, B, p):
    C = A @ B
    assert (C.parent, C.child) == (Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL)
    np.testing.assert_allclose(C.apply(p), A.apply(B.apply(p)), atol=1e-7)
    np.testing.assert_allclose(C.matrix, A.matrix @ B.matrix, atol=1e-9)


def test_composition_checks_frames():
    A = Pose.identity(Frame.WORLD_NED, Frame.BODY_FRD)
    with pytest.raises(ValueError, match="cannot compose"):
        A @ A


@given(pose(Frame.WORLD_NED, Frame.BODY_FRD), pose(Frame.WORLD_NED, Frame.BODY_FRD))
def test_slerp_endpoints(A, B):
    a0 = A.interpolate(B, 0.0)
    a1 = A.interpolate(B, 1.0)
    np.testing.assert_allclose(a0.matrix, A.matrix, atol=1e-7)
    np.testing.assert_allclose(a1.matrix, B.matrix, atol=1e-7)


@settings(max_examples=50)
@given(angle, angle, st.floats(0, 1))
def test_slerp_is_constant_rate_about_one_axis(y0, y1, alpha):
    # Interpolating two yaws gives the yaw a fraction alpha along the shortest arc.
    A = Pose.from_rpy(0, 0, y0, [0, 0, 0], Frame.WORLD_NED, Frame.BODY_FRD)
    B = Pose.from_rpy(0, 0, y1, [1, 2, 3], Frame.WORLD_NED, Frame.BODY_FRD)
    mid = A.interpolate(B, alpha)
    dy = wrap_angle(y1 - y0)
    if abs(abs(dy) - np.pi) < 1e-3:
        return  # antipodal: the shortest arc is ambiguous
    assert abs(wrap_angle(mid.rpy_rad[2] - (y0 + alpha * dy))) < 1e-6
    np.testing.assert_allclose(mid.translation_m, alpha * np.array([1, 2, 3]), atol=1e-12)


def test_slerp_unit_norm_and_shortest_arc():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = -np.array([np.cos(0.1), 0, 0, np.sin(0.1)])  # same rotation as +, opposite sign
    q = quat_slerp(q0, q1, 0.5)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    assert abs(abs(q[3]) - np.sin(0.05)) < 1e-9


@given(angle, st.floats(-1.5, 1.5), angle)
def test_rpy_round_trip(r, p, y):
    T = Pose(rpy_to_matrix(r, p, y), np.zeros(3), Frame.WORLD_NED, Frame.BODY_FRD)
    r2, p2, y2 = T.rpy_rad
    np.testing.assert_allclose(rpy_to_matrix(r2, p2, y2), T.rotation, atol=1e-9)


def test_pose_rejects_non_rotation():
    with pytest.raises(ValueError, match="not a proper rotation"):
        Pose(np.diag([1.0, 1.0, -1.0]), np.zeros(3), Frame.WORLD_NED, Frame.BODY_FRD)
    with pytest.raises(ValueError, match=r"rotation \(3, 3\)"):
        Pose(np.eye(2), np.zeros(3), Frame.WORLD_NED, Frame.BODY_FRD)


def test_rotate_cov_keeps_spd():
    T = Pose.from_rpy(0.3, -0.2, 1.1, [1, 2, 3], Frame.WORLD_NED, Frame.CAM_LEFT_OPTICAL)
    C = np.diag([0.01, 0.02, 0.3])
    Cw = T.rotate_cov(C)
    np.testing.assert_allclose(Cw, Cw.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(Cw) > 0)
    np.testing.assert_allclose(np.trace(Cw), np.trace(C))
