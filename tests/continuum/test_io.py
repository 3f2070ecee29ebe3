"""The atomic writers every layer uses (PNG, text)."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from continuum.tools.io import save_png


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

    from continuum.tools.io import json_safe, to_json
    o = {"a": np.float64(1.5), "b": float("nan"), "c": np.array([1.0, np.inf, -2.0]),
         "d": (np.int32(3), np.bool_(True)), "e": Path("/x"), 4: None}
    s = to_json(o)                                   # allow_nan=False: raises on any NaN left
    back = json.loads(s)
    assert back == {"a": 1.5, "b": None, "c": [1.0, None, -2.0], "d": [3, True], "e": "/x",
                    "4": None}
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in back["c"] if v)
    assert json_safe(np.float32(0.25)) == 0.25


def test_atomic_write_leaves_nothing_half_written(tmp_path):
    from continuum.tools.io import atomic_write_text
    p = tmp_path / "deep" / "x.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two" and [q.name for q in p.parent.iterdir()] == ["x.txt"]


def test_atomic_writes_from_two_threads_of_one_process_do_not_collide(tmp_path):
    """A sweep saves its manifest from the executor's done-callback thread and from the
    driver thread. With one temporary name per process the second rename found its
    temporary already renamed away (FileNotFoundError, seen in CI); now each thread has its
    own, so every write lands whole and the file is always one of the writes."""
    import threading
    from continuum.tools.io import atomic_write_text
    target = tmp_path / "sweep.json"
    texts = {f"writer {k}\n" * 200 for k in range(2)}
    errors = []

    def writer(text):
        try:
            for _ in range(300):
                atomic_write_text(target, text)
        except Exception as exc:      # noqa: BLE001 - the failure is what is tested
            errors.append(exc)

    ts = [threading.Thread(target=writer, args=(t,)) for t in texts]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert errors == []
    assert target.read_text() in texts
    assert not list(tmp_path.glob(".sweep.json.tmp*"))
