"""Remembering numba's scalar typing (imuprop.kernels.remember_scalar_typing) compiles the same code."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Compiles the kernels of the combinations given (the default long enough to split, so its join too)
# in a process with an empty cache, counting numba's typings of calls on scalar arguments; with
# REMEMBER, as imuprop's own process does. Prints each kernel's LLVM IR and the counts as JSON.
_COMPILE = """
import json, sys
import numpy as np
from numba.core import types
from numba.core.types.functions import BaseFunction
from imuprop import integrate, kernels, propagate
from imuprop.model import GyroStream

typed = {"scalar": 0}
numbas = BaseFunction.get_call_type
def counted(self, context, args, kws):
    typed["scalar"] += all(isinstance(a, (types.Number, types.Boolean)) for a in args) and not kws
    return numbas(self, context, args, kws)
BaseFunction.get_call_type = counted
if sys.argv[1] == "REMEMBER":
    kernels.remember_scalar_typing()
    kernels.remember_scalar_typing()  # once is enough: a second call changes nothing
n = 2 * propagate.SEGMENT_BLOCKS * propagate.BLOCK + 1
t = np.arange(n, dtype=np.int64) * 5_000_000
w = np.sin(np.arange(3 * n, dtype=np.float64).reshape(n, 3) * 1e-3)
stream = GyroStream(t, w, "probe", "sim")
last = {}
for combo in sys.argv[2:]:
    m, s, o = combo.split("/")
    last[combo] = integrate(stream, method=m, solver=s, omega=o).quat_wxyz[-1].tolist()
import gc
from numba.core.registry import CPUDispatcher
ir = {}
for d in gc.get_objects():
    if isinstance(d, CPUDispatcher) and d.signatures and d.py_func.__module__.startswith("imuprop."):
        for sig, text in d.inspect_llvm().items():
            ir[f"{d.py_func.__module__}.{d.py_func.__qualname__}{sig}"] = text
print(json.dumps({"typed": typed["scalar"], "remembered": len(kernels._SCALAR_SIGNATURES), "ir": ir, "last": last}))
"""

COMBOS = ["quat/exp/cubic", "matrix/rk4/cubic", "euler/rk4/cubic"]


def test_remembered_scalar_typing_compiles_the_same_kernels_with_a_fraction_of_the_typing(tmp_path: Path) -> None:
    script = tmp_path / "compile.py"  # numba caches only functions from files; the kernels are the package's
    script.write_text(_COMPILE, encoding="utf-8")
    procs = {}
    for mode in ("NUMBA", "REMEMBER"):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / mode), NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING="1")
        procs[mode] = subprocess.Popen(
            [sys.executable, str(script), mode, *COMBOS], stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env
        )
    out = {mode: json.loads(p.communicate()[0]) for mode, p in procs.items()}
    assert all(p.returncode == 0 for p in procs.values())
    plain, kept = out["NUMBA"], out["REMEMBER"]
    assert plain["remembered"] == 0
    assert len(plain["ir"]) >= 9  # the ω kernels, increments, products, join and Euler steppers of three runs
    assert kept["ir"] == plain["ir"]
    assert kept["last"] == plain["last"]
    # numba typed each kind of scalar call once, where it typed many calls of each kind
    assert kept["typed"] == kept["remembered"] > 0
    assert plain["typed"] > 10 * kept["typed"]
