"""Decision boundaries of option selectors over two swept observation features (thesis Figs. 5-6).

The caller supplies `make_obs(x, y) -> obs [M, D]` (how the two features enter an
observation, the rest held at a reference) and `q_fn(obs [M, D]) -> Q [M, N, K]`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from options_rl.common_io import save_figure

OPTION_COLOURS = ("#f28e2b", "#59a14f", "#b07aa1", "#e15759", "#4e79a7", "#9c755f", "#edc948", "#76b7b2")


def decision_grid(
    q_fn: Callable[[np.ndarray], np.ndarray],
    make_obs: Callable[[np.ndarray, np.ndarray], np.ndarray],
    xs: np.ndarray,
    ys: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The options chosen over a 2-D sweep of two observation features.

    Args:
        q_fn: the observations make_obs gives -> Q-values [M, N, K].
        make_obs: (x [M], y [M]) -> M observations with the two features set.
        xs: [len(xs)] values of the first feature (columns).
        ys: [len(ys)] values of the second (rows).

    Returns:
        (choices [N, len(ys), len(xs)], the M = len(ys) * len(xs) observations that were
        scored, row-major over (y, x)).
    """
    gx, gy = np.meshgrid(xs, ys)
    obs = make_obs(gx.ravel(), gy.ravel())
    q = np.asarray(q_fn(obs))  # [M, N, K]
    choices = q.argmax(axis=-1).T.reshape(q.shape[1], len(ys), len(xs))
    return choices, obs


def draw_panel(ax, choices: np.ndarray, xs: np.ndarray, ys: np.ndarray, option_names: Sequence[str]) -> None:
    from matplotlib.colors import ListedColormap

    k = len(option_names)
    cmap = ListedColormap(OPTION_COLOURS[:k])
    ax.imshow(
        choices,
        origin="lower",
        extent=(xs[0], xs[-1], ys[0], ys[-1]),
        aspect="auto",
        cmap=cmap,
        vmin=-0.5,
        vmax=k - 0.5,
        interpolation="nearest",
    )


LEGEND_COLUMNS = 4


def _legend(fig, option_names: Sequence[str], ncol: int | None = None) -> None:
    from matplotlib.patches import Patch

    handles = [Patch(color=OPTION_COLOURS[i], label=name) for i, name in enumerate(option_names)]
    ncol = len(option_names) if ncol is None else ncol
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)


def plot_panel(
    path: Path,
    choices: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    option_names: Sequence[str],
    title: str,
    xlabel: str,
    ylabel: str,
) -> Path:
    """Figure 5: one agent's chosen option over the grid.

    Args:
        path: the PNG to write.
        choices: [len(ys), len(xs)] option indices.
        xs: the first feature's values.
        ys: the second feature's values.
        option_names: the K options' names (the legend).
        title: the panel's title.
        xlabel: the first feature's name.
        ylabel: the second feature's name.

    Returns:
        path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4.4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    draw_panel(ax, choices, xs, ys, option_names)
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    _legend(fig, option_names)
    fig.subplots_adjust(bottom=0.2)
    return _save(fig, path)


def plot_grid(
    path: Path,
    grids: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    option_names: Sequence[str],
    row_labels: Sequence[str],
    col_labels: Sequence[str],
    xlabel: str,
    ylabel: str,
) -> Path:
    """Figure 6: a grid of panels, for instance next type x agent.

    Args:
        path: the PNG to write.
        grids: [rows, cols, len(ys), len(xs)] option indices.
        xs: the first feature's values.
        ys: the second feature's values.
        option_names: the K options' names (the legend).
        row_labels: one per row.
        col_labels: one per column.
        xlabel: the first feature's name.
        ylabel: the second feature's name.

    Returns:
        path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows, cols = grids.shape[:2]
    ncol = min(len(option_names), LEGEND_COLUMNS)
    legend_rows = -(-len(option_names) // ncol)
    width = max(1.9 * cols + 1, 0.2 + ncol * max(0.6 + 0.07 * max(len(n) for n in option_names), 1.2))
    height = 1.7 * rows + 0.75 + 0.25 * legend_rows
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    for r in range(rows):
        for c in range(cols):
            ax = axes[r, c]
            draw_panel(ax, grids[r, c], xs, ys, option_names)
            if r == 0:
                ax.set_title(col_labels[c], fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{row_labels[r]}\n{ylabel}", fontsize=8)
            if r == rows - 1:
                ax.set_xlabel(xlabel, fontsize=8)
            ax.tick_params(labelsize=7)
    _legend(fig, option_names, ncol)
    bottom = (0.45 + 0.25 * legend_rows) / height  # the x labels and the legend's rows, in inches
    fig.subplots_adjust(bottom=bottom, left=0.08, right=0.98, top=1 - 0.3 / height, hspace=0.25, wspace=0.1)
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    return save_figure(fig, path)
