"""Loading a trained selector run folder back: its config, skills, runner and model."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from envs.multi_rover import RoverConfig
from options_rl.learners import OptionSelectors
from options_rl.learners.persistence import checkpoint_model_path, has_checkpoint
from options_rl.options import OptionLibrary
from options_rl.wrappers import BatchedOptionRunner
from zoo.selector_training import SelectorRunHyperparams, load_skills, make_runner


@dataclass
class LoadedRun:
    run_dir: Path
    config: RoverConfig
    library: OptionLibrary
    hyperparams: SelectorRunHyperparams
    seed: int
    metadata: dict[str, Any]

    def runner(self, n_envs: int, env_wrapper=None) -> BatchedOptionRunner:
        hp = self.hyperparams
        runner = make_runner(self.config, self.library, hp.decision_mode, n_envs, hp.decision_period)
        if env_wrapper is not None:
            runner.env = env_wrapper(runner.env)
        return runner

    def model(self, runner: BatchedOptionRunner) -> OptionSelectors:
        path = self.run_dir / "model.zip"
        if not path.exists():
            if not has_checkpoint(self.run_dir):
                raise FileNotFoundError(f"{self.run_dir} holds neither model.zip nor a checkpoint")
            path = checkpoint_model_path(self.run_dir)
        return OptionSelectors.load(path, runner)


def load_run(run_dir: str | Path) -> LoadedRun:
    run_dir = Path(run_dir)
    config_path = run_dir / "config.yml"
    if not config_path.exists():
        raise FileNotFoundError(f"{run_dir} is not a selector run folder (no config.yml)")
    meta = yaml.safe_load(config_path.read_text())
    hp = SelectorRunHyperparams.from_dict(meta["hyperparams"])
    config = RoverConfig.from_dict(hp.env_kwargs)
    library = load_skills(meta["skills"], config)
    return LoadedRun(run_dir, config, library, hp, int(meta["seed"]), meta)
