"""Integration throughput, compile time, memory and bandwidth, against baselines measured in the same run.

Run from the repository root:

    python benchmarks/bench_integrate.py            # 10⁷ samples, every method × solver × ω model
    python benchmarks/bench_integrate.py --samples 1000000 --repeat 1

Compile time: CPU seconds of one ``integrate()`` call (numba and the package already imported) in a
fresh process with an empty numba cache (a temporary ``NUMBA_CACHE_DIR``), for the default
combination, for every other one on its own and for all of them in one process, beside the compile
time of a trivial 20-line quaternion loop in a fresh process of its own; then the default on a
stream long enough to run in segments (its join compiled too, and 2.6e5 samples integrated), and
the default again with the cache filled. The default, the split default, the slowest single
combination, all 18 and the trivial loop are measured twice: as the library compiles them, and as
the command line does (``imuprop.propagate.own_process``), whose process skips numba's probes
(0.3-0.5 s of importing ``scipy.linalg`` and ``cffi`` when numba's registries first load, which
every figure of the library includes) and the colours of the messages of the typing errors numba
raises and catches as it compiles (0.1 s of the default's compile), and keeps the signatures numba
types for scalars (``imuprop.kernels.remember_scalar_typing``, 0.7 s of the default's compile).
Each figure is the least of ``--compile-repeat`` measurements (3).

Throughput: for every valid combination the compiled loops' rate (``Trajectory.samples_per_s``)
and the rate of the whole ``integrate()`` call, on the wall clock (what a user waits for: a long
run's segments run on threads of their own) and on CPU time, as multiples of a pure-Python
quaternion-exponential loop timed here on fewer samples (targets are multiples of its wall-clock
rate: absolute rates depend on the machine and its load), and beside them that same loop compiled
by numba, writing the outputs a quaternion run writes but checking nothing; the results against a
slow reference within 1e-12 rad are checked by ``tests/test_integrate_reference.py`` and
``tests/test_integrate_segments.py``. Memory: the peak ``integrate()`` allocated (tracemalloc) over
its input and output arrays. Bandwidth: the bytes in and out per second of the call's wall time
against a numpy copy of arrays of the same size, in the same run.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from imuprop import integrate, ordered, propagate
from imuprop.model import GyroStream
from imuprop.options import (
    DEFAULT_RENORMALIZE,
    VALID_COMBINATIONS,
    Method,
    OmegaModel,
    Solver,
    parse_renormalize,
)
from imuprop.simulate import motion

# Multiples of the pure-Python loop's rate (wall clock), and CPU seconds of compiling.
TARGETS = {("quat", "exp", "zoh"): 100.0, ("quat", "exp", "cubic"): 60.0, ("euler", "rk4", "zoh"): 25.0}
TARGETS |= {c: 40.0 for c in VALID_COMBINATIONS if c[0] == "matrix"}
TARGETS |= {c: 25.0 for c in VALID_COMBINATIONS if c[:2] == ("euler", "rk4")}
COMPILE_DEFAULT_S, COMPILE_ONE_S, COMPILE_ALL_S = 2.0, 3.0, 20.0
SPLIT_DEFAULT = "quat/exp/cubic, 2.6e5 samples, split"
_CLI = ", command line"
DEFAULT_CLI, SPLIT_CLI = "quat/exp/cubic" + _CLI, "split" + _CLI
TRIVIAL_CLI = "trivial loop" + _CLI
WORST = "matrix/rk4/cubic"  # the slowest single combination to compile
ALL_18 = "all 18 in one process"
DEFAULTS = ("quat/exp/cubic", SPLIT_DEFAULT, DEFAULT_CLI, SPLIT_CLI)  # the default path's compile target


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


def python_rates(t_list: list[int], w_list: list[tuple[float, float, float]], repeat: int) -> tuple[float, float]:
    """Samples per second of :func:`python_loop`, wall clock and CPU time, each the best of ``repeat``.

    A neighbour on a shared machine only ever slows the loop down (by half at times), and a slow
    baseline would flatter every multiple of it.
    """
    wall, cpu = 0.0, 0.0
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        python_loop(t_list, w_list)
        wall = max(wall, len(t_list) / (time.perf_counter() - t0))
        cpu = max(cpu, len(t_list) / (time.process_time() - c0))
    return wall, cpu


def compiled_loop_rate(stream: GyroStream, repeat: int) -> float:
    """Samples per CPU second of :func:`python_loop`'s arithmetic compiled by numba, writing fresh outputs.

    The outputs are what a quaternion run writes: ``(N, 4)`` states and ``(N,)`` ‖q‖ − 1; no input
    checks, no bias, no gimbal screen. What the baseline's arithmetic gives once compiled, beside
    which the targets' multiples of the baseline can be read.
    """
    import numba

    @numba.njit(nogil=True)
    def lean(t: np.ndarray, w: np.ndarray, out_q: np.ndarray, out_norm: np.ndarray) -> None:
        qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
        for k in range(t.size - 1):
            h = (t[k + 1] - t[k]) * 1e-9
            x, y, z = w[k, 0] * h, w[k, 1] * h, w[k, 2] * h
            a = math.sqrt(x * x + y * y + z * z)
            s = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
            ew, ex, ey, ez = math.cos(0.5 * a), s * x, s * y, s * z
            qw, qx, qy, qz = (
                qw * ew - qx * ex - qy * ey - qz * ez,
                qw * ex + qx * ew + qy * ez - qz * ey,
                qw * ey - qx * ez + qy * ew + qz * ex,
                qw * ez + qx * ey - qy * ex + qz * ew,
            )
            norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            out_norm[k + 1] = norm - 1.0
            qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
            out_q[k + 1, 0], out_q[k + 1, 1], out_q[k + 1, 2], out_q[k + 1, 3] = qw, qx, qy, qz

    n = len(stream)
    lean(stream.t_ns[:4], stream.omega_b[:4], np.empty((4, 4)), np.empty(4))
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        lean(stream.t_ns, stream.omega_b, np.empty((n, 4)), np.empty(n))
        best = min(best, time.process_time() - c0)
    return n / best


_TRIVIAL_LOOP = """
import sys, time
c0 = time.process_time()
if sys.argv[1:] == ["cli"]:  # numba as imuprop's command line has it: no probes, no colours
    from imuprop import propagate
    propagate.own_process()
import numba
import numpy as np
if sys.argv[1:] == ["cli"]:
    from imuprop.kernels import remember_scalar_typing, skip_probes
    skip_probes()
    remember_scalar_typing()

@numba.njit(cache=True)
def loop(t, w, out):
    qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
    for k in range(t.size - 1):
        h = (t[k + 1] - t[k]) * 1e-9
        x, y, z = 0.5 * h * w[k, 0], 0.5 * h * w[k, 1], 0.5 * h * w[k, 2]
        qw, qx, qy, qz = (
            qw - qx * x - qy * y - qz * z,
            qx + qw * x + qy * z - qz * y,
            qy + qw * y - qx * z + qz * x,
            qz + qw * z + qx * y - qy * x,
        )
        f = 1.0 / np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * f, qx * f, qy * f, qz * f
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2], out[k + 1, 3] = qw, qx, qy, qz
    return qw

c1 = time.process_time()
loop(np.arange(4, dtype=np.int64), np.zeros((4, 3)), np.zeros((4, 4)))
print(time.process_time() - c1)
"""

_COMPILE_PROBE = """
import sys, time
import numpy as np
import imuprop.propagate
combos = sys.argv[1:]
n = 8
if combos[0] == "cli":  # as the command line runs it (imuprop.propagate.own_process), before numba's import
    combos = combos[1:]
    imuprop.propagate.own_process()
import numba
import imuprop.kernels.quat, imuprop.kernels.matrix, imuprop.kernels.euler, imuprop.kernels.omega
from imuprop import integrate
from imuprop.model import GyroStream
if combos[0] == "split":  # long enough to run in segments: the join is compiled too
    combos, n = combos[1:], 2 * imuprop.propagate.SEGMENT_BLOCKS * imuprop.propagate.BLOCK + 1
t = np.arange(n, dtype=np.int64) * 5_000_000
stream = GyroStream(t, np.full((n, 3), 0.1), "probe", "sim")
c0 = time.process_time()
for combo in combos:
    m, s, o = combo.split("/")
    integrate(stream, method=m, solver=s, omega=o)
print(time.process_time() - c0)
"""


def _cpu_s(code: str, args: list[str], cache: str) -> float:
    """The CPU seconds ``code`` prints, run from a file (numba caches only functions from files)."""
    script = Path(cache) / "probe.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(cache) / "numba"))
    res = subprocess.run([sys.executable, str(script), *args], env=env, capture_output=True, text=True, check=True)
    return float(res.stdout.strip().splitlines()[-1])


def compile_times(repeat: int) -> dict[str, float]:
    """CPU seconds of compiling, each in a fresh process with an empty cache (a filled one for ``cached``).

    Each figure is the least of ``repeat`` measurements: a shared machine's neighbours only ever add
    to a compile's CPU time (through the caches and the clock), by a quarter and more at times.
    """
    out: dict[str, float] = {}

    def least(name: str, code: str, args: list[str], filled: str | None = None) -> None:
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as cache:
                sec = _cpu_s(code, args, cache)
                out[name] = min(out.get(name, sec), sec)
                if filled is not None:
                    sec = _cpu_s(code, args, cache)
                    out[filled] = min(out.get(filled, sec), sec)

    least("trivial 20-line quaternion loop", _TRIVIAL_LOOP, [])
    least(TRIVIAL_CLI, _TRIVIAL_LOOP, ["cli"])
    for combo in ["/".join(c) for c in VALID_COMBINATIONS]:
        least(combo, _COMPILE_PROBE, [combo], "default, cache filled" if combo == "quat/exp/cubic" else None)
    least(DEFAULT_CLI, _COMPILE_PROBE, ["cli", "quat/exp/cubic"])
    least(SPLIT_DEFAULT, _COMPILE_PROBE, ["split", "quat/exp/cubic"])
    least(SPLIT_CLI, _COMPILE_PROBE, ["cli", "split", "quat/exp/cubic"])
    least(WORST + _CLI, _COMPILE_PROBE, ["cli", WORST])
    least(ALL_18, _COMPILE_PROBE, ["/".join(c) for c in VALID_COMBINATIONS])
    least(ALL_18 + _CLI, _COMPILE_PROBE, ["cli", *("/".join(c) for c in VALID_COMBINATIONS)])
    return out


def print_compile_times(times: dict[str, float]) -> None:
    trivial = times["trivial 20-line quaternion loop"]
    print(
        "\nnumba compile, CPU s, fresh process, empty cache, least of the repeats "
        "(÷trivial: over the trivial loop's compile)"
    )
    untargeted = (ALL_18, ALL_18 + _CLI, "default, cache filled", "trivial 20-line quaternion loop", TRIVIAL_CLI)
    for name, sec in times.items():
        if name in untargeted:
            continue
        base = times[TRIVIAL_CLI] if name.endswith(_CLI) else trivial
        limit = COMPILE_DEFAULT_S if name in DEFAULTS else COMPILE_ONE_S
        verdict = "met" if sec <= limit else "MISSED"
        print(f"  {name:52s} {sec:6.2f} s  ÷trivial {sec / base:5.1f}   target ≤ {limit:.0f} s {verdict}")
    for name in untargeted:
        verdict = f"   target ≤ {COMPILE_ALL_S:.0f} s {'met' if times[name] <= COMPILE_ALL_S else 'MISSED'}"
        tail = verdict if name.startswith(ALL_18) else ""
        base = times[TRIVIAL_CLI] if name.endswith(_CLI) else trivial
        print(f"  {name:52s} {times[name]:6.2f} s  ÷trivial {times[name] / base:5.1f}{tail}")
    print("  (the command line's figures ÷ the trivial loop's as the command line compiles it)")


def copy_bandwidth(n_bytes_in: int, n_bytes_out: int, repeat: int = 3) -> float:
    """Bytes per second of a numpy copy of arrays of the given sizes (read plus written)."""
    src = np.ones(max((n_bytes_in + n_bytes_out) // 8, 1))
    dst = np.empty_like(src)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return 2.0 * src.nbytes / best


def measure(stream: GyroStream, combo: tuple[str, str, str], repeat: int) -> tuple[float, float, float, float]:
    """Best of ``repeat``: kernel samples/s, integrate() samples/s (wall clock, then CPU time), peak bytes.

    The wall clock is what a user waits for, and falls when another process holds a core; CPU time
    is steadier on a shared machine, but adds up the threads of a run in segments.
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
    parser.add_argument("--compile-repeat", type=int, default=3, help="compiles measured per figure (the least kept)")
    args = parser.parse_args()

    print(
        f"python {sys.version.split()[0]}, numpy {np.__version__}, cpus {os.cpu_count()}, "
        f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    if not args.no_compile:
        print_compile_times(compile_times(args.compile_repeat))

    stream = varied_stream(args.samples)
    n_py = min(args.python_samples, args.samples)
    t_list = stream.t_ns[:n_py].tolist()
    w_list = [tuple(r) for r in stream.omega_b[:n_py].tolist()]
    py_wall, py_cpu = python_rates(t_list, w_list, args.repeat)
    in_bytes = stream.t_ns.nbytes + stream.omega_b.nbytes
    lean = compiled_loop_rate(stream, args.repeat)
    rows = []
    for combo in VALID_COMBINATIONS:
        kernel, total, cpu, peak = measure(stream, combo, args.repeat)
        method = combo[0]
        out_bytes = args.samples * (32 + (8 if method == "quat" else 16 if method == "matrix" else 25))
        bandwidth = total * (in_bytes + out_bytes) / args.samples / copy_bandwidth(in_bytes, out_bytes)
        rows.append((combo, kernel, total, cpu, peak / (in_bytes + out_bytes), bandwidth))
    after_wall, after_cpu = python_rates(t_list, w_list, args.repeat)
    print(
        f"\nbaseline: pure-Python quaternion exp + zoh loop, {n_py} samples, best of {args.repeat} before the table"
        f" and after it: {py_wall / 1e6:.3f} and {after_wall / 1e6:.3f} M samples/s (wall clock),"
        f" {py_cpu / 1e6:.3f} and {after_cpu / 1e6:.3f} M/s (CPU); the faster is the baseline"
    )
    py_wall, py_cpu = max(py_wall, after_wall), max(py_cpu, after_cpu)
    print(
        f"the baseline's loop compiled by numba (libm sin, cos, a division; writing states and norms, no checks):"
        f" {lean / 1e6:.2f} M/s, {lean / py_cpu:.0f}× python"
    )
    print(
        f"{args.samples} samples of varied motion, best of {args.repeat}, load average {os.getloadavg()[0]:.2f},"
        f" {ordered.threads()} threads"
    )
    print(
        f"{'method/solver/omega':22s} {'segs':>4s} {'loop M/s':>9s} {'M/s':>6s} {'×python':>8s} {'cpu M/s':>8s}"
        f" {'×python':>8s} {'peak÷(in+out)':>13s} {'bandwidth':>9s}  target ×python (wall clock)"
    )
    for combo, kernel, total, cpu, peak_ratio, bandwidth in rows:
        target = TARGETS.get(combo)
        verdict = "" if target is None else f"≥ {target:.0f}× {'met' if total / py_wall >= target else 'MISSED'}"
        p = propagate.plan(Method(combo[0]), Solver(combo[1]), OmegaModel(combo[2]))
        segs = len(propagate.segments(p, args.samples - 1, parse_renormalize(DEFAULT_RENORMALIZE)))
        print(
            f"{'/'.join(combo):22s} {segs:4d} {kernel / 1e6:9.2f} {total / 1e6:6.2f} {total / py_wall:8.0f}"
            f" {cpu / 1e6:8.2f} {cpu / py_cpu:8.0f} {peak_ratio:13.2f} {bandwidth:9.1%}  {verdict}"
        )
    print(
        "\nsegs: the segments the run is cut into, run on threads of their own and joined (imuprop.propagate);"
        " a run of one makes each block's ω kernel and increments on a second thread while it steps the one before."
        "\nloop: the compiled loops alone, wall clock; M/s: the whole integrate() call, wall clock, and ×python"
        " its multiple of the baseline's wall-clock rate\n(what a user waits for; it falls when another process"
        " holds a core); cpu: the same call on CPU time, which threads raise, over the baseline's CPU rate."
        "\npeak÷(in+out): memory integrate() allocated"
        " (tracemalloc, its own output included) over the input plus the trajectory's arrays (target ≤ 1.0)."
        "\nbandwidth: the call's bytes in and out per second (wall clock) over a numpy copy's in the same run."
    )


if __name__ == "__main__":
    main()
