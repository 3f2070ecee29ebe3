"""The one atomic PNG writer every layer uses."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from continuum.io import save_png


def test_save_png_is_atomic_and_closes_the_figure(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = save_png(fig, tmp_path / "sub" / "a.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["a.png"]       # no temporary left behind
    assert not plt.fignum_exists(fig.number)


def test_json_safe_has_no_nan_and_keeps_numbers():
    import json
    import math
    from pathlib import Path

    import numpy as np

    from continuum.io import json_safe, to_json
    o = {"a": np.float64(1.5), "b": float("nan"), "c": np.array([1.0, np.inf, -2.0]),
         "d": (np.int32(3), np.bool_(True)), "e": Path("/x"), 4: None}
    s = to_json(o)                                   # allow_nan=False: raises on any NaN left
    back = json.loads(s)
    assert back == {"a": 1.5, "b": None, "c": [1.0, None, -2.0], "d": [3, True], "e": "/x",
                    "4": None}
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in back["c"] if v)
    assert json_safe(np.float32(0.25)) == 0.25


def test_atomic_write_leaves_nothing_half_written(tmp_path):
    from continuum.io import atomic_write_text
    p = tmp_path / "deep" / "x.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two" and [q.name for q in p.parent.iterdir()] == ["x.txt"]
