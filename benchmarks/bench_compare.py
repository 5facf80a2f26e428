"""Cost of comparing against a reference: association, error split, bias fit, still detection.

    python benchmarks/bench_compare.py [--samples 1000000]

A biased coning log at 200 Hz with its truth at 100 Hz as the reference (so
association slerps between rows). Each stage is timed (best of 3) beside an
in-run baseline and printed with the ratio:

* association (``reference.associate``) against scipy's ``Slerp``;
* the tilt/heading error split (``metrics.attitude_error``) against scipy's
  ``(R_ref⁻¹·R).magnitude()`` (the total angle only);
* the bias fit (``bias.fit_bias``) and still detection against one
  integration of the same log (``quat/exp/cubic``): the fit's cost in integrations;
* ``pipeline.run`` over the default runs with ``bias="fit"``, against the same
  integrations alone;
* ``pipeline.run`` over all 18 runs keeping only their figures (``keep_samples=False``,
  what ``compare`` without ``--plot`` or ``--rrd`` does) against keeping every run's
  samples: the wall time, and the peak memory the call allocated (tracemalloc) against
  the log's own arrays (no target: the figures).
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
    parser.add_argument("--samples", type=int, default=1_000_000)
    args = parser.parse_args()

    import numpy as np
    from scipy.spatial.transform import Rotation, Slerp

    from imuprop import simulate, so3
    from imuprop.bias import detect_still, fit_bias
    from imuprop.integration import integrate
    from imuprop.metrics import attitude_error
    from imuprop.model import OrientationSeries
    from imuprop.options import DEFAULT_RUNS
    from imuprop.pipeline import run
    from imuprop.reference import associate

    n = args.samples
    m = simulate.motion("coning", rate_hz=200.0, duration_s=(n - 1) / 200.0, bias_rad_s=(0.002, -0.01, 0.03))
    stream = simulate.to_stream(m).replace(reference=None)
    ref = OrientationSeries(m.t_ns[::2], m.quat_wxyz[::2], source="truth@100Hz")
    print(f"{len(m)} samples, coning at 200 Hz, reference at 100 Hz")

    def integrate_once() -> Any:
        return integrate(stream, method="quat", solver="exp", omega="cubic", initial=m.quat_wxyz[0])

    integrate_once()  # compile or load the kernel first
    t_int = _best(integrate_once)
    rows: list[tuple[str, float, str, float]] = []

    t_assoc = _best(lambda: associate(ref, m.t_ns))
    slerp = Slerp((ref.t_ns - ref.t_ns[0]).astype(np.float64), Rotation.from_quat(so3.wxyz_to_xyzw(ref.quat_wxyz)))
    t_query = (m.t_ns[: 2 * (len(ref) - 1) + 1] - ref.t_ns[0]).astype(np.float64)
    t_scipy_slerp = _best(lambda: slerp(t_query))
    rows.append(("associate (slerp)", t_assoc, "scipy Slerp", t_scipy_slerp))

    ref_wxyz = associate(ref, m.t_ns)
    est = integrate_once().quat_wxyz
    t_err = _best(lambda: attitude_error(est, ref_wxyz))
    ok = np.isfinite(ref_wxyz[:, 0])
    r_est = Rotation.from_quat(so3.wxyz_to_xyzw(est[ok]))
    r_ref = Rotation.from_quat(so3.wxyz_to_xyzw(ref_wxyz[ok]))

    def scipy_error() -> Any:
        return (r_ref.inv() * r_est).magnitude()

    t_scipy_err = _best(scipy_error)
    rows.append(("attitude_error (total, tilt, heading)", t_err, "scipy magnitude (total)", t_scipy_err))

    t_fit = _best(lambda: fit_bias(stream, ref_wxyz, initial_wxyz=m.quat_wxyz[0]), repeat=1)
    rows.append(("fit_bias (Gauss-Newton)", t_fit, "one integration", t_int))
    t_still = _best(lambda: detect_still(stream.t_ns, stream.omega_b))
    rows.append(("detect_still (gyro)", t_still, "one integration", t_int))

    def integrations_only() -> None:
        for spec in DEFAULT_RUNS:
            integrate(stream, method=spec.method, solver=spec.solver, omega=spec.omega, initial=m.quat_wxyz[0])

    integrations_only()
    t_runs = _best(integrations_only, repeat=1)
    t_pipe = _best(lambda: run(stream, runs=DEFAULT_RUNS, reference=ref, bias="fit"), repeat=1)
    rows.append(("pipeline.run, default runs, bias fit", t_pipe, "their integrations alone", t_runs))

    print(f"{'stage':40s} {'s':>8s} {'M samples/s':>12s}  {'baseline':26s} {'s':>8s} {'ratio':>7s}")
    for name, t, base, tb in rows:
        print(f"{name:40s} {t:8.3f} {n / t / 1e6:12.1f}  {base:26s} {tb:8.3f} {t / tb:7.2f}")
    every_run(stream, ref)


def every_run(stream: Any, ref: Any) -> None:
    """``--runs all`` keeping only the figures, against keeping the samples: time and peak memory, alternated."""
    import tracemalloc

    from imuprop.pipeline import run

    log_bytes = stream.t_ns.nbytes + stream.omega_b.nbytes + ref.t_ns.nbytes + ref.quat_wxyz.nbytes
    run(stream, runs="all", reference=ref, keep_samples=False)  # every kernel compiled or loaded first
    figures: dict[bool, tuple[float, int]] = {}
    for keep in (False, True, False, True):
        tracemalloc.start()
        start = time.perf_counter()
        result = run(stream, runs="all", reference=ref, keep_samples=keep)
        wall = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        del result
        best = figures.get(keep, (float("inf"), 0))
        figures[keep] = (min(best[0], wall), peak)
    (lean_s, lean_b), (kept_s, kept_b) = figures[False], figures[True]
    print(
        f"--runs all, figures only: {lean_s:.2f} s, peak {lean_b / 1e6:.0f} MB ({lean_b / log_bytes:.1f}x the log); "
        f"keeping the samples: {kept_s:.2f} s, peak {kept_b / 1e6:.0f} MB ({kept_b / log_bytes:.1f}x the log); "
        f"memory {kept_b / lean_b:.1f}x less, time {lean_s / kept_s:.2f}x"
    )


if __name__ == "__main__":
    main()
