"""Gyro bias: still detection, the static mean and the fit to a reference, on logs with known bias."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

import imuprop
from imuprop import simulate, so3
from imuprop.bias import StillConfig, detect_still, fit_bias, given_bias, static_bias, still_mask
from imuprop.errors import ConfigError, InputError, ReferenceDataError
from imuprop.options import parse_bias
from imuprop.reference import associate

BIAS = np.array([0.012, -0.021, 0.0304])  # rad/s, of the size real MEMS gyros show
G = 9.81


def _gravity_in_body(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Specific force of a body that only rotates: R_ibᵀ·(0, 0, g)."""
    return so3.rotate(so3.quat_conjugate(quat_wxyz), np.array([0.0, 0.0, G]))


def _slow_still_mask(t_ns: NDArray[np.int64], omega: NDArray[np.float64], cfg: StillConfig) -> NDArray[np.bool_]:
    """:func:`still_mask` of the gyro sample by sample: each window sliced and averaged on its own."""
    half_s, half_w = round(cfg.smooth_s * 0.5e9), round(cfg.window_s * 0.5e9)
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(omega).all(axis=1))
    w = np.where(finite[:, None], omega, 0.0)

    def window(i: int, half: int) -> slice:
        return slice(int(np.sum(t_ns < t_ns[i] - half)), int(np.sum(t_ns <= t_ns[i] + half)))

    smooth = np.array([w[window(i, half_s)].mean(axis=0) for i in range(t_ns.size)])
    mask = np.zeros(t_ns.size, dtype=bool)
    for i in range(t_ns.size):
        inside = t_ns[i] - t_ns[0] >= half_w + half_s and t_ns[-1] - t_ns[i] >= half_w + half_s
        near = window(i, half_w + half_s)
        part = smooth[window(i, half_w)]
        steady = bool(np.all(part.std(axis=0) <= cfg.gyro_std_max))
        slow = bool(np.linalg.norm(part.mean(axis=0)) <= cfg.gyro_mean_max)
        mask[i] = inside and finite[near].all() and steady and slow
    return mask


@pytest.mark.parametrize("seed", range(3))
def test_the_still_mask_is_each_samples_own_window_judged(seed: int) -> None:
    """Rest, a slow turn and a shake, with jittered stamps, a gap and NaNs: the windows' mask sample by sample."""
    rng = np.random.default_rng(seed)
    n = 1500
    t_ns = np.cumsum(rng.integers(4_000_000, 6_000_000, n)).astype(np.int64)
    t_ns[900:] += 400_000_000  # a 0.4 s gap
    omega = rng.normal(scale=0.002, size=(n, 3))
    omega[300:500, 2] += 0.3  # turning faster than gyro_mean_max
    omega[650:720] += rng.normal(scale=0.2, size=(70, 3))  # a shake
    omega[rng.integers(0, n, 2), rng.integers(0, 3, 2)] = np.nan
    cfg = StillConfig()
    got = still_mask(t_ns, omega, None, cfg)
    want = _slow_still_mask(t_ns, omega, cfg)
    assert 0.1 < want.mean() < 0.9  # some of it still, some not
    np.testing.assert_array_equal(got, want)


def test_static_bias_is_exact_over_a_noiseless_still_start() -> None:
    m = simulate.motion("coning", duration_s=6.0, still_s=3.0, bias_rad_s=BIAS)
    info = static_bias(simulate.to_stream(m))
    assert info.mode == "static"
    np.testing.assert_allclose(info.rad_s, BIAS, atol=1e-12)
    t0 = m.t_ns[0]
    ((a, b),) = info.still_intervals_ns
    # Inside the still period, and shorter by no more than a window plus a smoothing length.
    assert t0 <= a
    assert b < t0 + 3_000_000_000
    assert b - a >= 3.0e9 - 1.1e9 - 0.2e9


def test_static_bias_with_noise_is_within_its_standard_error() -> None:
    sigma = 0.002
    m = simulate.motion("euler-sine", duration_s=8.0, still_s=4.0, bias_rad_s=BIAS, noise_rad_s=sigma, seed=3)
    info = static_bias(simulate.to_stream(m))
    ((a, b),) = info.still_intervals_ns
    n = int(np.count_nonzero((m.t_ns >= a) & (m.t_ns <= b)))
    assert n > 400
    np.testing.assert_allclose(info.rad_s, BIAS, atol=4.0 * sigma / np.sqrt(n))


def test_a_slow_constant_rotation_is_still_to_the_gyro_but_not_to_the_accelerometer() -> None:
    # 0.1 rad/s about x reads like a bias to a gyro; gravity turning in the body frame gives it away.
    m = simulate.motion("constant", duration_s=8.0, still_s=3.0, axis=(1.0, 0.0, 0.0), rate_rad_s=0.1)
    gyro_only = detect_still(m.t_ns, m.omega_b)
    # the step from rest to rotation breaks it, the rotation itself does not
    assert len(gyro_only) == 2
    assert gyro_only[1][1] - gyro_only[1][0] > 3_500_000_000
    with_accel = detect_still(m.t_ns, m.omega_b, _gravity_in_body(m.quat_wxyz))
    assert len(with_accel) == 1
    assert with_accel[0][1] < m.t_ns[0] + 3_000_000_000  # only the real rest


def test_static_bias_uses_the_streams_accelerometer() -> None:
    m = simulate.motion("constant", duration_s=8.0, still_s=3.0, axis=(1.0, 0.0, 0.0), rate_rad_s=0.1)
    stream = simulate.to_stream(m).replace(accel=_gravity_in_body(m.quat_wxyz))
    info = static_bias(stream)
    np.testing.assert_allclose(info.rad_s, 0.0, atol=1e-12)  # the rotation did not leak into the bias


def test_still_intervals_split_at_a_gap() -> None:
    m = simulate.motion("still", duration_s=10.0, bias_rad_s=BIAS)
    keep = (m.t_ns - m.t_ns[0] < 4_000_000_000) | (m.t_ns - m.t_ns[0] > 6_000_000_000)
    intervals = detect_still(m.t_ns[keep], m.omega_b[keep])
    assert len(intervals) == 2
    assert intervals[0][1] < m.t_ns[0] + 4_000_000_000 < 6_000_000_000 + m.t_ns[0] < intervals[1][0]


def test_static_bias_without_rest_says_so() -> None:
    m = simulate.motion("coning", duration_s=5.0, bias_rad_s=BIAS)
    with pytest.raises(InputError, match=r"sim: bias='static': expected a still interval"):
        static_bias(simulate.to_stream(m))
    # and a window longer than the log judges nothing either
    m = simulate.motion("still", duration_s=1.0)
    assert detect_still(m.t_ns, m.omega_b, config=StillConfig(window_s=2.0)) == ()


@pytest.mark.parametrize(("name", "frame"), [("coning", "body"), ("euler-sine", "body"), ("coning", "world")])
def test_fit_recovers_an_injected_bias_to_1e6(name: str, frame: str) -> None:
    m = simulate.motion(name, duration_s=10.0, bias_rad_s=BIAS, frame=frame)
    stream = simulate.to_stream(m)
    assert stream.reference is not None
    ref = associate(stream.reference, stream.t_ns)
    info = fit_bias(stream, ref, initial_wxyz=m.quat_wxyz[0], omega="cubic", omega_frame=frame)
    assert info.mode == "fit"
    np.testing.assert_allclose(info.rad_s, BIAS, atol=1e-6)
    assert info.rms_deg is not None
    assert info.rms_deg < 1e-4
    assert info.samples == len(m)


def test_fit_converges_from_a_poor_start_and_over_part_of_the_log() -> None:
    m = simulate.motion("euler-sine", duration_s=10.0, bias_rad_s=BIAS)
    stream = simulate.to_stream(m)
    assert stream.reference is not None
    ref = associate(stream.reference, stream.t_ns)
    ref[1500:] = np.nan  # the reference ends early
    info = fit_bias(stream, ref, initial_wxyz=m.quat_wxyz[0], start_rad_s=(0.3, -0.3, 0.2))
    np.testing.assert_allclose(info.rad_s, BIAS, atol=1e-6)
    assert info.samples == 1500


def test_fit_without_overlap_is_a_reference_error() -> None:
    m = simulate.motion("coning", duration_s=2.0)
    ref = np.full((len(m), 4), np.nan)
    ref[5] = [1.0, 0.0, 0.0, 0.0]
    with pytest.raises(ReferenceDataError, match="at least 2 reference samples"):
        fit_bias(simulate.to_stream(m), ref, initial_wxyz=[1.0, 0.0, 0.0, 0.0])


def test_parse_bias() -> None:
    assert parse_bias("none") == "none"
    assert parse_bias(" Static ") == "static"
    assert parse_bias("fit") == "fit"
    np.testing.assert_array_equal(parse_bias("-0.0022, 0.0207,7.58e-2"), [-0.0022, 0.0207, 0.0758])
    for bad in ("0.1,0.2", "a,b,c", "1,2,nan", "median"):
        with pytest.raises(ConfigError, match="bias"):
            parse_bias(bad)
    assert given_bias([1, 2, 3]).to_dict() == {"mode": "given", "rad_s": [1.0, 2.0, 3.0], "still_intervals_ns": []}
    assert given_bias("1,2,3") == given_bias((1.0, 2.0, 3.0))


def test_parse_bias_is_the_one_check_of_vectors_too() -> None:
    np.testing.assert_array_equal(parse_bias((0.1, -0.2, 0.3)), [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(parse_bias(np.array([[1.0, 2.0, 3.0]])), [1.0, 2.0, 3.0])
    for bad in ([0.1, 0.2], [1.0, np.inf, 0.0], [[1.0, 2.0], [3.0, 4.0]], object()):
        with pytest.raises(ConfigError, match=r"^bias: expected"):
            parse_bias(bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="found the mode 'static'"):
        given_bias("static")


@pytest.mark.realdata
def test_euroc_rest_before_takeoff_gives_the_documented_bias(realdata: Path) -> None:
    stream = imuprop.read(realdata / "euroc-v1_02/imu_excerpt/mav0/imu0/data.csv")
    info = static_bias(stream)
    assert info.still_intervals_ns, "the excerpt starts on the ground"
    first = info.still_intervals_ns[0]
    assert first[0] - stream.t_ns[0] < 1_000_000_000
    assert 2_000_000_000 < first[1] - stream.t_ns[0] < 4_500_000_000  # takes off ~4 s in
    # README: gyro bias ≈ (−0.0022, 0.0207, 0.0758) rad/s (the ground truth's own estimate)
    np.testing.assert_allclose(info.rad_s, [-0.0022, 0.0207, 0.0758], atol=0.0025)
