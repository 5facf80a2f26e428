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

import importlib
import os
import re
import sys
from pathlib import Path
from typing import Any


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


def _check_numba_environment() -> None:
    """Refuse numba settings under which the kernels cannot run, before numba reads them.

    Raises:
        ConfigError: ``NUMBA_DISABLE_JIT`` set (the kernels are numba's compiled
            functions, and the runs use them as such), or ``NUMBA_NUM_THREADS``
            below 1 (numba's import raises).
    """
    from imuprop.errors import ConfigError

    def number(name: str) -> int | None:
        text = os.environ.get(name, "").strip()
        return int(text) if re.fullmatch(r"[+-]?[0-9]+", text) else None  # anything else numba warns of and ignores

    disabled, threads = number("NUMBA_DISABLE_JIT"), number("NUMBA_NUM_THREADS")
    if disabled:
        raise ConfigError(
            f"NUMBA_DISABLE_JIT={os.environ['NUMBA_DISABLE_JIT'].strip()}: imuprop's integration loops need numba's "
            "compiler; expected it unset or 0"
        )
    if threads is not None and threads < 1:
        raise ConfigError(
            f"NUMBA_NUM_THREADS={os.environ['NUMBA_NUM_THREADS'].strip()}: expected a positive number of threads, "
            "or the variable unset"
        )


_check_numba_environment()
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
    "load_cached_alone",
    "remember_scalar_typing",
    "skip_probes",
]


_PROBES = (("numba.np.arraymath", "scipy.linalg"), ("numba.core.typing.cffi_utils", "cffi"))


def _import_probing_registries() -> None:
    """Import the registries of :data:`_PROBES` not imported yet, each with its package hidden."""
    for registry, package in _PROBES:
        if registry in sys.modules or package in sys.modules:
            continue
        sys.modules[package] = None  # type: ignore[assignment]  # importing it now raises ImportError
        try:
            importlib.import_module(registry)
        finally:
            del sys.modules[package]


def skip_probes() -> None:
    """Let numba load its registries without importing ``scipy.linalg`` or ``cffi``, for the rest of this process.

    Numba imports its registries before its first compile, and two of them
    import a package only to probe it: one imports ``scipy.linalg`` (when SciPy
    is installed) to learn whether ``np.correlate`` and ``np.convolve`` may
    call BLAS, about 0.4 s of CPU, a fifth of ``imuprop integrate`` on a small
    log; another imports ``cffi`` (when installed) and builds an ``FFI``, about
    0.04 s, to type CFFI functions. No kernel here calls BLAS or a CFFI
    function. From now on, numba's typing and target contexts import those two
    registries with the package hidden when they first load their registries,
    which makes the answer "no": in this process numba's ``np.correlate`` and
    ``np.convolve`` then take their own loop, and CFFI functions cannot be
    called from compiled code. Nothing is imported until numba loads its
    registries, which a process that only loads cached kernels never does
    (:func:`load_cached_alone`). So only a process imuprop owns calls this
    (the command line, before its first run); the library leaves numba as it
    is. A probe whose registry or package is already imported is left alone.
    """
    from numba.core import base
    from numba.core.typing import context

    for cls in (base.BaseContext, context.BaseContext):
        refresh = cls.refresh
        if getattr(refresh, "__module__", None) == __name__:
            continue

        def hidden_first(self: Any, refresh: Any = refresh) -> None:
            _import_probing_registries()
            refresh(self)

        cls.refresh = hidden_first  # type: ignore[method-assign]


def load_cached_alone() -> None:
    """Let numba load a cached kernel without loading its registries first, for the rest of this process.

    Before it loads a kernel from its cache, numba refreshes its typing and
    target contexts: it imports some sixty modules of typing templates and
    lowering implementations and installs their thousands of entries, about
    0.3 s of CPU of every command on a warm cache (a third of ``imuprop
    compare`` on a small log). Cached code needs none of it, only numba's
    runtime, which compiled code calls to take in and release arrays: a load
    now initialises that alone. A compile still loads the registries first, as
    numba's compiler refreshes both contexts itself. It changes a method of
    numba's for the whole process, so, like :func:`skip_probes`, only a process
    imuprop owns calls this; the library leaves numba as it is (and so does
    this, with a numba whose cache loads its kernels by other methods).
    """
    from numba.core import caching
    from numba.core.runtime.nrt import rtsys

    if getattr(caching.Cache.load_overload, "__module__", None) == __name__:
        return
    if not all(hasattr(caching.Cache, a) for a in ("_load_overload", "_guard_against_spurious_io_errors")):
        return  # a numba that loads otherwise: left as it is

    def load_overload(self: Any, sig: Any, target_context: Any) -> Any:
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    caching.Cache.load_overload = load_overload  # type: ignore[method-assign]


# (id of the function type, argument types, id of the typing context) → (the two, the signature)
_SCALAR_SIGNATURES: dict[tuple[int, tuple[Any, ...], int], tuple[Any, Any, Any]] = {}


def remember_scalar_typing() -> None:
    """Let numba type a builtin function on scalar argument types once, for the rest of this process.

    Numba types every call in a kernel (each ``*``, ``<``, ``abs``) by trying
    the function's typing templates in turn, and the first it tries for an
    operator is NumPy's: it finds the ufunc loop for the scalars, then
    declines, since no argument is an array. It keeps what failed, not what
    succeeded, so the default run's kernels type 1193 calls of 26 kinds that
    way, about 0.7 s of their 3.6 s of first compile. A signature of a builtin
    function type depends on that type and the argument types alone: this
    keeps each one for scalar arguments (numbers and booleans, literals
    included) and asks numba for the rest. The compiled code is the same
    (``tests/test_startup.py`` compares the LLVM IR of every kernel). It
    changes a method of numba's for the whole process, so, like
    :func:`skip_probes`, only a process imuprop owns calls this; the library
    leaves numba as it is.
    """
    from numba.core import types
    from numba.core.types.functions import BaseFunction

    resolve = BaseFunction.get_call_type
    if getattr(resolve, "__module__", None) == __name__:
        return
    scalar = (types.Number, types.Boolean)

    def get_call_type(self: Any, context: Any, args: Any, kws: Any) -> Any:
        if kws or not all(isinstance(a, scalar) for a in args):
            return resolve(self, context, args, kws)
        key = (id(self), tuple(args), id(context))
        if key not in _SCALAR_SIGNATURES:  # the function type and the context are kept: their ids stay theirs
            _SCALAR_SIGNATURES[key] = (self, context, resolve(self, context, args, kws))
        return _SCALAR_SIGNATURES[key][2]

    BaseFunction.get_call_type = get_call_type  # type: ignore[method-assign]
