"""Figure 3 of the thesis from saved results, without retraining.

    python -m zoo.plot logs/experiments/thesis_<n> [--window 200] [--add NAME=FOLDER ...]

reads results.csv (method, seed, episode, reward) and writes fig3_reward_curves.png.
`--add selector_coordinated=logs/ablation/MultiRover-v0_1/qmix_term` adds the selector runs
found under FOLDER (each a folder with progress.csv) as one more method.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

COLOURS = {"selector": "tab:blue", "selector_coordinated": "tab:green", "ccea": "tab:red", "ccea_d": "tab:orange"}
LABELS = {"selector": "Q-network selection (thesis)", "selector_coordinated": "coordinated selection (QMIX, term.)",
          "ccea": "CCEA (G)", "ccea_d": "CCEA (D)"}


def read_results(path: Path) -> dict[str, np.ndarray]:
    """{method: rewards [n_seeds, n_episodes]} from results.csv."""
    per: dict[str, dict[int, list[tuple[int, float]]]] = defaultdict(lambda: defaultdict(list))
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            per[row["method"]][int(row["seed"])].append((int(row["episode"]), float(row["reward"])))
    out = {}
    for method, seeds in per.items():
        curves = [np.array([r for _, r in sorted(rows)]) for _, rows in sorted(seeds.items())]
        length = min(len(c) for c in curves)
        out[method] = np.stack([c[:length] for c in curves])
    return out


def read_selector_runs(folder: Path) -> np.ndarray:
    """Training rewards [n_runs, n_episodes] from the progress.csv of every run folder below `folder`."""
    curves = []
    for progress in sorted(Path(folder).glob("**/progress.csv")):
        with open(progress, newline="") as f:
            rows = sorted((int(float(r["episode"])), float(r["train/reward"])) for r in csv.DictReader(f))
        curves.append(np.array([reward for _, reward in rows]))
    if not curves:
        raise FileNotFoundError(f"no progress.csv below {folder}")
    length = min(len(c) for c in curves)
    return np.stack([c[:length] for c in curves])


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    window = max(1, min(window, x.shape[-1]))
    kernel = np.ones(window) / window
    return np.apply_along_axis(lambda row: np.convolve(row, kernel, mode="valid"), -1, x)


def plot_reward_curves(results: dict[str, np.ndarray], path: Path, window: int = 200) -> Path:
    """Mean global reward per episode over seeds: a moving average with a 95% confidence band."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for method, rewards in results.items():
        smooth = moving_average(rewards, window)  # [seeds, E - w + 1]
        episodes = np.arange(smooth.shape[1]) + window
        mean = smooth.mean(axis=0)
        n = smooth.shape[0]
        half = 1.96 * smooth.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.zeros_like(mean)
        colour = COLOURS.get(method)
        ax.plot(episodes, mean, color=colour, label=f"{LABELS.get(method, method)} ({n} seeds)", linewidth=1.5)
        ax.fill_between(episodes, mean - half, mean + half, color=colour, alpha=0.25, linewidth=0)
    ax.set(xlabel="episode", ylabel=f"global reward (moving average, {window} episodes)", ylim=(-0.02, 1.02),
           title="Global reward per episode, mean over seeds with 95% CI (training, exploration included)")
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp)
    tmp.replace(path)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m zoo.plot", description="Redraw Figure 3 from results.csv.")
    parser.add_argument("experiment", type=Path, help="an experiment folder holding results.csv")
    parser.add_argument("--window", type=int, default=200, help="moving-average window in episodes")
    parser.add_argument("--add", action="append", default=[], metavar="NAME=FOLDER",
                        help="also plot the selector runs below FOLDER as method NAME")
    args = parser.parse_args(argv)
    results = read_results(args.experiment / "results.csv")
    added: dict[str, list[np.ndarray]] = {}
    for item in args.add:  # the same NAME may be given for several folders (seeds run apart)
        name, _, folder = item.partition("=")
        added.setdefault(name, []).append(read_selector_runs(Path(folder)))
    for name, parts in added.items():
        length = min(p.shape[1] for p in parts)
        results[name] = np.concatenate([p[:, :length] for p in parts])
    out = plot_reward_curves(results, args.experiment / "fig3_reward_curves.png", args.window)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
