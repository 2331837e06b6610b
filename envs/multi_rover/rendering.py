"""Pictures of the multi-rover world: rgb frames for `render()` and path plots (thesis Fig. 4)."""

from __future__ import annotations

import numpy as np

from options_rl.envs.multi_rover.config import RoverConfig

TYPE_COLOURS = ("tab:orange", "tab:green", "tab:purple", "tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def type_colour(kind: int) -> str:
    return TYPE_COLOURS[kind % len(TYPE_COLOURS)]


def _figure(config: RoverConfig, width_px: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    aspect = config.world_height / config.world_width
    dpi = 100
    fig = Figure(figsize=(width_px / dpi, max(width_px * aspect, 120) / dpi + 0.4), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    return fig, ax


def draw_world(ax, config: RoverConfig) -> None:
    """World bounds and POIs coloured by type with their observation-radius circles."""
    from matplotlib.patches import Circle

    hw, hh = config.world_width / 2, config.world_height / 2
    ax.set_xlim(-hw, hw)
    ax.set_ylim(-hh, hh)
    ax.set_aspect("equal")
    for (x, y), kind in zip(config.poi_positions, config.poi_types):
        ax.add_patch(Circle((x, y), config.obs_radius, color=type_colour(kind), alpha=0.2))
        ax.plot([x], [y], marker="s", color=type_colour(kind), markersize=7)
        ax.annotate(str(kind), (x, y), textcoords="offset points", xytext=(5, 5), fontsize=8)


def render_rgb(
    config: RoverConfig, positions: np.ndarray, headings: np.ndarray, progress: int, t: int, width_px: int = 640
) -> np.ndarray:
    """An RGB frame [H, W, 3] uint8 of one env: POIs, radii, rovers with heading ticks."""
    fig, ax = _figure(config, width_px)
    draw_world(ax, config)
    ax.quiver(
        positions[:, 0], positions[:, 1], np.cos(headings), np.sin(headings), color="tab:blue", scale=40, width=0.004
    )
    ax.plot(positions[:, 0], positions[:, 1], "o", color="tab:blue", markersize=4)
    ax.set_title(f"t = {t}/{config.max_cycles}   progress {progress}/{len(config.sequence)}", fontsize=9)
    fig.tight_layout()
    canvas = fig.canvas
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def paths_figure(config: RoverConfig, paths: np.ndarray, reward: float, width_px: int = 960):
    """A path plot of paths [T+1, N, 2]: starts black, finals blue, one line per rover (the
    caller saves it)."""
    fig, ax = _figure(config, width_px)
    draw_world(ax, config)
    for i in range(paths.shape[1]):
        ax.plot(paths[:, i, 0], paths[:, i, 1], "-", linewidth=1.2, alpha=0.8, label=f"rover {i}")
    ax.plot(paths[0, :, 0], paths[0, :, 1], "o", color="black", markersize=4)
    ax.plot(paths[-1, :, 0], paths[-1, :, 1], "o", color="blue", markersize=5)
    ax.set_title(f"global reward {reward:.2f}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig
