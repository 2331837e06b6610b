"""Figure 3 of the thesis from saved results, without retraining.

    options-rl plot logs/experiments/thesis_<n> [--window 200]

reads results.csv (method, seed, episode, reward) and writes fig3_reward_curves.png. The
test-set figures of any set of runs come from `options-rl report`.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import textwrap
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from options_rl.common_io import atomic_write_text, save_figure
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.records import label

LEGEND_WIDTH = 100  # characters per legend line: the methods' labels are long
COLOURS = {"selector": "tab:blue", "selector_coordinated": "tab:green", "ccea": "tab:red", "ccea_d": "tab:orange"}


def read_results(path: Path) -> dict[str, np.ndarray]:
    """{method: rewards [n_seeds, n_episodes]} from results.csv."""
    per: dict[str, dict[int, list[tuple[int, float]]]] = defaultdict(lambda: defaultdict(list))
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            per[row["method"]][int(row["seed"])].append((int(row["episode"]), float(row["reward"])))
    out = {}
    for method, seeds in per.items():
        curves = [np.array([r for _, r in sorted(rows)]) for _, rows in sorted(seeds.items())]
        out[method] = equal_length(curves, f"{path}: method {method!r}")
    return out


def equal_length(curves: list[np.ndarray], what: str) -> np.ndarray:
    """Stack per-seed curves; where seeds ran different numbers of episodes the longer ones are
    cut to the shortest, with a warning that says so."""
    lengths = sorted({len(c) for c in curves})
    if len(lengths) > 1:
        warnings.warn(
            f"{what}: seeds have {lengths} episodes; the curve stops at {lengths[0]}, the shortest", stacklevel=2
        )
    return np.stack([c[: lengths[0]] for c in curves])


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    window = max(1, min(window, x.shape[-1]))
    kernel = np.ones(window) / window
    return np.apply_along_axis(lambda row: np.convolve(row, kernel, mode="valid"), -1, x)


def plot_reward_curves(results: dict[str, np.ndarray], path: Path, window: int = 200) -> Path:
    """Mean global reward per episode over seeds: a moving average with a 95% confidence band."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5.5), dpi=110, layout="constrained")  # the legend below the axes, labels wrapped
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for method, rewards in results.items():
        smooth = moving_average(rewards, window)  # [seeds, E - w + 1]
        episodes = np.arange(smooth.shape[1]) + window
        mean = smooth.mean(axis=0)
        n = smooth.shape[0]
        half = 1.96 * smooth.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(mean)
        colour = COLOURS.get(method)
        name = textwrap.fill(f"{label(method)} ({n} seeds)", LEGEND_WIDTH)
        ax.plot(episodes, mean, color=colour, label=name, linewidth=1.5)
        ax.fill_between(episodes, mean - half, mean + half, color=colour, alpha=0.25, linewidth=0)
    ax.set(
        xlabel="episode",
        ylabel=f"global reward (moving average, {window} episodes)",
        ylim=(-0.02, 1.02),
        title="Global reward per episode, mean over seeds with 95% CI (training, exploration included)",
    )
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3)
    fig.legend(fontsize=8, loc="outside lower center")
    return save_figure(fig, path)


def save_paths_plot(config: Any, paths: np.ndarray, reward: float, path: Path) -> Path:
    """The domain's path plot (paths [T+1, N, 2]) saved atomically."""
    from options_rl.envs.multi_rover.rendering import paths_figure

    return save_figure(paths_figure(config, paths, reward), path, bbox_inches="tight")


def write_fitness_csv(path: Path, results: list[dict]) -> None:
    """Skill evolution's per-generation history, one row per (skill, generation)."""
    rows = [{"kind": r["kind"], **row} for r in results for row in r["history"]]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, out.getvalue())


def plot_fitness(path: Path, results: list[dict]) -> Path:
    """Training fitness and validation reach of each evolved skill per generation."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.5), dpi=100)
    FigureCanvasAgg(fig)
    ax_fit, ax_val = fig.subplots(1, 2)
    for r in results:
        gens = [row["generation"] for row in r["history"]]
        ax_fit.plot(gens, [row["best_fitness"] for row in r["history"]], label=f"type {r['kind']}", linewidth=0.8)
        val = [
            (row["generation"], row["validation_reach"])
            for row in r["history"]
            if not np.isnan(row["validation_reach"])
        ]
        ax_val.plot(*zip(*val), marker=".", label=f"type {r['kind']}")
    ax_fit.set(xlabel="generation", ylabel="best fitness (eq. 8, per step)", title="training fitness")
    ax_val.set(
        xlabel="generation", ylabel="reach at T, of the reachable rovers", title="validation of the elite", ylim=(0, 1)
    )
    ax_val.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="options-rl plot", description="Redraw Figure 3 from results.csv.")
    parser.add_argument("experiment", type=Path, help="an experiment folder holding results.csv")
    parser.add_argument("--window", type=int, default=200, help="moving-average window in episodes")
    args = parser.parse_args(argv)
    results = read_results(args.experiment / "results.csv")
    out = plot_reward_curves(results, args.experiment / "fig3_reward_curves.png", args.window)
    print(f"wrote {out}")


if __name__ == "__main__":
    run_cli("options-rl plot", main, sys.argv[1:])
