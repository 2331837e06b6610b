"""Decision boundaries of a trained team (thesis Figs. 5 and 6).

    options-rl explain --run logs/selector/MultiRover-v0_<n> [--resolution 60]

Sweeps the distance sensed to the nearest rover (x) and to the nearest POI of the needed
type (y), both straight ahead, holding the rest of the observation at a reference: the
mean observation at the team's greedy decision points with that next type needed (see
options_rl.envs.multi_rover.skills.swept_observation). Writes <run>/explain/decision_boundary_agent_0.png
(one agent, next type 0) and decision_boundaries.png (agents x next types).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from options_rl.envs.multi_rover.skills import swept_observation
from options_rl.explain import decision_grid, plot_grid, plot_panel
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.runs.trust import add_trust_argument

XLABEL, YLABEL = "distance to nearest rover", "distance to nearest POI of the next type"


def reference_observations(run, model, n_episodes: int = 20, seed: int = 30_000) -> dict[int, np.ndarray]:
    """Mean decision-point observation per next type needed, from greedy episodes."""
    cfg = run.config
    runner = run.runner(n_episodes)
    point = runner.reset(seed=seed)
    seen: list[np.ndarray] = []
    while not point.done.all():
        seen.append(point.obs[point.needs_decision])
        point = runner.step(model.predict(point.obs))
    obs = np.concatenate(seen)
    onehot = obs[:, cfg.n_sensors : cfg.n_sensors + cfg.n_poi_types]
    refs = {}
    for k in range(cfg.n_poi_types):
        rows = obs[onehot[:, k] == 1]
        refs[k] = (rows if len(rows) else obs).mean(axis=0)
    return refs


def explain(run_dir: Path, resolution: int = 60, out_dir: Path | None = None, max_distance: float = 25.0):
    """Write Fig. 5 and Fig. 6 for the run; returns (panel path, grid path, grids, xs, ys)."""
    run = load_run(run_dir)
    cfg = run.config
    out_dir = Path(out_dir) if out_dir is not None else run.run_dir / "explain"
    model = run.model(run.runner(1))
    refs = reference_observations(run, model)
    xs = ys = np.linspace(0.0, max_distance, resolution)

    def q_fn(obs: np.ndarray) -> np.ndarray:
        return model.q_values(np.repeat(obs[:, None], cfg.n_rovers, axis=1))

    def sweep(k: int) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        return lambda x, y: swept_observation(cfg, refs[k], k, x, y)

    grids = np.stack(
        [decision_grid(q_fn, sweep(k), xs, ys)[0] for k in range(cfg.n_poi_types)]
    )  # [types, agents, len(ys), len(xs)]
    names = run.library.names
    panel = plot_panel(
        out_dir / "decision_boundary_agent_0.png", grids[0, 0], xs, ys, names, "rover_0, next type 0", XLABEL, YLABEL
    )
    grid = plot_grid(
        out_dir / "decision_boundaries.png",
        grids,
        xs,
        ys,
        names,
        [f"next type {k}" for k in range(cfg.n_poi_types)],
        [f"rover_{i}" for i in range(cfg.n_rovers)],
        "rover dist.",
        "POI dist.",
    )
    return panel, grid, grids, xs, ys


def decision_observations(run, model, n_episodes: int = 20, seed: int = 30_000) -> np.ndarray:
    """The observations [M, D] at the team's greedy decision points."""
    runner = run.runner(n_episodes)
    point = runner.reset(seed=seed)
    seen: list[np.ndarray] = []
    while not point.done.all():
        seen.append(point.obs[point.needs_decision])
        point = runner.step(model.predict(point.obs, runner.initiation_mask(point.obs)))
    return np.concatenate(seen)


def explain_features(
    run_dir: Path,
    features: tuple[int, int],
    resolution: int = 60,
    out_dir: Path | None = None,
    ranges: tuple[float, float, float, float] | None = None,
):
    """Any env: sweep observation features i (x) and j (y), the rest at the mean decision-point
    observation; one panel per agent. Returns (grid path, grids [1, N, ys, xs], xs, ys)."""
    run = load_run(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run.run_dir / "explain"
    model = run.model(run.runner(1))
    obs = decision_observations(run, model)
    i, j = features
    dim = obs.shape[1]
    for k in (i, j):
        if not 0 <= k < dim:
            raise ValueError(f"--features {i} {j}: feature {k} is outside the {dim}-dim observation")
    reference = obs.mean(axis=0)
    if ranges is None:
        ranges = (float(obs[:, i].min()), float(obs[:, i].max()), float(obs[:, j].min()), float(obs[:, j].max()))
    xs = np.linspace(ranges[0], ranges[1], resolution)
    ys = np.linspace(ranges[2], ranges[3], resolution)
    n_agents = model.n_agents

    def make_obs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        out = np.repeat(reference[None], len(x), axis=0).astype(np.float32)
        out[:, i], out[:, j] = x, y
        return out

    def q_fn(o: np.ndarray) -> np.ndarray:
        return model.q_values(np.repeat(o[:, None], n_agents, axis=1))

    choices, _ = decision_grid(q_fn, make_obs, xs, ys)
    grids = choices[None]
    agents = run.spec.agent_names()
    grid = plot_grid(
        out_dir / f"decision_boundaries_f{i}_f{j}.png",
        grids,
        xs,
        ys,
        run.library.names,
        [f"features {i} (x) and {j} (y)"],
        agents,
        f"obs[{i}]",
        f"obs[{j}]",
    )
    return grid, grids, xs, ys


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="options-rl explain", description=__doc__.split("\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="a selector run folder (logs/selector/...)")
    parser.add_argument("--resolution", type=int, default=60, help="grid cells per axis")
    parser.add_argument(
        "--features",
        type=int,
        nargs=2,
        default=None,
        metavar=("I", "J"),
        help="any env: sweep observation features I (x) and J (y), the rest at their mean",
    )
    parser.add_argument(
        "--ranges",
        type=float,
        nargs=4,
        default=None,
        metavar=("XLO", "XHI", "YLO", "YHI"),
        help="the sweep's ranges (default: the values seen at decisions)",
    )
    add_trust_argument(parser)
    args = parser.parse_args(argv)
    if args.features is not None or not load_run(args.run).is_rover:
        if args.features is None:
            raise ValueError("--features I J is needed for an env other than the rovers (two observation indices)")
        grid, *_ = explain_features(args.run, tuple(args.features), args.resolution, ranges=args.ranges)
        print(f"wrote {grid}")
        return
    panel, grid, *_ = explain(args.run, args.resolution)
    print(f"wrote {panel} and {grid}")


if __name__ == "__main__":
    run_cli("options-rl explain", main, sys.argv[1:])
