"""Writing results: atomic files, PNG figures and JSON of numpy values, for every layer.

One definition each, here at the bottom of the stack (``continuum`` never imports ``harness``,
so the harness imports these). A file is written to a hidden temporary name in its target
folder, flushed, then renamed over the target: a reader sees the old file or the whole new one,
never half of it.

JSON never carries NaN or inf (they are not JSON): :func:`json_safe` turns them into ``null``.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import threading
from pathlib import Path


def _tmp_name(path: Path) -> Path:
    # process *and* thread: two threads of one process writing the same file (a sweep's
    # done-callbacks and its final save) must not rename each other's temporary away
    return path.with_name(f".{path.name}.tmp{os.getpid()}.{threading.get_ident()}")


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it over ``path``, on any error
    remove it (for writers that want a file name, such as h5py)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def atomic_write_bytes(path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def save_png(fig, path, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def json_safe(o):
    """A copy of ``o`` that ``json.dumps(..., allow_nan=False)`` accepts: numpy scalars and
    arrays become Python numbers and lists, NaN and +-inf become None, Paths become strings,
    tuples and sets become lists; anything else unknown becomes its ``str``."""
    if o is None or isinstance(o, (bool, str)):
        return o
    if isinstance(o, int):
        return o
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple, set, frozenset)):
        return [json_safe(v) for v in o]
    if isinstance(o, Path):
        return str(o)
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return str(o)
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return json_safe(float(o))
    return str(o)


def to_json(o, **kw) -> str:
    """``json.dumps`` of :func:`json_safe` (strict: no NaN can slip through)."""
    return json.dumps(json_safe(o), allow_nan=False, **kw)


def write_json(path, o, indent: int = 2) -> Path:
    return atomic_write_text(path, to_json(o, indent=indent) + "\n")


def replace_block(readme: Path, block: str, start: str, end: str, heading: str = "Generated") -> None:
    """Put ``block`` between the markers ``start`` and ``end`` of a README (appended under
    ``heading`` where the markers are not there yet)."""
    text = Path(readme).read_text(encoding="utf-8")
    a = text.find(start)
    if a >= 0 and end in text[a:]:
        # the end marker after this block's start: blocks of one README may share it
        b = text.index(end, a) + len(end)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip("\n") + f"\n\n## {heading}\n\n" + block + "\n"
    atomic_write_text(readme, text)


def refresh_block(readme, start: str, end: str, make) -> bool:
    """If ``readme`` exists and carries the marker ``start``, put ``make()`` (a block from
    ``start`` to ``end``) in place of its block; True when it did. A command that writes a
    campaign's JSON calls this, so the README's generated numbers follow the JSON."""
    readme = Path(readme)
    if not (readme.is_file() and start in readme.read_text(encoding="utf-8")):
        return False
    replace_block(readme, make(), start, end)
    return True
