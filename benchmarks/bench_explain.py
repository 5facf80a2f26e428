"""Cost of explaining drift: the time offset, the frame rotation, the calibration models and `imuprop noise`.

    python benchmarks/bench_explain.py [--seconds 120]

A biased euler-sine log at 200 Hz whose reference is offset by 37.5 ms and
rotated, with scale errors. Each estimate is timed (best of 3) and printed
beside the in-run baseline, ``pipeline.run`` with a plain constant-bias fit
(``bias="fit"``, one run), as a ratio; the Allan deviation of a still log of
the same length is timed against one integration of it.

Last, the calibration Jacobian's sums Σ h_j·R_j before each of the fit's
measured samples (``calibrate._rotation_sums``: ten running sums of the
quaternion's quadratic terms) against the same sums of the 3×3 matrices
(``so3.quat_to_matrix``, then a running sum), on a coning log of
``--jacobian-samples`` (10⁶) integrated.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any


def _best(fn: Callable[[], Any], repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--jacobian-samples", type=int, default=1_000_000)
    args = parser.parse_args()

    from imuprop import simulate
    from imuprop.integration import integrate
    from imuprop.noise import characterise
    from imuprop.pipeline import run

    m = simulate.motion(
        "euler-sine",
        rate_hz=200.0,
        duration_s=args.seconds,
        bias_rad_s=(0.01, -0.02, 0.005),
        noise_rad_s=1e-3,
        time_offset_s=0.0375,
        frame_rpy_deg=(5.0, -3.0, 20.0),
        scale=(1.01, 0.995, 1.003),
    )
    stream = simulate.to_stream(m)
    print(f"{len(m)} samples, euler-sine at 200 Hz, reference offset 37.5 ms and rotated")
    cases: dict[str, dict[str, Any]] = {
        "time offset auto": {"time_offset_ns": "auto"},
        "frame rotation auto": {"frame_rotation": "auto"},
        "fit bias+scale (with 3 scored models)": {"fit": "bias+scale"},
        "offset + frame + full + drift 30 s (6 scored)": {
            "time_offset_ns": "auto",
            "frame_rotation": "auto",
            "fit": "full",
            "bias_drift_s": 30.0,
        },
    }
    base = _best(lambda: run(stream, bias="fit"))
    print(f"{'baseline: run(bias=fit)':<48} {base:8.3f} s")
    for name, options in cases.items():
        t = _best(lambda options=options: run(stream, bias="fit", **options))  # type: ignore[misc]
        print(f"{name:<48} {t:8.3f} s  {t / base:6.2f}× the baseline")

    still = simulate.to_stream(simulate.motion("still", rate_hz=200.0, duration_s=args.seconds, arw_rad_sqrt_s=1e-3))
    one = _best(lambda: integrate(still, method="quat", solver="exp", omega="cubic"))
    allan = _best(lambda: characterise(still))
    print(f"{'noise: Allan deviation, 3 axes':<48} {allan:8.3f} s  {allan / one:6.1f}× one integration ({one:.4f} s)")
    _jacobian_sums(args.jacobian_samples)


def _jacobian_sums(n: int) -> None:
    """The calibration Jacobian's sums of h·R through quadratic terms, against the same sums of matrices."""
    import numpy as np

    from imuprop import calibrate, simulate, so3
    from imuprop.integration import integrate

    stream = simulate.to_stream(simulate.motion("coning", rate_hz=200.0, duration_s=(n - 1) / 200.0))
    unit = integrate(stream, method="quat", solver="exp", omega="cubic").quat_wxyz[:-1]
    h = np.diff(stream.t_ns).astype(np.float64) * 1e-9
    measured = np.unique(np.linspace(1, len(stream) - 1, calibrate.MAX_FIT_ROWS).astype(np.int64))

    def matrix_sums() -> Any:
        return np.cumsum(so3.quat_to_matrix(unit) * h[:, None, None], axis=0)[measured - 1]

    fast, slow = calibrate._rotation_sums(calibrate._quadratic_terms(unit), h, measured), matrix_sums()
    assert np.abs(fast - slow).max() <= 1e-9 * np.abs(slow).max()
    t_fast = _best(lambda: calibrate._rotation_sums(calibrate._quadratic_terms(unit), h, measured))
    t_slow = _best(matrix_sums)
    name = f"Jacobian: Σ h·R of {n} before {measured.size} samples"
    print(f"{name:<48} {t_fast:8.3f} s  {t_fast / t_slow:6.2f}× the same of the matrices ({t_slow:.3f} s)")


if __name__ == "__main__":
    main()
