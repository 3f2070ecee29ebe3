"""Build the ahead-of-time kernels (``python -m continuum.aot_build``; see continuum.aot)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from .aot import MODULE, SIG_MERIT, SIG_PERIOD, SIG_START, SIG_STEP, SIG_TRI, CACHE, \
    digest_file, load, source_digest


def build(out_dir: str | os.PathLike | None = None, verbose: bool = True) -> Path:
    """Compile the extension into ``out_dir`` (default: this package) and write its digest."""
    from numba.pycc import CC
    from . import bdf as B
    from . import discretize as D
    from . import periodic as P
    pkg = Path(out_dir) if out_dir else Path(__file__).resolve().parent
    cc = CC(MODULE)
    cc.output_dir = str(pkg)
    cc.verbose = bool(verbose)
    cc.export("step_k", SIG_STEP)(P._step_k.py_func)
    cc.export("merit_k", SIG_MERIT)(P._merit_k.py_func)
    cc.export("tri_c", SIG_TRI)(D.tri_c.py_func)
    cc.export("period_k", SIG_PERIOD)(B._period_k.py_func)
    cc.export("start_k", SIG_START)(B._start_k.py_func)
    cc.compile()
    tmp = digest_file(pkg).with_suffix(".digest.tmp")
    tmp.write_text(source_digest() + "\n")
    os.replace(tmp, digest_file(pkg))
    return pkg



def main() -> int:
    import time
    t0 = time.perf_counter()
    try:
        pkg = build(verbose=False)
    except Exception as exc:          # no C compiler etc.: the JIT kernels remain (numba cache)
        print(f"drumrheo: AOT build of the harmonic-balance kernels failed ({exc}); the numba JIT "
              f"kernels (cached) are used instead", file=sys.stderr)
        return 1
    CACHE.clear()
    ok = load() is not None
    print(f"built {pkg / MODULE} in {time.perf_counter() - t0:.1f} s (digest {source_digest()}, "
          f"loadable: {ok})", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
