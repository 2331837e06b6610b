"""Roll out the scripted 4 + 4 split team on the multi-rover domain and draw it.

    options-rl rollout -f logs [--seed 0]

Writes logs/rollout/MultiRover-v0_<n>/: paths.png (thesis Fig. 4 style), frame.png (the
env's rgb_array render at the last step), config.yml, command.txt.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from options_rl.envs.multi_rover import ENV_ID, RoverConfig, parallel_env, scripted
from options_rl.zoo.console import command_summary
from options_rl.zoo.plot import save_paths_plot
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.folders import next_run_dir, write_run_metadata


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="options-rl rollout", description=command_summary(__doc__))
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    config = RoverConfig()
    env = parallel_env(render_mode="rgb_array", **config.to_dict())
    env.reset(seed=args.seed)
    core = env.core
    paths = [core.positions[0].copy()]
    reward = 0.0
    while env.agents:
        targets = scripted.nearest_poi_of_type(
            config, core.positions, scripted.split_schedule_types(config, core.progress)
        )
        actions = scripted.drive_to(config, core.positions, core.headings, targets)[0]
        _, rewards, *_ = env.step({a: actions[i] for i, a in enumerate(env.possible_agents)})
        paths.append(core.positions[0].copy())
        reward = next(iter(rewards.values()))

    run_dir = next_run_dir(args.log_folder, "rollout", ENV_ID)
    write_run_metadata(run_dir, {"env": config.to_dict(), "seed": args.seed, "controller": "scripted 4+4 split"})
    save_paths_plot(config, np.stack(paths), reward, run_dir / "paths.png")
    import matplotlib.pyplot as plt

    frame = env.render()
    assert frame is not None  # render_mode="rgb_array"
    plt.imsave(run_dir / "frame.png", frame)
    print(f"scripted split team, seed {args.seed}: global reward {reward:.2f}")
    print(f"wrote {run_dir / 'paths.png'} and {run_dir / 'frame.png'}")


if __name__ == "__main__":
    run_cli("options-rl rollout", main, sys.argv[1:])
