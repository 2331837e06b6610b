"""Roll out a trained team greedily, log it to rerun and draw its paths (thesis Fig. 4).

    options-rl enjoy --run logs/selector/MultiRover-v0_<n> [-n EPISODES] [--rrd out.rrd | --spawn]

Writes <run>/enjoy/rollout.rrd (open it with `rerun <file>`) and paths_episode_<k>.png.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from options_rl.explain import RerunRolloutLogger, Scene2D
from options_rl.wrappers.recording import StepRecorder
from options_rl.zoo.console import command_summary
from options_rl.zoo.plot import save_paths_plot
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.runs.trust import add_trust_argument


def enjoy(
    run_dir: Path,
    n_episodes: int = 1,
    rrd: Path | None = None,
    spawn: bool = False,
    out_dir: Path | None = None,
    seed: int = 20_000,
) -> tuple[Path | None, list[Path], list[float]]:
    """Greedy episodes of the run's team; returns (rrd path, path plots, rewards). Rover runs get
    the 2-D scene and path plots; any other env gets each agent's option, Q-values and the team
    reward as time series."""
    run = load_run(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run.run_dir / "enjoy"
    runner = run.runner(1, env_wrapper=StepRecorder)
    model = run.model(runner)
    agent_names, option_names = run.labels(runner)
    logger = RerunRolloutLogger(
        "options-rl enjoy",
        agent_names,
        option_names,
        rrd_path=None if spawn else (rrd or out_dir / "rollout.rrd"),
        spawn=spawn,
    )
    scene = getattr(run.spec.hooks, "scene", None)  # a domain hook; envs without one get time series only
    if scene is not None:
        logger.log_scene(Scene2D(**scene(run.spec)))
    plots, rewards = [], []
    for episode in range(n_episodes):
        logger.start_episode(episode)
        point = runner.reset(seed=seed + episode)
        paths = [runner.env.env.positions[0].copy()] if run.is_rover else []
        while not point.done.all():
            q = model.q_values(point.obs)[0]
            choices = model.predict(point.obs, runner.decision_mask(point.obs))
            decided = np.where(point.needs_decision[0][:, None], q, np.nan)
            point = runner.step(choices)
            for k, (_, reward, info) in enumerate(runner.env.drain()):
                team_reward = float(np.mean(reward[0]))
                if run.is_rover:
                    paths.append(info["positions"][0].copy())
                    scalars = {"progress": int(info["progress"][0]) / len(run.config.sequence), "reward": team_reward}
                    logger.log_step(info["positions"][0], runner.current[0], decided if k == 0 else None, scalars)
                else:
                    logger.log_step(None, runner.current[0], decided if k == 0 else None, {"reward": team_reward})
        rewards.append(float(point.episode_return[0]))
        if run.is_rover:
            plots.append(
                save_paths_plot(run.config, np.stack(paths), rewards[-1], out_dir / f"paths_episode_{episode}.png")
            )
    return logger.close(), plots, rewards


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="options-rl enjoy", description=command_summary(__doc__))
    parser.add_argument("--run", type=Path, required=True, help="a selector run folder (logs/selector/...)")
    parser.add_argument("-n", "--n-episodes", type=int, default=1)
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--rrd", type=Path, default=None, help="where to write the recording")
    target.add_argument("--spawn", action="store_true", help="open the rerun viewer instead of writing a file")
    add_trust_argument(parser)
    args = parser.parse_args(argv)
    rrd, plots, rewards = enjoy(args.run, args.n_episodes, args.rrd, args.spawn)
    for k, reward in enumerate(rewards):
        print(f"episode {k}: team return {reward:.2f}" + (f", paths {plots[k]}" if k < len(plots) else ""))
    if rrd is not None:
        print(f"rerun recording: {rrd}  (view it with: rerun {rrd})")


if __name__ == "__main__":
    run_cli("options-rl enjoy", main, sys.argv[1:])
