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
from options_rl.zoo.console import command_summary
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


def decision_observations(run, model, n_episodes: int = 20, seed: int = 30_000) -> tuple[np.ndarray, np.ndarray]:
    """(observations [M, D], the agent of each [M]) at the team's greedy decision points."""
    runner = run.runner(n_episodes)
    point = runner.reset(seed=seed)
    seen: list[np.ndarray] = []
    agents: list[np.ndarray] = []
    while not point.done.all():
        seen.append(point.obs[point.needs_decision])
        agents.append(np.nonzero(point.needs_decision)[1])
        point = runner.step(model.predict(point.obs, runner.decision_mask(point.obs)))
    return np.concatenate(seen), np.concatenate(agents)


def _sweep_range(values: np.ndarray) -> tuple[float, float]:
    lo, hi = float(values.min()), float(values.max())
    return (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)


def explain_features(
    run_dir: Path,
    features: tuple[int, int],
    resolution: int = 60,
    out_dir: Path | None = None,
    ranges: tuple[float, float, float, float] | None = None,
):
    """Any env: sweep observation features i (x) and j (y), each agent's other features at the
    mean of its own decision-point observations; one panel per agent, each choosing among the
    options it may start there (its group's, where agents form groups). Returns (grid path,
    grids [1, N, ys, xs], xs, ys)."""
    run = load_run(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run.run_dir / "explain"
    runner = run.runner(1)
    model = run.model(runner)
    obs, who = decision_observations(run, model)
    i, j = features
    dim = obs.shape[1]
    for k in (i, j):
        if not 0 <= k < dim:
            raise ValueError(f"--features {i} {j}: feature {k} is outside the {dim}-dim observation")
    n_agents = model.n_agents
    overall = obs.mean(axis=0)
    references = np.stack([obs[who == a].mean(axis=0) if (who == a).any() else overall for a in range(n_agents)])
    if ranges is None:  # the values seen at decisions; a feature that never changed: +-0.5 around it
        (x0, x1), (y0, y1) = [_sweep_range(obs[:, k]) for k in (i, j)]
        ranges = (x0, x1, y0, y1)
    xs = np.linspace(ranges[0], ranges[1], resolution)
    ys = np.linspace(ranges[2], ranges[3], resolution)

    def make_obs(x: np.ndarray, y: np.ndarray) -> np.ndarray:  # [M, N, D]: every agent its own reference
        out = np.repeat(references[None], len(x), axis=0).astype(np.float32)
        out[:, :, i], out[:, :, j] = x[:, None], y[:, None]
        return out

    def q_fn(o: np.ndarray) -> np.ndarray:
        q = np.asarray(model.q_values(o))
        mask = runner.initiation_mask(o)
        return q if mask is None else np.where(mask, q, -np.inf)

    choices, _ = decision_grid(q_fn, make_obs, xs, ys)
    grids = choices[None]
    agents, option_names = run.labels(runner)
    grid = plot_grid(
        out_dir / f"decision_boundaries_f{i}_f{j}.png",
        grids,
        xs,
        ys,
        option_names,
        [f"features {i} (x) and {j} (y)"],
        agents,
        f"obs[{i}]",
        f"obs[{j}]",
    )
    return grid, grids, xs, ys


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="options-rl explain", description=command_summary(__doc__))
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
