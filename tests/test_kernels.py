"""The compiled building blocks against numpy/scipy, and where numba keeps its cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from imuprop import kernels as kn
from imuprop import so3
from imuprop.kernels import euler as ke
from imuprop.kernels import matrix as km
from imuprop.kernels import omega as ko
from imuprop.kernels import quat as kq
from imuprop.kernels.common import BODY

# Around the switch from the polynomial to sin/cos (0.5 rad) and at the extremes.
ANGLES = [0.0, 1e-12, 1e-6, 1e-3, 0.1, 0.4999999, 0.5, 0.5000001, 1.0, 3.0, 3.14159, 6.0]


@pytest.mark.parametrize("angle", ANGLES)
def test_quaternion_exponential(angle: float) -> None:
    axis = np.array([0.48, -0.6, 0.64])
    v = angle * axis
    work = np.empty((5, 1))
    if kq.increments_exp(v, 1, BODY, work):  # past the series: by sin and cos
        kq.exp_large(v.reshape(1, 3), BODY, work)
    got = work[:4, 0]
    expected = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    np.testing.assert_allclose(got, expected, rtol=0, atol=3e-16)


@pytest.mark.parametrize("angle", ANGLES)
def test_rodrigues_matches_scipy(angle: float) -> None:
    v = angle * np.array([0.48, -0.6, 0.64])
    out = np.reshape(km.rodrigues(v[0], v[1], v[2]), (3, 3))
    np.testing.assert_allclose(out, Rotation.from_rotvec(v).as_matrix(), rtol=0, atol=1e-15)


def test_matrix_to_quaternion_and_back() -> None:
    rots = Rotation.random(200, random_state=3)
    mats = rots.as_matrix()
    # Include half turns about each axis, where the trace-based formula alone fails.
    mats = np.concatenate([mats, Rotation.from_rotvec(np.pi * np.eye(3)).as_matrix()])
    for m in mats:
        q = np.array(km.matrix_to_quat(tuple(m.ravel())))
        assert q[0] >= 0.0
        assert so3.geodesic_angle(q, so3.matrix_to_quat(m)) < 1e-15
        back = np.reshape(km.quat_to_matrix(q[0], q[1], q[2], q[3]), (3, 3))
        np.testing.assert_allclose(back, m, atol=1e-15)


@pytest.mark.parametrize("size", [1e-9, 1e-4, 0.02, 0.9])
def test_the_projected_product_is_the_polar_factor(size: float) -> None:
    rng = np.random.default_rng(4)
    r = Rotation.random(random_state=5).as_matrix() + size * rng.normal(size=(3, 3))
    f = Rotation.random(random_state=6).as_matrix()
    rf = r @ f
    expected, _ = polar(rf)
    flat, err, det, q, first = km.product(tuple(r.ravel()), tuple(f.ravel()), True)
    assert first == km.mul(tuple(r.ravel()), tuple(f.ravel()))  # R·F itself, before projection
    assert err == pytest.approx(np.linalg.norm(rf.T @ rf - np.eye(3)), rel=1e-12)
    assert det == pytest.approx(np.linalg.det(rf), rel=1e-12)
    assert q == km.matrix_to_quat(km.mul(tuple(r.ravel()), tuple(f.ravel())))  # of R·F, before projection
    got = np.reshape(flat, (3, 3))
    assert np.linalg.norm(got.T @ got - np.eye(3)) < 1e-15
    assert abs(np.linalg.det(got) - 1.0) < 1e-15
    if err <= 0.5:  # beyond that the product is projected through its quaternion
        np.testing.assert_allclose(got, expected, atol=1e-14)
    unprojected, *_ = km.product(tuple(r.ravel()), tuple(f.ravel()), False)
    assert unprojected == km.mul(tuple(r.ravel()), tuple(f.ravel()))


def test_cubic_weights_reproduce_cubics_on_uneven_nodes() -> None:
    nodes = np.array([-0.013, 0.0, 0.0041, 0.011])
    coef = np.array([0.7, -2.0, 30.0, 500.0])
    for x in (0.0, 0.001, 0.0041 * (0.5 - np.sqrt(3) / 6), 0.003):
        weights = np.array(ko.lagrange4(nodes[0], nodes[1], nodes[2], nodes[3], x))
        assert weights @ np.polyval(coef, nodes) == pytest.approx(np.polyval(coef, x), rel=1e-13)
        assert weights.sum() == pytest.approx(1.0, abs=1e-14)


def test_euler_rates_invert_the_rate_map() -> None:
    # ė = E_b·ω_b inverts ω_b = E_b⁻¹·ė, and ė = E_i·ω_i inverts ω_i = M·ė (docs/kinematics.md).
    a, b, g = 0.3, -0.7, 2.1
    edot = np.array([0.2, -0.5, 1.1])
    sa, ca, sb, cb, sg, cg = np.sin(a), np.cos(a), np.sin(b), np.cos(b), np.sin(g), np.cos(g)
    omega_b = np.array([[1, 0, -sb], [0, ca, sa * cb], [0, -sa, ca * cb]]) @ edot
    omega_i = np.array([[cb * cg, -sg, 0], [cb * sg, cg, 0], [-sb, 0, 1]]) @ edot
    np.testing.assert_allclose(so3.rotate(so3.euler_zyx_to_quat([a, b, g]), omega_b), omega_i, atol=1e-15)
    np.testing.assert_allclose(
        ke.euler_rate(a, b, g, omega_b[0], omega_b[1], omega_b[2], kn.BODY)[:3], edot, atol=1e-15
    )
    np.testing.assert_allclose(
        ke.euler_rate(a, b, g, omega_i[0], omega_i[1], omega_i[2], kn.WORLD)[:3], edot, atol=1e-15
    )
    *rates, floored = ke.euler_rate(0.1, np.pi / 2, 0.0, 0.1, 0.2, 0.3, kn.BODY)
    assert floored
    assert np.all(np.isfinite(rates))


_PROBE = """
import json, os, sys
from pathlib import Path
import numpy as np
real_access = os.access
if sys.argv[1] == "readonly":
    os.access = lambda p, mode, **kw: False if Path(p).name == "kernels" else real_access(p, mode, **kw)
from imuprop.kernels import euler as ke
from numba.core import config
if sys.argv[2] == "call":
    ke.start(np.zeros(3), np.empty(9), np.empty((1, 3)), np.empty((1, 4)))
print(json.dumps({"env": os.environ.get("NUMBA_CACHE_DIR"), "config": config.CACHE_DIR,
                  "hits": sum(ke.start.stats.cache_hits.values())}))
"""


def _probe(mode: str, env: dict[str, str], call: bool = True) -> dict[str, object]:
    args = [sys.executable, "-c", _PROBE, mode, "call" if call else "import"]
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_cache_goes_to_the_user_cache_when_the_package_is_read_only(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    expected = str(tmp_path / "imuprop" / "numba")
    first = _probe("readonly", env)
    assert first["env"] == expected
    assert first["config"] == expected
    assert first["hits"] == 0
    assert any((tmp_path / "imuprop" / "numba").rglob("euler.start-*.nbi"))
    second = _probe("readonly", env)
    assert second["hits"] == 1  # loaded from that cache, not compiled again


def test_a_cache_dir_the_user_chose_is_kept(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "mine"), XDG_CACHE_HOME=str(tmp_path / "xdg"))
    result = _probe("readonly", env, call=False)
    assert result["config"] == str(tmp_path / "mine")
    assert not (tmp_path / "xdg").exists()


_PLAN_PROBE = """
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from imuprop import integrate, propagate
from imuprop.kernels import common, euler, matrix, omega, quat
from imuprop.model import GyroStream
from imuprop.options import Method, OmegaModel, Solver

def compiled():
    found = set()
    for mod in (common, euler, matrix, omega, quat):
        for name, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.signatures:
                found.add(obj.py_func.__module__ + "." + name)
    return found

stream = GyroStream(np.arange(40, dtype=np.int64) * 5_000_000, np.full((40, 3), 0.1), "probe", "sim")
out = {}
for combo in sys.argv[1:]:
    m, s, o = combo.split("/")
    before = compiled()
    integrate(stream, method=m, solver=s, omega=o, gimbal_margin_deg=89.0)  # every sample passes the screen
    p = propagate.plan(Method(m), Solver(s), OmegaModel(o))
    out[combo] = {"new": sorted(compiled() - before),
                  "plan": sorted(k.py_func.__module__ + "." + k.py_func.__name__ for k in p.kernels)}
print(json.dumps(out))
"""


def test_a_run_compiles_exactly_its_plans_kernels(tmp_path: Path) -> None:
    """The compile notice lists ``Plan.kernels``: a first run compiles those and nothing else."""
    combos = ["quat/exp/cubic", "matrix/rk4/linear", "euler/rk4/zoh", "quat/forward/zoh"]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    res = subprocess.run(
        [sys.executable, "-c", _PLAN_PROBE, *combos], env=env, capture_output=True, text=True, check=True
    )
    seen = json.loads(res.stdout.strip().splitlines()[-1])
    for combo in combos[:3]:  # nothing of theirs compiled before
        assert seen[combo]["new"] == seen[combo]["plan"], combo
    # quat/forward/zoh shares its product with quat/exp/cubic: only its ω kernel and increments are new.
    assert seen["quat/forward/zoh"]["new"] == [
        "imuprop.kernels.omega.rotvec_zoh",
        "imuprop.kernels.quat.increments_forward",
    ]
    assert "imuprop.kernels.quat.product" in seen["quat/forward/zoh"]["plan"]


# Integrates a stream long enough to split by METHOD/SOLVER/OMEGA in a fresh process, noting at the start
# of the whole stream's (timed) loop which of the kernels the run uses are not compiled yet.
_SPLIT_PROBE = """
import json, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from imuprop import integrate, propagate
from imuprop.kernels import common, matrix, omega, quat
from imuprop.model import GyroStream
from imuprop.options import Method, OmegaModel, Solver

m, s, o = sys.argv[1].split("/")
p = propagate.plan(Method(m), Solver(s), OmegaModel(o))
n = 2 * propagate.SEGMENT_BLOCKS * propagate.BLOCK + 1
late = []
loop = propagate._loop
def timed(plan, x, out, progress):
    if x.t_ns.size == n:
        late.extend(k.py_func.__name__ for k in p.used(n - 1, 1) if not k.signatures)
    return loop(plan, x, out, progress)
propagate._loop = timed
stream = GyroStream(np.arange(n, dtype=np.int64) * 5_000_000, np.full((n, 3), 0.1), "probe", "sim")
integrate(stream, method=m, solver=s, omega=o)
found = sorted(m.__name__ + "." + k for m in (common, matrix, omega, quat) for k, v in vars(m).items()
               if isinstance(v, CPUDispatcher) and v.signatures)
print(json.dumps({"new": found, "used": sorted(k.py_func.__module__ + "." + k.py_func.__name__
                                               for k in p.used(n - 1, 1)), "short": len(p.kernels), "late": late}))
"""


@pytest.mark.parametrize(
    ("combo", "joins"),
    [
        ("quat/exp/zoh", ["imuprop.kernels.common.join"]),
        ("matrix/forward/zoh", ["imuprop.kernels.matrix.chain_forward_raw", "imuprop.kernels.matrix.join_raw"]),
    ],
)
def test_a_long_run_compiles_its_join_before_its_loop(tmp_path: Path, combo: str, joins: list[str]) -> None:
    """A stream long enough to be split also runs its join: ``Plan.used`` lists it, compiled before the timed loop."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    command = [sys.executable, "-c", _SPLIT_PROBE, combo]
    res = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    seen = json.loads(res.stdout.strip().splitlines()[-1])
    assert seen["new"] == seen["used"]
    assert set(joins) <= set(seen["used"])
    assert seen["short"] == len(seen["used"]) - len(joins)
    assert seen["late"] == []


# Compiles the quaternion runs named in a fresh process, the stream long enough to split (so the join too),
# and prints the vector and scalar float multiplies in each kernel's optimised LLVM IR.
_VECTOR_PROBE = """
import json, re, sys
import numpy as np
from numba.core.registry import CPUDispatcher
from imuprop import integrate, propagate
from imuprop.kernels import common, omega, quat
from imuprop.model import GyroStream

n = 2 * propagate.SEGMENT_BLOCKS * propagate.BLOCK + 1
t = np.arange(n, dtype=np.int64) * 5_000_000
stream = GyroStream(t, np.sin(np.arange(3.0 * n).reshape(n, 3) * 1e-3), "probe", "sim")
for combo in sys.argv[1:]:
    m, s, o = combo.split("/")
    integrate(stream, method=m, solver=s, omega=o)
out = {}
for mod in (common, omega, quat):
    for name, d in vars(mod).items():
        if isinstance(d, CPUDispatcher) and d.signatures:
            ir = "".join(d.inspect_llvm().values())
            out[name] = [len(re.findall(r"fmul <\\d+ x double>", ir)), len(re.findall(r"fmul double", ir))]
print(json.dumps(out))
"""

# The loops the kernels' documentation says the compiler vectorises (imuprop.kernels.omega and .quat,
# imuprop.kernels.common.join); the running product is sequential.
VECTORISED = [
    "join", "increments_exp", "increments_forward", "increments_rk4",
    "rotvec_zoh", "rotvec_linear", "rotvec_cubic", "rates_linear", "rates_cubic",
]  # fmt: skip


def test_the_loops_said_to_be_vectorised_are(tmp_path: Path) -> None:
    """Vector multiplies in the optimised code of each loop over independent rows; none in the running product.

    A signed index from a variable start (numba wraps negative ones) or a float sum held to its order
    is enough to keep LLVM from vectorising a loop, and nothing else would show it: the results are the same.
    """
    combos = ["quat/exp/cubic", "quat/exp/zoh", "quat/exp/linear", "quat/rk4/cubic", "quat/rk4/linear",
              "quat/forward/zoh"]  # fmt: skip
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))  # numba shows no code it loaded from a cache
    res = subprocess.run(
        [sys.executable, "-c", _VECTOR_PROBE, *combos], env=env, capture_output=True, text=True, check=True
    )
    found = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(VECTORISED) <= set(found)
    for name in VECTORISED:
        assert found[name][0] > 0, f"{name} is not vectorised"
    assert found["product"][0] == 0
    assert found["product"][1] > 0
