"""Integrators against closed-form motions."""

from __future__ import annotations

import numpy as np
import pytest

from imuprop import integrate, so3
from imuprop.errors import ConfigError, TimingError
from imuprop.model import GyroStream
from imuprop.simulate import motion, to_stream


def _error_rad(name: str, rate_hz: float, duration_s: float = 10.0, **kw: object) -> float:
    m = motion(name, rate_hz=rate_hz, duration_s=duration_s)
    traj = integrate(to_stream(m), initial=m.quat_wxyz[0], **kw)  # type: ignore[arg-type]
    return float(so3.geodesic_angle(traj.quat_wxyz, m.quat_wxyz).max())


def test_constant_rate_matches_closed_form_after_1e5_steps() -> None:
    m = motion(
        "constant",
        rate_hz=1000.0,
        duration_s=100.0,
        axis=(1.0, -2.0, 0.5),
        rate_rad_s=1.3,
        initial_rpy_deg=(5.0, -10.0, 40.0),
    )
    assert len(m) == 100_001
    for omega in ("zoh", "linear"):
        traj = integrate(to_stream(m), method="quat", solver="exp", omega=omega, initial=m.quat_wxyz[0])
        err = so3.geodesic_angle(traj.quat_wxyz, m.quat_wxyz)
        assert err.max() <= 1e-9
        assert err[-1] > 0.0 or err.max() < 1e-15


def test_coning_linear_exponential_is_second_order() -> None:
    e1 = _error_rad("coning", 100.0, omega="linear")
    e2 = _error_rad("coning", 200.0, omega="linear")
    assert 3.6 < e1 / e2 < 4.4
    ez = _error_rad("coning", 200.0, omega="zoh")
    assert ez > 10 * e2


def test_bad_options() -> None:
    s = to_stream(motion("constant", duration_s=1.0))
    for kw in (
        {"method": "spin"},
        {"solver": "leapfrog"},
        {"omega": "spline"},
        {"omega_frame": "up"},
        {"method": "euler", "solver": "exp"},
        {"renormalize": "sometimes"},
        {"renormalize": "0"},
        {"initial": (0, 0, 0, 0)},
        {"bias": (1, 2)},
    ):
        with pytest.raises(ConfigError):
            integrate(s, **kw)  # type: ignore[arg-type]


def test_unordered_or_nonfinite_input_names_the_sample() -> None:
    t = np.arange(10, dtype=np.int64) * 1000
    w = np.zeros((10, 3))
    t_bad = t.copy()
    t_bad[6] = t_bad[5]
    with pytest.raises(TimingError, match=r"t_ns\[6\]"):
        integrate(GyroStream(t_bad, w, "log.csv", "csv"))
    w_bad = w.copy()
    w_bad[4, 1] = np.nan
    with pytest.raises(TimingError, match="sample 4"):
        integrate(GyroStream(t, w_bad, "log.csv", "csv"))
