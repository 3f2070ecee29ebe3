"""Ahead-of-time build of the continuum's kernels (cold start of a fresh process).

Why: a numba JIT kernel loaded from numba's cache still pays numba's one-off runtime set-up on the
first call of a process (its typing/lowering registries, which import scipy.linalg too): measured
~0.3 s of CPU (several s of wall on the loaded 2-core machine) before the first curve, against
~10 ms of CPU for the curve itself. The same kernel source compiled ahead of time by numba.pycc into a
plain CPython extension (``continuum/_aot_kernels*.so``) loads in < 1 ms and needs no numba at run time.

``python -m continuum.aot_build`` (``make`` runs it after installing; needs a C compiler) builds
``continuum/_aot_kernels`` from the harmonic balance's ``periodic._step_k`` / ``periodic._merit_k``,
the complex tridiagonal solve ``discretize.tri_c``, and the time stepping's ``bdf._period_k`` /
``bdf._start_k`` (the very kernels the JIT uses, with explicit types) and records a digest of their source files. ``load()`` returns the module only
if that digest matches the current files: after an edit of either file the stale extension is ignored
and the JIT kernels (numba cache) are used until ``python -m continuum.aot_build`` runs again.
This module only loads (the kernels' modules import it); building is ``aot_build``.
``DRUMRHEO_NO_AOT=1`` disables it (the bench's JIT rows).
"""
from __future__ import annotations

import hashlib
import importlib
import os
from pathlib import Path

MODULE = "_aot_kernels"
SIG_STEP = ("Tuple((f8[:,:,::1], f8))(f8[:,:,::1], f8[:,::1], f8[:,::1], f8[::1], f8[::1], f8[::1], "
            "f8, f8, f8, f8, f8)")
SIG_MERIT = ("f8(f8[:,:,::1], f8[:,::1], f8[:,::1], f8[::1], f8[::1], f8[::1], f8, f8, f8, f8, f8, "
             "f8)")
SIG_TRI = "c16[::1](c16[::1], c16[::1], c16[::1], c16[::1])"
# time stepping (bdf._period_k, bdf._start_k): arrays C-contiguous, integers int64
_A1, _A2, _A3 = "f8[::1]", "f8[:,::1]", "f8[:,:,::1]"
SIG_PERIOD = ("UniTuple(i8, 4)(" + ", ".join([_A3, "i8", "i8", "f8", "f8", "i8", _A1, _A1, _A1, _A1, _A1, _A1,
                                             "f8", "f8", "f8", "f8", "f8", "i8", _A2, _A1, _A2, _A3, _A3, _A3,
                                             _A1, _A1, "i8", _A3, _A3]) + ")")
SIG_START = ("Tuple((f8[::1], c16[::1]))(" + ", ".join([_A1, "c16", "c16", "i8", _A1, _A1, _A1, "f8", "f8",
                                                         "f8", "f8", "i8", "b1"]) + ")")
_SIGS = SIG_STEP + SIG_MERIT + SIG_TRI + SIG_PERIOD + SIG_START
_SOURCES = ("periodic.py", "discretize.py", "bdf.py")      # where the compiled kernels are defined


def source_digest() -> str:
    """Digest of the source files the kernels live in and the signatures (what the extension was
    built from); a file hash, not the functions' source: cheap enough for the first call."""
    pkg = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((pkg / name).read_bytes())
    h.update(_SIGS.encode())
    return h.hexdigest()[:16]


def digest_file(pkg_dir: Path) -> Path:
    return pkg_dir / f"{MODULE}.digest"


CACHE: dict = {}


def load():
    """The AOT module if built from the current kernel source, else None (JIT kernels are used)."""
    if "mod" in CACHE:
        return CACHE["mod"]
    mod = None
    if os.environ.get("DRUMRHEO_NO_AOT", "") not in ("1", "true", "yes"):
        pkg = Path(__file__).resolve().parent
        df = digest_file(pkg)
        try:
            if df.is_file() and df.read_text().strip() == source_digest():
                mod = importlib.import_module(f"{__package__}.{MODULE}")
        except ImportError:
            mod = None
    CACHE["mod"] = mod
    return mod
