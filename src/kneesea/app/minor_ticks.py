"""The minor ticks of a finished figure drawn as two lines per axis (report figures' cost).

matplotlib makes a Tick object (three lines and two texts) for each minor tick of a log axis
and positions, labels and measures every one of them on each layout pass and on the draw:
about half the cost of a frequency-response figure of the report. :func:`minor_ticks_as_lines`
puts the same marks and grid lines, with the tick's own style, transform and clipping, into
one line of markers and one broken line per axis, and removes the axis' minor locator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import NullLocator

__all__ = ["MinorTicks", "minor_ticks_as_lines"]


class MinorTicks(Artist):
    """Lines drawn in place of an axis' minor ticks: not data, so not in ``Axes.get_lines``.

    Parameters
    ----------
    ax
        The axes drawn on.
    lines
        (line, tick line it stands for) pairs; each takes the tick line's properties.
    zorder
        Just above the axis' own, so the marks are drawn after its major ticks as before.
    """

    def __init__(self, ax: Axes, lines: Sequence[tuple[Line2D, Line2D]], zorder: float) -> None:
        super().__init__()
        self.set_zorder(zorder)
        self.set_in_layout(False)  # within the major ticks' reach, as the minor ticks were
        self.lines: list[Line2D] = []
        fig = ax.get_figure(root=False)
        assert fig is not None
        for line, like in lines:
            line.axes = ax
            line.set_figure(fig)
            line.update_from(like)  # style, transform and clipping of the tick's own line
            self.lines.append(line)

    def draw(self, renderer: object) -> None:
        """Draw the lines."""
        for line in self.lines:
            line.draw(renderer)  # type: ignore[arg-type]


def _in_view(axis: Axis, locs: np.ndarray) -> np.ndarray:
    """The locations matplotlib would draw: inside the view interval (in scale space)."""
    tr = axis.get_transform()
    lo, hi = np.sort(tr.transform(np.asarray(axis.get_view_interval(), dtype=float)))
    at = tr.transform(locs)
    tol = 1e-10 * (hi - lo)
    return locs[(at >= lo - tol) & (at <= hi + tol)]


def _lines_for(ax: Axes, axis: Axis, locs: np.ndarray) -> MinorTicks:
    proto = axis.get_minor_ticks(1)[0]
    x_axis = axis is ax.xaxis
    n = locs.size
    lines = []
    for mark in (proto.tick1line, proto.tick2line):
        if mark.get_visible():
            (c,) = np.asarray(mark.get_ydata() if x_axis else mark.get_xdata(), dtype=float)
            across = np.full(n, c)
            lines.append((Line2D(locs, across) if x_axis else Line2D(across, locs), mark))
    grid = proto.gridline
    if grid.get_visible():  # one path, broken by NaN between the grid lines
        along = np.repeat(locs, 3)
        along[2::3] = np.nan
        span = np.tile([0.0, 1.0, np.nan], n)
        lines.append((Line2D(along, span) if x_axis else Line2D(span, along), grid))
    return MinorTicks(ax, lines, float(np.nextafter(axis.get_zorder(), np.inf)))


def minor_ticks_as_lines(fig: Figure) -> None:
    """Draw the unlabelled minor ticks and minor grid lines of ``fig``'s axes as one line of
    markers and one broken line per axis, in place of matplotlib's Tick objects.

    The image is the same (``tests/app/test_figures.py``). Axes whose minor ticks carry
    labels (a log axis spanning under a decade) are left as they are. Call it on a finished
    figure: the ticks are those of its present view.
    """
    todo = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if isinstance(axis.get_minor_locator(), NullLocator):
                continue
            locs = _in_view(axis, np.asarray(axis.get_minorticklocs(), dtype=float))
            labels = axis.get_minor_formatter().format_ticks(locs.tolist())
            if locs.size and not any(labels):
                todo.append((ax, axis, locs))
    # shared axes share one locator: take every axis' locations before removing any
    for ax, axis, locs in todo:
        ax.add_artist(_lines_for(ax, axis, locs))
    for _, axis, _ in todo:
        axis.set_minor_locator(NullLocator())
