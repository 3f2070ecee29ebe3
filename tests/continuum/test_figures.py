"""The one atomic PNG writer every layer uses."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from continuum.figures import save_png


def test_save_png_is_atomic_and_closes_the_figure(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    out = save_png(fig, tmp_path / "sub" / "a.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["a.png"]       # no temporary left behind
    assert not plt.fignum_exists(fig.number)
