"""Rotations, the gust disturbance and the report document: analytic cases and properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.model.rotation import (
    attitude_error_rad,
    euler_zyx_to_quat,
    euler_zyx_to_rotmat,
    quat_multiply,
    quat_to_euler_zyx,
    quat_to_rotmat,
    rotmat_to_quat,
)

angles = st.floats(-3.0, 3.0, allow_nan=False)


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_rotmat_to_quat_inverts_quat_to_rotmat_up_to_sign():
    rng = np.random.default_rng(0)
    q = _random_quats(rng, 500)
    q2 = rotmat_to_quat(quat_to_rotmat(q))
    # the same rotation: q2 = +-q, and the scalar part is kept non-negative
    np.testing.assert_allclose(np.abs(np.sum(q * q2, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_to_rotmat(q2), quat_to_rotmat(q), atol=1e-12)
    # near 180 deg (the branch where w ~ 0) as well
    near = np.array([[1e-9, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.6, 0.0, 0.8]])
    np.testing.assert_allclose(quat_to_rotmat(rotmat_to_quat(quat_to_rotmat(near))), quat_to_rotmat(near), atol=1e-9)


def test_euler_zyx_to_quat_known_cases():
    # yaw 90 deg about z: q = (cos 45, 0, 0, sin 45), scalar first
    np.testing.assert_allclose(
        euler_zyx_to_quat(0.0, 0.0, np.pi / 2), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12
    )
    # roll 90 deg: body y goes to world z
    r = quat_to_rotmat(euler_zyx_to_quat(np.pi / 2, 0.0, 0.0))
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_euler_round_trip(roll, pitch, yaw):
    q = euler_zyx_to_quat(roll, pitch, yaw)
    np.testing.assert_allclose(quat_to_rotmat(q), euler_zyx_to_rotmat(roll, pitch, yaw), atol=1e-12)
    np.testing.assert_allclose(quat_to_euler_zyx(q[None])[0], [roll, pitch, yaw], atol=1e-9)


def test_attitude_error_is_the_rotation_angle():
    rng = np.random.default_rng(1)
    q = _random_quats(rng, 200)
    ang = rng.uniform(0.0, np.pi, 200)
    axis = rng.normal(size=(200, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    dq = np.column_stack([np.cos(ang / 2), np.sin(ang / 2)[:, None] * axis])
    np.testing.assert_allclose(attitude_error_rad(quat_multiply(q, dq), q), ang, atol=1e-7)
    # q and -q are the same attitude
    np.testing.assert_allclose(attitude_error_rad(q, -q), 0.0, atol=1e-7)


def test_gust_disturbance_is_noise_plus_sine():
    from morphquad.sim.disturbance import GustDisturbance

    g = GustDisturbance(noise_mps2=0.0, gust_mps2=0.5, period_s=2.0, direction=(0.0, 3.0, 4.0))
    rng = np.random.default_rng(0)
    np.testing.assert_allclose(g.sample(0.5, rng), [0.0, 0.3, 0.4], atol=1e-12)  # peak at a quarter period
    np.testing.assert_allclose(g.sample(1.0, rng), 0.0, atol=1e-12)
    noisy = GustDisturbance(noise_mps2=0.2, gust_mps2=0.0)
    draws = np.array([noisy.sample(0.0, rng) for _ in range(4000)])
    assert draws.min() >= 0.0 and draws.max() <= 0.2 and np.mean(draws) == pytest.approx(0.1, abs=5e-3)


def test_document_html_escapes_and_embeds(tmp_path):
    from morphquad.report.document import Document
    from morphquad.report.figures import new_figure, save_figure

    fig, ax = new_figure(1, 1)
    ax[0, 0].plot([0, 1], [0, 1])
    png = save_figure(fig, tmp_path / "f.png")
    doc = Document("a <b> & c")
    doc.heading("h")
    doc.para("x < y & z")
    doc.table(["k", "v"], [["<1>", 2]])
    doc.link("see", "interactive_3d.html", "the view")
    doc.image(png, "caption 'q'")
    html = doc.html()
    assert "<title>a &lt;b&gt; &amp; c</title>" in html and "<p>x &lt; y &amp; z</p>" in html
    assert "<td>&lt;1&gt;</td>" in html and "<a href='interactive_3d.html'>the view</a>" in html
    assert html.count("data:image/png;base64,") == 1
    md = doc.markdown(tmp_path)
    assert "![caption 'q'](f.png)" in md and "[the view](interactive_3d.html)" in md and "| <1> | 2 |" in md
