"""The improved controller's attitudes: desired attitude from a thrust vector and heading, and the
swing-twist error coordinates."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from morphquad.control.attitude import attitude_from_thrust, local_attitude_error, relative_quaternion
from morphquad.flatness.map import flat_state
from morphquad.model import get_preset
from morphquad.model.rotation import quat_to_rotmat, rotmat_to_quat
from morphquad.planning.polynomial import PolyTrajectory

unit = hst.floats(-1.0, 1.0)


def _axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.r_[np.cos(0.5 * angle), np.sin(0.5 * angle) * axis]


@settings(max_examples=80, deadline=None)
@given(tx=unit, ty=unit, tz=hst.floats(0.05, 2.0), yaw=hst.floats(-3.0, 3.0))
def test_desired_attitude_has_the_thrust_axis_and_turns_with_the_heading(tx, ty, tz, yaw):
    t = np.array([tx, ty, tz]) * 9.81
    q = attitude_from_thrust(t, yaw)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    z = quat_to_rotmat(q)[:, 2]
    np.testing.assert_allclose(z, t / np.linalg.norm(t), atol=1e-12)
    # the heading is a rotation about the body z axis after the tilt
    q0 = attitude_from_thrust(t, 0.0)
    rel = relative_quaternion(q0, q)
    np.testing.assert_allclose(rel, _axis_angle([0, 0, 1], yaw), atol=1e-12)


def test_desired_attitude_is_the_flatness_maps():
    """On a plan's samples, the thrust vector and heading give the flatness map's attitude."""
    v = get_preset("cpc")
    c = np.zeros((1, 8, 5))
    c[0, 1, :3] = [1.0, -2.0, 0.5]
    c[0, 2, :3] = [2.0, 1.0, -1.0]
    c[0, 3, :3] = [-0.5, 0.3, 0.2]
    c[0, 0, 3] = v.arm_length_max_m
    c[0, 1, 4], c[0, 2, 4] = 0.4, -0.3
    f = PolyTrajectory(c, np.array([2.0])).sample(np.linspace(0.0, 2.0, 9))
    st = flat_state(v, f)
    t = f.acceleration_mps2 + v.drag_coeff_per_s * f.velocity_mps + [0.0, 0.0, 9.81]
    q = attitude_from_thrust(t, f.yaw_rad)
    qr = st.quaternion_wxyz
    assert np.max(np.minimum(np.abs(q - qr), np.abs(q + qr))) < 1e-12


@settings(max_examples=80, deadline=None)
@given(sx=unit, sy=unit, swing=hst.floats(0.0, 2.5), twist=hst.floats(-3.1, 3.1))
def test_swing_twist_coordinates_recover_the_tilt_and_the_heading_apart(sx, sy, swing, twist):
    """q_e = q_swing(axis in the xy plane) * q_twist(z): the coordinates are the swing's rotation
    vector and the twist angle, whatever the other one is."""
    axis = np.array([sx, sy, 0.0])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([1.0, 0.0, 0.0])
    qs = _axis_angle(axis, swing)
    qt = _axis_angle([0, 0, 1], twist)
    w1, v1, w2, v2 = qs[0], qs[1:], qt[0], qt[1:]
    q = np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]
    e = local_attitude_error(q)
    np.testing.assert_allclose(e[:2], swing * axis[:2] / np.linalg.norm(axis), atol=1e-9)
    assert e[2] == pytest.approx(twist, abs=1e-9)
    np.testing.assert_allclose(local_attitude_error(-q), e, atol=1e-12)  # the double cover


@settings(max_examples=40, deadline=None)
@given(x=hst.floats(-0.05, 0.05), y=hst.floats(-0.05, 0.05), z=hst.floats(-0.05, 0.05))
def test_small_errors_are_the_rotation_vector(x, y, z):
    """To first order the coordinates are the rotation vector of q_d^-1 q (whose rate is the body rate)."""
    rv = np.array([x, y, z])
    ang = np.linalg.norm(rv)
    q = _axis_angle(rv if ang > 0 else [1, 0, 0], ang)
    assert np.max(np.abs(local_attitude_error(q) - rv)) <= 0.5 * ang**2 + 1e-12


def test_relative_quaternion_is_the_frame_change():
    rng = np.random.default_rng(4)
    a = rotmat_to_quat(np.linalg.qr(rng.normal(size=(3, 3)))[0] * [1, 1, 1])
    b = rotmat_to_quat(np.linalg.qr(rng.normal(size=(3, 3)))[0] * [1, 1, 1])
    if np.linalg.det(quat_to_rotmat(a)) < 0 or np.linalg.det(quat_to_rotmat(b)) < 0:
        pytest.skip("reflection drawn")
    np.testing.assert_allclose(
        quat_to_rotmat(relative_quaternion(a, b)), quat_to_rotmat(a).T @ quat_to_rotmat(b), atol=1e-12
    )
