"""The one place figures are set up: the non-interactive backend, the wrapped note under a
figure, plain-number log axes. Every module that draws takes pyplot from :func:`pyplot` and
saves through ``continuum.tools.io.save_png`` (atomic, closed after)."""
from __future__ import annotations


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display: CI, clusters, the demo)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def note(fig, text: str, fontsize: float = 6.5) -> None:
    """``text`` wrapped to the figure's width along its bottom edge (leave room for it with
    ``fig.tight_layout(rect=(0, 0.08, 1, 1))``)."""
    import textwrap
    width = int(fig.get_figwidth() * 19)           # characters of 6.5 pt per inch of width
    fig.text(0.01, 0.005, "\n".join(textwrap.wrap(text, width)), fontsize=fontsize, va="bottom")


def plain_log(ax, axis: str, ticks) -> None:
    """A log axis with plain numbers at ``ticks`` (no 2x10^0 labels, no minor labels)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator
    a = ax.xaxis if axis == "x" else ax.yaxis
    a.set_major_locator(FixedLocator(list(ticks)))
    a.set_major_formatter(lambda v, _: f"{v:g}")
    a.set_minor_locator(NullLocator())
    a.set_minor_formatter(NullFormatter())


def short_label(name: str) -> str:
    """A run's name as a legend shows it: a sweep point's index (``003-omega...`` -> ``003``),
    else the name cut to 24 characters (the full names are in the JSON beside the figure)."""
    head = name.split("-", 1)[0]
    return head if head.isdigit() and len(head) == 3 else (name if len(name) <= 24 else name[:23] + "…")


def legend_below(ax, ncol: int = 2, fontsize: float = 6.5) -> None:
    """The legend under the axes (off the data), ``ncol`` columns."""
    ax.legend(fontsize=fontsize, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=ncol,
              frameon=False)
