"""Integration throughput, compile time and memory, against a pure-Python loop in the same run.

Run from the repository root:

    python benchmarks/bench_integrate.py            # 10⁷ samples, every method × solver × ω model
    python benchmarks/bench_integrate.py --samples 1000000 --repeat 1

For every valid combination it prints the compiled loop's rate (``Trajectory.samples_per_s``), the
rate of the whole ``integrate()`` call (allocation, checks and the gimbal scan included) and its
share of the loop's rate, both rates as multiples of a pure-Python quaternion-exponential loop
timed here on fewer samples, and the peak
memory ``integrate()`` allocated as a multiple of its input and output arrays. Numba compile time is
measured in fresh processes with an empty cache (first run) and again with that cache filled.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

from imuprop import integrate
from imuprop.model import GyroStream
from imuprop.options import VALID_COMBINATIONS
from imuprop.simulate import motion

TARGETS = {("quat", "exp", "zoh"): 30e6, ("quat", "exp", "cubic"): 10e6, ("euler", "rk4", "zoh"): 5e6}


def varied_stream(n: int, rate_hz: float = 200.0) -> GyroStream:
    """``n`` samples: a 10⁶-sample mix of coning, Euler sinusoids, a gimbal pass, constant rate and rest, repeated."""
    seg = 200_000
    parts = [
        motion("coning", rate_hz=rate_hz, duration_s=seg / rate_hz, noise_rad_s=0.002, seed=1),
        motion("euler-sine", rate_hz=rate_hz, duration_s=seg / rate_hz, noise_rad_s=0.002, seed=2),
        motion("gimbal-pass", rate_hz=rate_hz, duration_s=9.0, seed=3),
        motion("constant", rate_hz=rate_hz, duration_s=seg / rate_hz, axis=(1, 2, 3), rate_rad_s=2.0, seed=4),
        motion("still", rate_hz=rate_hz, duration_s=seg / rate_hz, noise_rad_s=0.002, bias_rad_s=(0.01, 0, 0)),
    ]
    block = np.concatenate([p.omega_b for p in parts])
    omega = np.resize(block, (n, 3))
    rng = np.random.default_rng(0)
    dt = np.rint(1e9 / rate_hz * rng.uniform(0.98, 1.02, n)).astype(np.int64)
    t_ns = 1_400_000_000_000_000_000 + np.cumsum(dt)
    return GyroStream(t_ns, omega, "bench", "sim")


def python_loop(t_ns: list[int], omega: list[tuple[float, float, float]]) -> tuple[float, float, float, float]:
    """The reference: quaternion exponential with zero-order hold, one sample at a time in plain Python."""
    qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
    for k in range(len(t_ns) - 1):
        h = (t_ns[k + 1] - t_ns[k]) * 1e-9
        x, y, z = omega[k]
        x, y, z = x * h, y * h, z * h
        a = math.sqrt(x * x + y * y + z * z)
        c = math.cos(0.5 * a)
        s = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
        ew, ex, ey, ez = c, s * x, s * y, s * z
        qw, qx, qy, qz = (
            qw * ew - qx * ex - qy * ey - qz * ez,
            qw * ex + qx * ew + qy * ez - qz * ey,
            qw * ey - qx * ez + qy * ew + qz * ex,
            qw * ez + qx * ey - qy * ex + qz * ew,
        )
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
    return qw, qx, qy, qz


_COMPILE_PROBE = """
import json, time
import numpy as np
t0 = time.perf_counter()
import imuprop.kernels as kn
out = {"import numba + kernels": time.perf_counter() - t0}
t = np.array([0, 1000, 2000, 3000], dtype=np.int64)
w = np.zeros((4, 3)); b = np.zeros(3); q0 = np.array([1.0, 0, 0, 0]); e0 = np.zeros(3)
runs = np.empty((4, 2), dtype=np.int64)
calls = {
    "quat_exp_run": lambda: kn.quat_exp_run(t, w, b, q0, 0, 0, 1, 0.9, np.empty((4, 4)), np.empty(4), runs),
    "quat_ode_run": lambda: kn.quat_ode_run(t, w, b, q0, 0, 0, 1, 0, 0.9, np.empty((4, 4)), np.empty(4), runs),
    "matrix_integrate_run": lambda: kn.matrix_integrate_run(t, w, b, q0, 0, 0, 1, 0, 0.9, np.empty((4, 4)),
                                                            np.empty(4), np.empty(4), runs),
    "euler_integrate_run": lambda: kn.euler_integrate_run(t, w, b, e0, 0, 0, 0, 0.9, np.empty((4, 3)),
                                                          np.empty((4, 4)), np.empty(4, dtype=np.uint8), runs),
}
for name, call in calls.items():
    t0 = time.perf_counter(); call(); out[name] = time.perf_counter() - t0
print(json.dumps(out))
"""


def compile_times() -> tuple[dict[str, float], dict[str, float]]:
    """Kernel compile (empty cache) and load (filled cache) times in fresh processes."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = []
        for _ in range(2):
            res = subprocess.run(
                [sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True, check=True
            )
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    return runs[0], runs[1]


def measure(stream: GyroStream, combo: tuple[str, str, str], repeat: int) -> tuple[float, float, float, float]:
    """Best of ``repeat``: kernel samples/s, integrate() samples/s (wall clock, then CPU time), peak bytes.

    CPU time is the fair figure on a machine shared with other work: wall-clock rates fall with the load.
    The peak is taken in one more call of its own: tracing allocations slows Python code down.
    """
    method, solver, omega = combo
    integrate(
        GyroStream(stream.t_ns[:10], stream.omega_b[:10], "warm", "sim"), method=method, solver=solver, omega=omega
    )
    kernel, total, cpu = 0.0, 0.0, 0.0
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        traj = integrate(stream, method=method, solver=solver, omega=omega)
        elapsed, cpu_s = time.perf_counter() - t0, time.process_time() - c0
        cpu = max(cpu, len(stream) / cpu_s)
        kernel = max(kernel, traj.samples_per_s)
        total = max(total, len(stream) / elapsed)
        del traj
    tracemalloc.start()
    tracemalloc.reset_peak()
    traj = integrate(stream, method=method, solver=solver, omega=omega)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del traj
    return kernel, total, cpu, float(peak)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000_000)
    parser.add_argument("--python-samples", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-compile", action="store_true", help="skip the compile-time measurement")
    args = parser.parse_args()

    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, cpus {os.cpu_count()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    if not args.no_compile:
        first, cached = compile_times()
        print("\nnumba compile time, s (fresh process, empty cache → same cache filled)")
        for name in first:
            print(f"  {name:24s} {first[name]:7.2f} → {cached[name]:6.3f}")

    stream = varied_stream(args.samples)
    n_py = min(args.python_samples, args.samples)
    t_list = stream.t_ns[:n_py].tolist()
    w_list = [tuple(r) for r in stream.omega_b[:n_py].tolist()]
    t0, c0 = time.perf_counter(), time.process_time()
    python_loop(t_list, w_list)
    py_rate = n_py / (time.perf_counter() - t0)
    py_cpu = n_py / (time.process_time() - c0)
    io_bytes_in = stream.t_ns.nbytes + stream.omega_b.nbytes
    print(
        f"\nbaseline: pure-Python quaternion exp + zoh loop, {n_py} samples: {py_rate / 1e6:.3f} M samples/s "
        f"(wall), {py_cpu / 1e6:.3f} M/s (CPU time)"
    )
    print(f"{args.samples} samples of varied motion, best of {args.repeat}")
    print(
        f"{'method/solver/omega':22s} {'loop M/s':>9s} {'×python':>8s} {'call M/s':>9s} {'×python':>8s} "
        f"{'÷loop':>6s} {'cpu M/s':>8s} {'×python':>8s} {'peak MB':>8s} {'÷(in+out)':>9s}  target (on the CPU rate)"
    )
    for combo in VALID_COMBINATIONS:
        kernel, total, cpu, peak = measure(stream, combo, args.repeat)
        method = combo[0]
        out_bytes = args.samples * (32 + (8 if method == "quat" else 16 if method == "matrix" else 25))
        target = TARGETS.get(combo)
        verdict = "" if target is None else f"≥ {target / 1e6:.0f} M/s {'met' if cpu >= target else 'MISSED'}"
        print(
            f"{'/'.join(combo):22s} {kernel / 1e6:9.2f} {kernel / py_rate:8.0f} {total / 1e6:9.2f} "
            f"{total / py_rate:8.0f} {total / kernel:6.2f} {cpu / 1e6:8.2f} {cpu / py_cpu:8.0f} {peak / 1e6:8.0f} "
            f"{peak / (io_bytes_in + out_bytes):9.2f}  {verdict}"
        )
    print(
        "\nloop: the compiled loop alone, wall clock; call: the whole integrate() call, wall clock (÷loop: its share"
        " of the loop's rate); cpu: that call"
        " on CPU time (the fair figure on a shared machine).\npeak MB: memory integrate() allocated (tracemalloc),"
        " its own output included; ÷(in+out): that peak over the input arrays plus the trajectory's arrays."
    )


if __name__ == "__main__":
    main()
