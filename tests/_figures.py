"""Helpers of the figure tests: what a saved matplotlib figure shows (see the ``saved_figures``
fixture of conftest.py), and the secondary check that the file is a PNG."""

import numpy as np

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def is_png(path):
    return path.read_bytes()[:8] == PNG_MAGIC


def only(figures):
    """The one figure that was saved."""
    assert len(figures) == 1, f"{len(figures)} figures saved"
    return figures[0]


def legend_labels(legend):
    assert legend is not None, "no legend"
    return [t.get_text() for t in legend.get_texts()]


def arrows(ax):
    """The annotations drawn as arrows (a vehicle's heading head)."""
    from matplotlib.text import Annotation

    return [t for t in ax.texts if isinstance(t, Annotation) and t.arrow_patch is not None]


def plain_texts(ax):
    """The texts and annotations without an arrow, as strings."""
    from matplotlib.text import Annotation

    return [t.get_text() for t in ax.texts if not (isinstance(t, Annotation)
                                                   and t.arrow_patch is not None)]


def circles(ax):
    from matplotlib.patches import Circle

    return [p for p in ax.patches if isinstance(p, Circle)]


def lines_with_marker(ax, marker):
    return [line for line in ax.get_lines() if line.get_marker() == marker]


def points(lines):
    """The (x, y) points of ``lines``, as a sorted ``(n, 2)`` array (for set comparisons)."""
    if not lines:
        return np.empty((0, 2))
    xy = np.concatenate([np.column_stack([np.atleast_1d(line.get_xdata()),
                                          np.atleast_1d(line.get_ydata())]) for line in lines])
    return xy[np.lexsort(xy.T[::-1])]


def sorted_points(xy):
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return xy[np.lexsort(xy.T[::-1])]
