"""Rotation helpers against scipy.spatial.transform on seeded random inputs and edge cases."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from imuprop import so3

RNG_SEED = 20261212


def random_quats(n: int, seed: int = RNG_SEED) -> NDArray[np.float64]:
    return so3.xyzw_to_wxyz(Rotation.random(n, random_state=seed).as_quat())


def scipy_rot(q_wxyz: NDArray[np.float64]) -> Rotation:
    return Rotation.from_quat(so3.wxyz_to_xyzw(q_wxyz))


EDGE_ROTVECS = np.array(
    [
        [0.0, 0.0, 0.0],
        [1e-12, 0.0, 0.0],
        [0.0, 1e-6, -1e-6],
        [np.pi, 0.0, 0.0],
        [0.0, 0.0, -np.pi],
        [np.pi / np.sqrt(3)] * 3,
        [0.0, np.pi / 2, 0.0],
        [0.0, -np.pi / 2, 0.0],
    ]
)


def test_product_matches_scipy_composition() -> None:
    p, q = random_quats(500, 1), random_quats(500, 2)
    expected = (scipy_rot(p) * scipy_rot(q)).as_matrix()
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_multiply(p, q)), expected, atol=1e-14)


def test_a_long_product_block_by_block_matches_scipy_and_broadcasts() -> None:
    """Longer than a block (``so3.BLOCK_ROWS``), against one quaternion or a row each: scipy's composition."""
    n = 2 * so3.BLOCK_ROWS + 17
    p, q = random_quats(n, 3), random_quats(n, 4)
    expected = (scipy_rot(p) * scipy_rot(q)).as_matrix()
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_multiply(p, q)), expected, atol=1e-14)
    one = (scipy_rot(p) * scipy_rot(q[5])).as_matrix()
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_multiply(p, q[5])), one, atol=1e-14)
    np.testing.assert_allclose(
        so3.quat_to_matrix(so3.quat_multiply(q[5], p)), (scipy_rot(q[5]) * scipy_rot(p)).as_matrix(), atol=1e-14
    )


def test_hamilton_basis_products() -> None:
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_array_equal(so3.quat_multiply(i, j), k)
    np.testing.assert_array_equal(so3.quat_multiply(j, k), i)
    np.testing.assert_array_equal(so3.quat_multiply(i, i), [-1, 0, 0, 0])


def test_conjugate_is_inverse() -> None:
    q = random_quats(100)
    np.testing.assert_allclose(
        so3.quat_multiply(q, so3.quat_conjugate(q)), np.tile([1.0, 0, 0, 0], (100, 1)), atol=1e-15
    )


@pytest.mark.parametrize("rotvecs", [np.random.default_rng(RNG_SEED).normal(size=(300, 3)) * 2.0, EDGE_ROTVECS])
def test_exp_matches_scipy_from_rotvec(rotvecs: NDArray[np.float64]) -> None:
    q = so3.quat_exp(rotvecs)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(so3.quat_to_matrix(q), Rotation.from_rotvec(rotvecs).as_matrix(), atol=1e-14)


@pytest.mark.parametrize("rotvecs", [np.random.default_rng(7).uniform(-1.8, 1.8, size=(300, 3)), EDGE_ROTVECS])
def test_log_inverts_exp_and_matches_scipy(rotvecs: NDArray[np.float64]) -> None:
    q = so3.quat_exp(rotvecs)
    got = so3.quat_log(q)
    expected = Rotation.from_quat(so3.wxyz_to_xyzw(q)).as_rotvec()
    # at exactly π both ±axis are valid; compare the rotations there
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_exp(got)), so3.quat_to_matrix(q), atol=1e-14)
    angle = np.linalg.norm(rotvecs, axis=1)
    inside = angle < np.pi - 1e-9
    np.testing.assert_allclose(got[inside], expected[inside], atol=1e-13)


def test_matrix_round_trip_and_scipy_including_pi_rotations() -> None:
    q = np.concatenate([random_quats(300), so3.quat_exp(EDGE_ROTVECS)])
    m = so3.quat_to_matrix(q)
    np.testing.assert_allclose(m, scipy_rot(q).as_matrix(), atol=1e-14)
    back = so3.matrix_to_quat(m)
    np.testing.assert_allclose(so3.geodesic_angle(back, q), 0.0, atol=3e-8)
    np.testing.assert_allclose(so3.quat_to_matrix(back), m, atol=1e-14)
    assert np.all(back[:, 0] >= 0)


def test_euler_zyx_matches_scipy_intrinsic_zyx() -> None:
    q = random_quats(500)
    rpy = so3.quat_to_euler_zyx(q)
    ypr = scipy_rot(q).as_euler("ZYX")
    np.testing.assert_allclose(rpy[:, ::-1], ypr, atol=1e-12)
    np.testing.assert_allclose(so3.quat_to_matrix(so3.euler_zyx_to_quat(rpy)), so3.euler_zyx_to_matrix(rpy), atol=1e-14)
    np.testing.assert_allclose(so3.euler_zyx_to_matrix(rpy), Rotation.from_euler("ZYX", ypr).as_matrix(), atol=1e-14)


def test_euler_matrix_is_rz_ry_rx() -> None:
    a, b, g = 0.3, -0.7, 2.1
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    np.testing.assert_allclose(so3.euler_zyx_to_matrix([a, b, g]), rz @ ry @ rx, atol=1e-15)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_euler_at_gimbal_lock_keeps_the_rotation(pitch: float) -> None:
    rpy = np.array([[0.4, pitch, -1.1], [-2.0, pitch, 0.3], [0.0, pitch, 0.0]])
    q = so3.euler_zyx_to_quat(rpy)
    back = so3.quat_to_euler_zyx(q)
    np.testing.assert_allclose(back[:, 1], pitch, atol=1e-7)
    np.testing.assert_array_equal(back[:, 0], 0.0)
    np.testing.assert_allclose(so3.geodesic_angle(so3.euler_zyx_to_quat(back), q), 0.0, atol=1e-7)


def test_long_euler_angles_block_by_block_match_scipy_and_keep_gimbal_lock(monkeypatch: pytest.MonkeyPatch) -> None:
    """Longer than a block, with rows locked at ±90° pitch in two of the blocks: scipy's, and one block's bits."""
    n = 2 * so3.BLOCK_ROWS + 11
    q = random_quats(n, 13)
    locked = [5, so3.BLOCK_ROWS + 3, n - 1]
    q[locked] = so3.euler_zyx_to_quat(
        np.array([[0.4, np.pi / 2, -1.1], [-2.0, -np.pi / 2, 0.3], [1.0, np.pi / 2, 0.0]])
    )
    rpy = so3.quat_to_euler_zyx(q)
    free = np.setdiff1d(np.arange(n), locked)
    np.testing.assert_allclose(rpy[free][:, ::-1], scipy_rot(q[free]).as_euler("ZYX"), atol=1e-12)
    np.testing.assert_array_equal(rpy[locked, 0], 0.0)
    np.testing.assert_allclose(so3.geodesic_angle(so3.euler_zyx_to_quat(rpy[locked]), q[locked]), 0.0, atol=1e-7)
    monkeypatch.setattr(so3, "BLOCK_ROWS", n)
    np.testing.assert_array_equal(so3.quat_to_euler_zyx(q), rpy)


def test_geodesic_angle_matches_scipy_magnitude_and_is_exact_when_small() -> None:
    p, q = random_quats(400, 3), random_quats(400, 4)
    expected = (scipy_rot(p).inv() * scipy_rot(q)).magnitude()
    np.testing.assert_allclose(so3.geodesic_angle(p, q), expected, atol=1e-13)
    tiny = so3.quat_exp([1e-10, 0, 0])
    assert so3.geodesic_angle([1.0, 0, 0, 0], tiny) == pytest.approx(1e-10, rel=1e-9)
    assert so3.geodesic_angle(q[0], -q[0]) < 1e-15


def test_rotate_matches_matrix() -> None:
    q = random_quats(200)
    v = np.random.default_rng(5).normal(size=(200, 3))
    np.testing.assert_allclose(so3.rotate(q, v), np.einsum("nij,nj->ni", so3.quat_to_matrix(q), v), atol=1e-14)


def test_slerp_matches_scipy() -> None:
    from scipy.spatial.transform import Slerp

    q0, q1 = random_quats(1, 8)[0], random_quats(1, 9)[0]
    u = np.linspace(0, 1, 11)
    expected = Slerp([0, 1], scipy_rot(np.stack([q0, q1])))(u).as_matrix()
    got = so3.quat_slerp(np.tile(q0, (11, 1)), np.tile(q1, (11, 1)), u)
    np.testing.assert_allclose(so3.quat_to_matrix(got), expected, atol=1e-13)


def test_a_long_slerp_block_by_block_matches_scipy(monkeypatch: pytest.MonkeyPatch) -> None:
    """Row by row between different pairs, longer than a block: q0 ⊗ exp(u · log(q0* ⊗ q1)) by scipy."""
    n = 2 * so3.BLOCK_ROWS + 7
    q0, q1 = random_quats(n, 10), random_quats(n, 11)
    u = np.random.default_rng(12).uniform(0.0, 1.0, n)
    r0 = scipy_rot(q0)
    expected = (r0 * Rotation.from_rotvec(u[:, None] * (r0.inv() * scipy_rot(q1)).as_rotvec())).as_matrix()
    np.testing.assert_allclose(so3.quat_to_matrix(so3.quat_slerp(q0, q1, u)), expected, atol=1e-12)
    # One start for every row: the same as the start repeated. In blocks or not: the same bits.
    one = so3.quat_slerp(q0[3], q1, u)
    np.testing.assert_array_equal(one, so3.quat_slerp(np.tile(q0[3], (n, 1)), q1, u))
    blocks = so3.quat_slerp(q0, q1, u), so3.quat_multiply(q0, q1)
    monkeypatch.setattr(so3, "BLOCK_ROWS", n)
    np.testing.assert_array_equal(so3.quat_slerp(q0, q1, u), blocks[0])
    np.testing.assert_array_equal(so3.quat_multiply(q0, q1), blocks[1])


def test_rotvec_between_is_scipys_relative_rotation_in_blocks_or_not(monkeypatch: pytest.MonkeyPatch) -> None:
    n = 2 * so3.BLOCK_ROWS + 5
    q_a, q_b = random_quats(n, 13), random_quats(n, 14)
    q_a[::3] *= -1.0  # the other sign of the same rotations
    got = so3.rotvec_between(q_a, q_b)
    expected = (scipy_rot(q_a).inv() * scipy_rot(q_b)).as_rotvec()
    inside = np.linalg.norm(expected, axis=1) < np.pi - 1e-6  # at π both ±axis are the rotation
    np.testing.assert_allclose(got[inside], expected[inside], atol=1e-12)
    # The same bits as the log of the whole product, and one q_a against many as it repeated.
    np.testing.assert_array_equal(got, so3.quat_log(so3.quat_multiply(so3.quat_conjugate(q_a), q_b)))
    np.testing.assert_array_equal(so3.rotvec_between(q_a[2], q_b), so3.rotvec_between(np.tile(q_a[2], (n, 1)), q_b))
    monkeypatch.setattr(so3, "BLOCK_ROWS", n)
    np.testing.assert_array_equal(so3.rotvec_between(q_a, q_b), got)


def test_normalize_is_numpys_norm_to_the_bit() -> None:
    q = np.random.default_rng(15).normal(size=(1000, 4)) * np.logspace(-150, 150, 1000)[:, None]
    np.testing.assert_array_equal(so3.quat_normalize(q), q / np.linalg.norm(q, axis=-1, keepdims=True))
    np.testing.assert_array_equal(so3.quat_normalize(q[3]), q[3] / np.linalg.norm(q[3]))
    np.testing.assert_allclose(np.linalg.norm(so3.quat_normalize(q), axis=-1), 1.0, rtol=1e-15)


def test_skew_is_cross_product() -> None:
    v, p = np.random.default_rng(6).normal(size=(2, 50, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", so3.skew(v), p), np.cross(v, p), atol=1e-15)


def test_scalar_order_conversions() -> None:
    q = np.array([1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(so3.wxyz_to_xyzw(q), [2, 3, 4, 1])
    np.testing.assert_array_equal(so3.xyzw_to_wxyz(so3.wxyz_to_xyzw(q)), q)
