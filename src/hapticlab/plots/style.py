"""What every hapticlab figure shares: curve styles, legends, clipping, shading, saving.

A curve is told apart by colour, line style and marker at once, so that no two
curves of a panel look alike even printed in grey. The dotted line style is
kept for runs judged unstable: such a run is not a measurement of its
architecture, and its curve says so (dotted, faded, "(unstable)" in its label).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HapticlabError

#: matplotlib's "tab10" colours, written out so that no rc setting changes them
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
#: line styles of valid curves; ":" is reserved for runs judged unstable
LINESTYLES = ("-", "--", "-.")
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "h", "<")
UNSTABLE_LINESTYLE = ":"
UNSTABLE_ALPHA = 0.65
UNSTABLE_SUFFIX = " (unstable)"
#: markers drawn along a time series (enough to tell the curves apart, few enough to read)
MARKS_PER_CURVE = 8
DPI = 100


def curve_style(index: int, stable: bool = True, points: int | None = None,
                of: int = 1) -> dict[str, Any]:
    """``ax.plot`` keywords of curve ``index`` (0, 1, ...) of a panel of ``of`` curves.

    Colour, line style and marker cycle with periods 10, 3 and 10, so the
    triple repeats only after 30 curves. With ``points`` (a long time series)
    the markers are thinned to :data:`MARKS_PER_CURVE` and shifted curve by
    curve so that they do not sit on one another. An unstable run keeps its
    colour and marker and takes the dotted, faded style."""
    style = {"color": COLOURS[index % len(COLOURS)],
             "linestyle": LINESTYLES[index % len(LINESTYLES)],
             "marker": MARKERS[index % len(MARKERS)], "markersize": 5, "linewidth": 1.2}
    if points is not None and points > MARKS_PER_CURVE:
        step = max(1, points // MARKS_PER_CURVE)
        style["markevery"] = (int(index * step // max(of, 1)) % step, step)
    if not stable:
        style.update(linestyle=UNSTABLE_LINESTYLE, alpha=UNSTABLE_ALPHA, linewidth=1.0)
    return style


def new_figure(width_in: float, height_in: float):
    """A figure on the Agg canvas, laid out by matplotlib's constrained layout (which
    makes room for legends placed outside the axes)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def legend_outside(ax, handles=None, labels=None, title: str | None = None, fontsize=7):
    """A legend to the right of ``ax``, outside every axes' data area."""
    kw = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0,
          "fontsize": fontsize, "title": title, "title_fontsize": fontsize,
          "frameon": False}
    if handles is not None:
        return ax.legend(handles, labels if labels is not None else
                         [h.get_label() for h in handles], **kw)
    return ax.legend(**kw)


def value_range(arrays, pad: float = 0.08) -> tuple[float, float] | None:
    """``(low, high)`` spanning the finite values of ``arrays``, widened by ``pad`` of
    the span on each side; ``None`` when there is no finite value."""
    finite = [np.asarray(a, dtype=float)[np.isfinite(a)] for a in arrays]
    finite = [a for a in finite if a.size]
    if not finite:
        return None
    lo = min(float(a.min()) for a in finite)
    hi = max(float(a.max()) for a in finite)
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    return lo - pad * span, hi + pad * span


def clip_axis(ax, limits: tuple[float, float], curves: dict[str, np.ndarray], unit: str,
              basis: str = "the range of the valid curves", fontsize=7):
    """Set ``ax``'s y range to ``limits`` and, when a curve of ``curves`` (label:
    values) leaves it, write in the panel's top left corner which curve was clipped and
    how far it goes; ``basis`` says where the range comes from. Returns the note's
    :class:`~matplotlib.text.Text` or ``None``.

    The note is kept out of the layout (``set_in_layout(False)``): a long note that
    counted would make constrained layout shrink every panel of its column to leave
    room for it. :func:`fit_notes` wraps it to the panel's width once the layout is
    known."""
    lo, hi = limits
    ax.set_ylim(lo, hi)
    gone = []
    for label, values in curves.items():
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if v.size and (v.min() < lo or v.max() > hi):
            gone.append(f"{label} ({v.min():.3g} to {v.max():.3g} {unit})")
    if not gone:
        return None
    text = (f"y clipped to {lo:.3g} .. {hi:.3g} {unit}, {basis}; "
            f"beyond it: {'; '.join(gone)}")
    note = ax.text(0.01, 0.97, text, transform=ax.transAxes, ha="left", va="top",
                   fontsize=fontsize, color="#b00000", gid="clip-note", zorder=6,
                   bbox={"boxstyle": "square,pad=0.2", "facecolor": "white", "alpha": 0.85,
                         "edgecolor": "none"})
    note.set_in_layout(False)
    return note


def fit_notes(fig, gid: str = "clip-note") -> None:
    """Wrap every text of ``fig``'s axes with ``gid`` to its axes' width.

    Runs the layout first (``draw_without_rendering``), then measures: the words are
    refilled into as few lines as keep each line inside the panel (less its 2 % of
    margin). The notes are out of the layout, so refilling them moves no panel."""
    import textwrap

    notes = [t for ax in fig.axes for t in ax.texts if t.get_gid() == gid]
    if not notes:
        return
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    for note in notes:
        box = note.axes.get_window_extent(renderer)
        room = 0.96 * box.width
        words = " ".join(note.get_text().split())
        width = len(words)
        while True:
            note.set_text("\n".join(textwrap.wrap(words, width, break_on_hyphens=False,
                                                  break_long_words=False)))
            if note.get_window_extent(renderer).width <= room or width <= 10:
                break
            width = int(width * 0.9)


def shade(ax, time: np.ndarray, mask: np.ndarray, **kw):
    """Shade the full height of ``ax`` wherever ``mask`` is true (one collection)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return None
    return ax.fill_between(time, 0.0, 1.0, where=mask, step="post",
                           transform=ax.get_xaxis_transform(), linewidth=0.0, **kw)


def save_figure(fig, path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` (its suffix picks the format); a failure to write is a
    :class:`~hapticlab.errors.HapticlabError` naming the path."""
    path = Path(path)
    try:
        fig.savefig(path, dpi=dpi)
    except OSError as err:
        raise HapticlabError(f"cannot write plot {str(path)!r}: {err.strerror or err}") from None
    return path
