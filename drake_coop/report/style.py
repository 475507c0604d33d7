"""The one figure style of the package, and checks that a drawn figure reads cleanly.

Every figure of a study is made by :func:`~drake_coop.report.new_figure`, which returns a
:class:`StyledFigure`: matplotlib's constrained layout (axis labels, tick labels, titles and
colour bars of neighbouring axes are kept apart), and the rc parameters of :data:`STYLE` (font
sizes, grid, line widths) applied to everything the figure creates -- its axes, their ticks, and
the drawing itself -- without touching matplotlib's global ``rcParams``.

:func:`tidy_log_axis` gives a logarithmic axis plain-number labels at 1-2-5 steps and leaves its
minor ticks unlabelled (matplotlib labels the minor ticks of an axis spanning less than a decade,
and those labels collide). :func:`overlapping_labels` lists the texts of a drawn figure that
overlap (tick labels of one axis among themselves included); the tests run it on study figures.
"""

from __future__ import annotations

from contextlib import contextmanager

import re

import matplotlib
from matplotlib.axes import Axes
from matplotlib.axis import XAxis
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

__all__ = ["STYLE", "StyledFigure", "ReadableLocator", "style_context", "tidy_log_axis", "overlapping_labels"]

#: The rc parameters of every figure. Font sizes: title 11, axis labels 10, tick labels and
#: legends 9 (points); a light major grid below the data; lines 1.5 pt, markers 5 pt. The base
#: font size and the line width equal matplotlib's defaults, so that artists a study creates
#: after its axes (legends, annotations, reference lines) agree with those created here.
STYLE = {
    "font.size": 10.0,
    "axes.titlesize": 11.0,
    "axes.labelsize": 10.0,
    "xtick.labelsize": 9.0,
    "ytick.labelsize": 9.0,
    "legend.fontsize": 9.0,
    "legend.framealpha": 0.85,
    "axes.grid": True,
    "axes.grid.which": "major",
    "axes.axisbelow": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.5,
    "lines.markersize": 5.0,
    "axes.formatter.use_mathtext": True,
    "axes.formatter.limits": (-4, 5),
    "figure.constrained_layout.use": True,
    "figure.constrained_layout.h_pad": 0.04,
    "figure.constrained_layout.w_pad": 0.04,
    "savefig.bbox": "tight",
}


@contextmanager
def style_context():
    """Temporarily apply :data:`STYLE` to matplotlib's rc parameters (restored on exit)."""
    with matplotlib.rc_context(STYLE):
        yield


class ReadableLocator(MaxNLocator):
    """matplotlib's default tick locator (``MaxNLocator``, ``nbins="auto"``, steps 1-2-2.5-5-10),
    with fewer ticks on an x axis where their labels would not fit side by side.

    matplotlib spaces x ticks by about three label heights, which long labels such as
    ``-0.025`` exceed; this locator formats the candidate ticks, estimates their widths
    (0.62 em per character, 0.8 em between labels) and drops to fewer intervals until they fit.
    """

    def __init__(self):
        super().__init__(nbins="auto", steps=[1, 2, 2.5, 5, 10])

    def __call__(self):
        vmin, vmax = self.axis.get_view_interval()
        locs = self.tick_values(vmin, vmax)
        if not isinstance(self.axis, XAxis) or self.axis.axes is None:
            return locs
        room = self.axis.axes.bbox.width * 72.0 / self.axis.axes.get_figure(root=True).dpi
        nbins = len(locs) - 1
        while nbins > 2 and not self._fits(locs, vmin, vmax, room):
            nbins -= 1
            self.set_params(nbins=nbins)
            locs = self.tick_values(vmin, vmax)
        self.set_params(nbins="auto")
        return locs

    def _fits(self, locs, vmin, vmax, room: float) -> bool:
        """Whether neighbouring labels inside the view keep 0.8 em apart on ``room`` points."""
        lo, hi = min(vmin, vmax), max(vmin, vmax)
        if not hi > lo:
            return True
        shown = [x for x in locs if lo - 1e-9 * (hi - lo) <= x <= hi + 1e-9 * (hi - lo)]
        if len(shown) < 2:
            return True
        fmt = self.axis.get_major_formatter()
        fmt.set_locs(locs)
        size = self.axis.get_major_ticks(1)[0].label1.get_fontsize()
        widths = [0.62 * size * len(re.sub(r"\\mathdefault|[${}]", "", fmt(x, k))) for k, x in enumerate(shown)]
        per_unit = room / (hi - lo)
        return all((widths[k] + widths[k + 1]) / 2 + 0.8 * size <= (shown[k + 1] - shown[k]) * per_unit
                   for k in range(len(shown) - 1))


def _style_axes(ax) -> None:
    # tick labels are created lazily (often while drawing): fix their size on the axes now
    ax.tick_params(axis="x", which="both", labelsize=STYLE["xtick.labelsize"])
    ax.tick_params(axis="y", which="both", labelsize=STYLE["ytick.labelsize"])
    if ax.name == "rectilinear" and ax.xaxis.get_scale() == "linear":
        ax.xaxis.set_major_locator(ReadableLocator())
        ax.xaxis.isDefault_majloc = True  # still replaced by unit converters (dates) as the default is


def _under_style(cls, base_name, names):
    """Wrap the methods ``names`` of ``cls`` so that they run under :data:`STYLE`: matplotlib reads
    most rc parameters when an artist is made (``set_title`` even on every call). The wrappers'
    docstrings point to matplotlib's (whose examples are not ours to run as doctests)."""
    for name in names:
        base = getattr(cls, name)

        def make(base=base, name=name):
            def method(self, *args, **kwargs):
                with style_context():
                    return base(self, *args, **kwargs)
            method.__name__ = method.__qualname__ = name
            method.__doc__ = f"matplotlib's ``{base_name}.{name}``, run under :data:`STYLE`."
            return method

        setattr(cls, name, make())
    return cls


#: Axes methods that make artists or set texts, run under STYLE
_AXES_METHODS = ("plot", "semilogx", "semilogy", "loglog", "step", "errorbar", "scatter", "fill_between",
                 "fill_betweenx", "axhline", "axvline", "axhspan", "axvspan", "hlines", "vlines", "hist", "bar",
                 "barh", "stem", "imshow", "pcolormesh", "contour", "contourf", "legend", "text", "annotate",
                 "set_title", "set_xlabel", "set_ylabel", "twinx", "twiny", "inset_axes")


class _StyledAxes(Axes):
    """matplotlib's Axes whose artist-making methods run under :data:`STYLE`."""


_under_style(_StyledAxes, "Axes", _AXES_METHODS)


def _styled_axes(make, args, kwargs):
    """``make(*args, **kwargs)`` (an add_subplot / add_axes) under STYLE, plain 2-D axes as
    :class:`_StyledAxes`."""
    if not {"projection", "polar", "axes_class"} & set(kwargs):
        kwargs["axes_class"] = _StyledAxes
    with style_context():
        ax = make(*args, **kwargs)
    _style_axes(ax)
    return ax


class StyledFigure(Figure):
    """A matplotlib Figure in the package's style (:data:`STYLE`, constrained layout).

    Axes added by :meth:`add_subplot` or :meth:`add_axes` (and so by ``subplots``,
    ``subplot_mosaic``, ``twinx``) are created under :data:`STYLE`, as are the artists and texts
    their methods make (``plot``, ``legend``, ``set_title``, ...), and the figure is drawn under
    it. A study may still set any property explicitly (``ax.legend(fontsize=7)``).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("layout", "constrained")
        with style_context():
            super().__init__(*args, **kwargs)

    def add_subplot(self, *args, **kwargs):
        """matplotlib's ``Figure.add_subplot``, the axes made under :data:`STYLE`."""
        return _styled_axes(super().add_subplot, args, kwargs)

    def add_axes(self, *args, **kwargs):
        """matplotlib's ``Figure.add_axes``, the axes made under :data:`STYLE`."""
        return _styled_axes(super().add_axes, args, kwargs)

    def draw(self, renderer):
        """Draw under :data:`STYLE` (ticks and their labels are made while drawing)."""
        with style_context():
            return super().draw(renderer)


_under_style(StyledFigure, "Figure", ("suptitle", "supxlabel", "supylabel", "legend", "text", "colorbar"))


def tidy_log_axis(axis) -> None:
    """Plain-number labels at 1-2-5 steps on a logarithmic axis, minor ticks unlabelled.

    Parameters
    ----------
    axis : matplotlib.axis.Axis
        E.g. ``ax.xaxis`` after ``ax.set_xscale("log")``. When fewer than two 1-2-5 ticks fall in
        the view, matplotlib's locator falls back to evenly spaced ticks, still plainly labelled.

    Examples
    --------
    >>> from drake_coop.report import new_figure
    >>> ax = new_figure().add_subplot()
    >>> _ = ax.plot([2, 3, 5], [1, 2, 3])
    >>> ax.set_xscale("log")
    >>> tidy_log_axis(ax.xaxis)
    >>> overlapping_labels(ax.figure)
    []
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda value, _pos: f"{value:g}"))
    axis.set_minor_formatter(NullFormatter())


def _texts(fig, renderer):
    """(owner, kind, text, bbox) of every visible, non-empty text a reader sees."""
    out = []
    for k, ax in enumerate(fig.axes):
        if ax.name != "rectilinear" and ax.name != "polar":
            continue  # 3-D axes place their labels by projection; their boxes tell nothing
        for axis, name in ((ax.xaxis, "x"), (ax.yaxis, "y")):
            lo, hi = sorted(axis.get_view_interval())
            span = max(abs(hi - lo), 1e-300)
            i = 0 if name == "x" else 1
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                for label in (tick.label1, tick.label2):
                    pos = tick.get_loc()
                    if (label.get_visible() and label.get_text() and tick.get_visible()
                            and lo - 1e-9 * span <= pos <= hi + 1e-9 * span):
                        out.append((k, f"{name}tick", label.get_text(), label.get_window_extent(renderer)))
            if axis.label.get_visible() and axis.label.get_text():
                out.append((k, f"{name}label", axis.label.get_text(), axis.label.get_window_extent(renderer)))
            offset = axis.get_offset_text()
            if offset.get_visible() and offset.get_text():
                out.append((k, f"{name}offset", offset.get_text(), offset.get_window_extent(renderer)))
        if ax.title.get_visible() and ax.title.get_text():
            out.append((k, "title", ax.title.get_text(), ax.title.get_window_extent(renderer)))
    for text in fig.texts:  # suptitle, supxlabel, fig.text(...)
        if text.get_visible() and text.get_text():
            out.append((-1, "figure text", text.get_text(), text.get_window_extent(renderer)))
    return [t for t in out if t[3].width > 0 and t[3].height > 0]


def overlapping_labels(fig, pad: float = 0.5) -> list:
    """Pairs of texts of a figure that overlap when it is drawn, and texts lying on other axes.

    Tick labels (major and minor, inside the view), axis labels, offset texts and titles of
    every axes are compared with each other, within one axes and across axes; a tick label and
    its own axis' label, two labels of one axis, a title and a neighbour's tick labels all count.
    A text of one axes that runs into the plotting area of another (not its twin, inset or
    parent) is reported against ``"<index>:axes"``. Axes of other projections (3-D) are skipped:
    their labels sit where the projection puts them, and their boxes do not show overlaps.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Drawn here (``fig.canvas.draw()``); an Agg canvas is attached when it has none.
    pad : float
        Boxes are shrunk by this many pixels on each side first (anti-aliasing touches).

    Returns
    -------
    list of (str, str)
        The overlapping texts, ``"<axes index>:<kind>:<text>"`` each; empty when the figure
        reads cleanly.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = _texts(fig, renderer)

    def hit(p, q):
        return min(p.x1, q.x1) - max(p.x0, q.x0) > 2 * pad and min(p.y1, q.y1) - max(p.y0, q.y0) > 2 * pad

    out = []
    for a in range(len(texts)):
        ka, kind_a, ta, ba = texts[a]
        for b in range(a + 1, len(texts)):
            kb, kind_b, tb, bb = texts[b]
            if hit(ba, bb):
                out.append((f"{ka}:{kind_a}:{ta}", f"{kb}:{kind_b}:{tb}"))
    areas = [ax.get_window_extent(renderer) for ax in fig.axes]
    for ka, kind, text, box in texts:
        for j, area in enumerate(areas):
            if ka < 0 or j == ka or _nested(areas[ka], area) or not fig.axes[j].get_visible():
                continue
            if fig.axes[j].name not in ("rectilinear", "polar"):
                continue
            if hit(box, area):
                out.append((f"{ka}:{kind}:{text}", f"{j}:axes"))
    return out


def _nested(p, q) -> bool:
    """One box inside the other (twins share a box; insets and colour bars of an axes nest)."""
    def inside(a, b):
        return a.x0 >= b.x0 - 1 and a.x1 <= b.x1 + 1 and a.y0 >= b.y0 - 1 and a.y1 <= b.y1 + 1
    return inside(p, q) or inside(q, p)
