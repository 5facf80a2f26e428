"""Simulated motions: the analytic rates really are the derivative of the analytic truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imuprop import so3
from imuprop.errors import ConfigError
from imuprop.simulate import MOTIONS, motion, to_stream


def _midpoint_rates(t_ns: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation vector of each interval divided by its length: ≈ ω at the midpoint (error O(h²))."""
    d = so3.quat_log(so3.quat_multiply(so3.quat_conjugate(q[:-1]), q[1:]))
    return d / (np.diff(t_ns) * 1e-9)[:, None]


@pytest.mark.parametrize("name", sorted(set(MOTIONS) - {"still"}))
def test_rates_are_the_derivative_of_the_truth(name: str) -> None:
    # At 20 kHz the finite difference of the truth matches the mean of the end rates to O(h²).
    m = motion(name, rate_hz=20_000.0, duration_s=6.0)
    fd = _midpoint_rates(m.t_ns, m.quat_wxyz)
    mean = 0.5 * (m.omega_b[:-1] + m.omega_b[1:])
    scale = max(1.0, float(np.abs(m.omega_b).max()))
    assert np.abs(fd - mean).max() < 1e-5 * scale**2
    assert np.abs(m.omega_b).max() > 0.1


def test_constant_closed_form_and_scipy() -> None:
    m = motion(
        "constant", rate_hz=100.0, duration_s=2.0, axis=(1.0, 2.0, 2.0), rate_rad_s=0.3, initial_rpy_deg=(10, 20, 30)
    )
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    np.testing.assert_allclose(m.omega_b, np.broadcast_to(0.3 * axis, m.omega_b.shape), atol=1e-15)
    tau = (m.t_ns - m.t_ns[0]) * 1e-9
    truth = Rotation.from_euler("ZYX", [30, 20, 10], degrees=True) * Rotation.from_rotvec(tau[:, None] * 0.3 * axis)
    ours = Rotation.from_quat(so3.wxyz_to_xyzw(m.quat_wxyz))
    assert (ours.inv() * truth).magnitude().max() < 1e-14


def test_coning_is_the_textbook_motion() -> None:
    # q = (cos β/2, sin β/2·cos Ωt, sin β/2·sin Ωt, 0): |ω_b| = 2Ω·sin(β/2), ω_z = −2Ω·sin²(β/2).
    beta, big_omega = np.radians(10.0), 2.0 * np.pi
    m = motion("coning", rate_hz=200.0, duration_s=3.0, half_angle_deg=10.0, coning_rate_rad_s=big_omega)
    np.testing.assert_allclose(np.linalg.norm(m.omega_b, axis=1), 2 * big_omega * np.sin(beta / 2), rtol=1e-12)
    np.testing.assert_allclose(m.omega_b[:, 2], -2 * big_omega * np.sin(beta / 2) ** 2, rtol=1e-12)
    tilt = np.degrees(np.arccos(so3.rotate(m.quat_wxyz, np.array([0.0, 0.0, 1.0]))[:, 2]))
    np.testing.assert_allclose(tilt, 10.0, atol=1e-9)


def test_euler_sine_default_is_the_documented_motion() -> None:
    m = motion("euler-sine", duration_s=60.0)
    assert len(m) == 12_001
    assert np.all(np.diff(m.t_ns) == 5_000_000)
    assert abs(np.linalg.norm(m.omega_b, axis=1).max() - 7.1) < 0.05
    np.testing.assert_allclose(m.quat_wxyz[0], [1, 0, 0, 0], atol=1e-15)


def test_gimbal_pass_crosses_at_the_stored_time() -> None:
    m = motion("gimbal-pass", rate_hz=1000.0, duration_s=9.0, still_s=0.5)
    pitch = np.degrees(so3.quat_to_euler_zyx(m.quat_wxyz)[:, 1])
    i = int(np.argmax(pitch))
    assert pitch[i] > 89.9
    assert abs(int(m.t_ns[i]) - m.params["t_cross_ns"]) <= 1_000_000
    assert m.params["t_cross_ns"] == 5_000_000_000


def test_common_parameters() -> None:
    bias = (0.01, -0.02, 0.03)
    m = motion("coning", rate_hz=100.0, duration_s=4.0, still_s=1.0, bias_rad_s=bias, jitter=0.3, seed=7, t0_ns=10**18)
    t = m.t_ns
    assert t[0] == 10**18
    assert t.dtype == np.int64
    dt = np.diff(t)
    assert dt.min() >= 7_000_000
    assert dt.max() <= 13_000_000
    assert len(np.unique(dt)) > 50
    still = (t - t[0]) < 1_000_000_000
    np.testing.assert_allclose(m.omega_b[still], np.broadcast_to(bias, (int(still.sum()), 3)), atol=1e-15)
    assert np.all(so3.geodesic_angle(m.quat_wxyz[still], m.quat_wxyz[0]) == 0.0)
    again = motion(
        "coning", rate_hz=100.0, duration_s=4.0, still_s=1.0, bias_rad_s=bias, jitter=0.3, seed=7, t0_ns=10**18
    )
    np.testing.assert_array_equal(again.t_ns, t)
    other = motion("coning", rate_hz=100.0, duration_s=4.0, jitter=0.3, seed=8)
    assert not np.array_equal(other.t_ns - other.t_ns[0], t - t[0])


def test_noise_is_seeded_and_sized() -> None:
    m = motion("still", rate_hz=1000.0, duration_s=20.0, noise_rad_s=0.01, seed=3)
    assert abs(m.omega_b.std() - 0.01) < 3e-4
    np.testing.assert_array_equal(
        motion("still", rate_hz=1000.0, duration_s=20.0, noise_rad_s=0.01, seed=3).omega_b, m.omega_b
    )


def test_world_frame_rates_are_rotated_body_rates() -> None:
    body = motion("euler-sine", duration_s=5.0)
    world = motion("euler-sine", duration_s=5.0, frame="world")
    assert world.omega_frame == "world"
    np.testing.assert_allclose(world.omega_b, so3.rotate(body.quat_wxyz, body.omega_b), atol=1e-13)
    assert np.abs(world.omega_b - body.omega_b).max() > 0.5


def test_to_stream_carries_the_truth() -> None:
    m = motion("constant", duration_s=1.0)
    s = to_stream(m, source="demo")
    assert s.format == "sim"
    assert s.source == "demo"
    assert s.reference is not None
    assert s.reference.source == "demo"
    np.testing.assert_array_equal(s.reference.quat_wxyz, m.quat_wxyz)
    np.testing.assert_array_equal(s.t_ns, m.t_ns)


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("spiral", {}),
        ("constant", {"speed": 1}),
        ("constant", {"jitter": 1.5}),
        ("constant", {"frame": "up"}),
        ("constant", {"axis": (0, 0, 0)}),
        ("constant", {"bias_rad_s": (1, 2)}),
    ],
)
def test_bad_parameters_are_config_errors(name: str, params: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        motion(name, duration_s=1.0, **params)
