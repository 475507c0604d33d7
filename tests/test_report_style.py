"""The shared figure style (report.style), the overlap check, and the progress helpers."""

from __future__ import annotations

import inspect
import math

import matplotlib
import matplotlib.image
import numpy as np
import pytest

from drake_coop.parallel import InlineExecutor
from drake_coop.report import (STYLE, ProgressExecutor, StyledFigure, new_figure, overlapping_labels, progress, say,
                               tidy_log_axis)


def test_new_figure_has_the_style_and_leaves_rcparams_alone():
    before = dict(matplotlib.rcParams)
    fig = new_figure(5.0, 3.0)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_title("t")
    ax.set_xlabel("x")
    fig.canvas.draw()
    assert isinstance(fig, StyledFigure)
    assert type(fig.get_layout_engine()).__name__ == "ConstrainedLayoutEngine"
    assert all(g.get_visible() for g in ax.xaxis.get_gridlines())
    assert ax.title.get_fontsize() == STYLE["axes.titlesize"]
    assert ax.xaxis.label.get_fontsize() == STYLE["axes.labelsize"]
    assert {t.get_fontsize() for t in ax.get_xticklabels()} == {STYLE["xtick.labelsize"]}
    assert ax.lines[0].get_linewidth() == STYLE["lines.linewidth"]
    after = dict(matplotlib.rcParams)
    assert {k for k in before if before[k] != after[k]} == set()


def test_overlapping_labels_finds_collisions_and_passes_clean_figures():
    fig = new_figure(6.4, 4.0)
    ax = fig.add_subplot()
    ax.plot([1, 2], [1, 2])
    assert overlapping_labels(fig) == []
    # two texts forced onto each other: a long y label and a title moved onto the tick labels
    ax.set_xticks([1.0, 1.01], ["first label", "second label"])
    hits = overlapping_labels(fig)
    assert any("first label" in a and "second label" in b for a, b in hits)


def test_subplot_labels_kept_apart_by_the_layout():
    """Without a layout engine the right axes' y label runs into the left axes (the runs.png case)."""
    from matplotlib.figure import Figure

    def draw(fig):
        for k in range(2):
            ax = fig.add_subplot(1, 2, k + 1)
            ax.plot([4.0, 4.07], [4.0, 4.07])
            ax.set_ylabel("true lumped norm, synthesized")
            ax.set_xlabel("true lumped norm, initial")
        return fig

    plain = draw(Figure(figsize=(8.0, 4.0)))
    assert overlapping_labels(plain)  # the check sees the collision ...
    assert overlapping_labels(draw(new_figure(8.0, 4.0))) == []  # ... and the shared style avoids it


def test_long_x_tick_labels_are_thinned_out_not_overlapped():
    """The walk study's contact_swing_steps case: matplotlib spaces x ticks by about three label
    heights, too close for labels like -0.015 (found colliding there by overlapping_labels)."""
    from matplotlib.ticker import MaxNLocator

    def draw(locator):
        fig = new_figure(9.0, 4.0)
        for k in range(2):
            ax = fig.add_subplot(1, 2, k + 1)
            x = np.linspace(-0.015, 0.005, 20)
            ax.plot(x, x**2, ".-")
            ax.set_xlabel("x rel. CoM [m]")
            if locator:
                ax.xaxis.set_major_locator(locator())
        return fig

    plain = draw(lambda: MaxNLocator(nbins="auto", steps=[1, 2, 2.5, 5, 10]))  # matplotlib's default
    assert any("xtick" in a and "xtick" in b for a, b in overlapping_labels(plain))
    styled = draw(None)
    assert overlapping_labels(styled) == []
    assert all(len([t for t in ax.get_xticklabels() if t.get_text()]) >= 4 for ax in styled.axes)


@pytest.mark.parametrize("lo, hi, width", [(2.0, 3.0, 7.0), (2.0, 6.0, 7.0), (2.0, 50.0, 7.0), (0.9, 2000.0, 7.0),
                                           (2.0, 9.0, 3.0), (20.0, 90.0, 3.0), (2.0, 12.0, 3.0)])
def test_tidy_log_axis_labels_do_not_collide(lo, hi, width):
    fig = new_figure(width, 3.0)
    ax = fig.add_subplot()
    x = np.geomspace(lo, hi, 7)
    ax.plot(x, np.log(x), "o-")
    ax.plot(np.log(x) + 1.0, x)
    ax.set_xscale("log")
    ax.set_yscale("log")
    tidy_log_axis(ax.xaxis)
    tidy_log_axis(ax.yaxis)
    assert overlapping_labels(fig) == []
    fig.canvas.draw()
    labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    assert len(labels) >= 2 and all(math.isfinite(float(s)) for s in labels)  # plain numbers, no 10^k


def test_untidy_log_axis_collides_below_a_decade():
    """The defect tidy_log_axis removes: matplotlib labels the minor ticks of a short log axis."""
    fig = new_figure(3.0, 3.0)
    ax = fig.add_subplot()
    ax.plot([2.0, 9.0], [2.0, 9.0])
    ax.set_xscale("log")
    ax.set_yscale("log")
    assert overlapping_labels(fig)


def test_progress_is_silent_off_a_terminal_and_say_writes_stderr(capsys):
    bar = progress(range(4), "rows")
    assert bar.disable  # pytest captures stderr: not a terminal
    assert list(bar) == [0, 1, 2, 3]
    say("row 4 (DG, N = 3): distributed")
    out = capsys.readouterr()
    assert out.out == "" and "row 4 (DG, N = 3): distributed" in out.err


def test_progress_executor_reports_each_item_and_keeps_results(capsys):
    seen = []
    with ProgressExecutor(InlineExecutor(), "points", describe=lambda k, item: f"x = {item}") as ex:
        assert ex.map(math.sqrt, [1.0, 4.0, 9.0]) == [1.0, 2.0, 3.0]
        if "on_result" in inspect.signature(InlineExecutor.map).parameters:  # the executor API with callbacks
            ex.map(abs, [-1, -2], on_result=lambda k, v: seen.append((k, v)))
            assert seen == [(0, 1), (1, 2)]
    err = capsys.readouterr().err
    assert "points 1/3: x = 1.0 done" in err and "points 3/3: x = 9.0 done" in err


def test_progress_executor_tags_failures_like_its_inner_executor():
    with ProgressExecutor(InlineExecutor(), "points") as ex:
        with pytest.raises(ValueError, match="item 1"):
            ex.map(math.sqrt, [1.0, -1.0])


def test_figures_are_written_through_the_style(tmp_path):
    from drake_coop.report import write_results

    fig = new_figure(4.0, 3.0)
    fig.add_subplot().plot([0, 1], [1, 0])
    folder = write_results(tmp_path, {"x": 1}, figures={"f": fig}, dpi=100)
    image = matplotlib.image.imread(folder.figures["f"])
    assert image.ndim == 3 and 270 <= image.shape[0] <= 330 and 370 <= image.shape[1] <= 430  # 4 x 3 in, tight
