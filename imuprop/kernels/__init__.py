"""Compiled loops of the integrators (numba, ``cache=True``), in small pieces compiled only when used.

A run is two kinds of kernel applied block by block (:mod:`imuprop.propagate`
drives them):

* an **ω kernel** per ω model (:mod:`.omega`): from the samples alone, the
  rotation vector of each interval (the Magnus expansion, for ``exp`` and
  ``forward``) or the rates at the RK4 stage times; it subtracts the bias and
  checks the block's timestamps and rates on the way;
* a **running product** per representation and kind of solver (:mod:`.quat`,
  :mod:`.matrix`): each interval's step as a quaternion or a matrix, which
  depends on the input only, since both kinematics ODEs are linear in the
  state, made in the loop that multiplies it into the state: the one
  sequential part.

The Euler-angle ODE is not linear in its state, so it has a stepper per solver
(:mod:`.euler`) fed by the ω kernel's stage rates. The products and steppers
write each state's outputs and keep the block's largest gimbal-screen margin
(:func:`.common.screen_margin`). Every kernel writes into arrays the caller
allocated. The update formulas are derived in ``docs/kinematics.md``.

Importing this package imports numba; :mod:`imuprop.propagate` imports it only
when an integration actually runs.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def _configure_numba_cache() -> None:
    """Point numba's cache at a user cache directory when the package directory is read-only.

    Numba reads ``NUMBA_CACHE_DIR`` when it is first imported, so this runs
    before ``import numba``. A value the user set is left alone.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    package_dir = Path(__file__).resolve().parent
    if os.access(package_dir, os.W_OK):
        return
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(Path(base) / "imuprop" / "numba")
    if "numba" in sys.modules:
        from numba.core import config

        config.reload_config()  # type: ignore[no-untyped-call]


_configure_numba_cache()

from imuprop.kernels.common import (  # noqa: E402
    BODY,
    COS_PITCH_FLOOR,
    CUBIC_SPREAD,
    SCREEN_OFF,
    WORLD,
    is_cached,
)

__all__ = [
    "BODY",
    "COS_PITCH_FLOOR",
    "CUBIC_SPREAD",
    "SCREEN_OFF",
    "WORLD",
    "is_cached",
    "skip_blas_probe",
]


def skip_blas_probe() -> None:
    """Let numba load its registries without importing ``scipy.linalg``, for the rest of this process.

    The first kernel a process compiles or loads from the cache makes numba
    import its NumPy registries, and one of them imports ``scipy.linalg`` (when
    SciPy is installed) to learn whether ``np.correlate`` and ``np.convolve``
    may call BLAS. That import costs about 0.4 s of CPU, a fifth of
    ``imuprop integrate`` on a small log, and no kernel here calls BLAS.
    Hiding ``scipy.linalg`` while the registry is imported makes the answer
    "no BLAS": in this process numba's ``np.correlate`` and
    ``np.convolve`` then take their own loop. So only a process imuprop owns
    calls this (the command line, before its first run); the library leaves
    numba as it is. Nothing happens when the registry or ``scipy.linalg`` is
    already imported.
    """
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None  # type: ignore[assignment]  # import scipy.linalg now raises ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules["scipy.linalg"]
