"""Loading a trained selector run folder back: its env, config, skills, runner and model."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from options_rl.learners import OptionSelectors
from options_rl.learners.files.persistence import checkpoint_model_path, has_checkpoint
from options_rl.options import OptionLibrary
from options_rl.wrappers import BatchedOptionRunner
from options_rl.zoo.domains.registry import DEFAULT_ENV_ID, EnvSpec
from options_rl.zoo.runs.digests import DIGESTS_KEY, check_input_digests, input_digests
from options_rl.zoo.training.selector_settings import SelectorRunHyperparams, make_runner, run_library


@dataclass
class LoadedRun:
    run_dir: Path
    spec: EnvSpec
    library: OptionLibrary
    hyperparams: SelectorRunHyperparams
    seed: int
    metadata: dict[str, Any]

    @property
    def is_rover(self) -> bool:
        return self.spec.env_id == DEFAULT_ENV_ID

    def labels(self, runner: BatchedOptionRunner) -> tuple[list[str], list[str]]:
        """(agent names, option names) as a runner of this run sees them: the env's agents and
        the library's options, or for a run whose agents choose as one team (team_choice) one
        agent, "team", and the joint options."""
        options = [o.name for o in runner.options]
        agents = self.spec.agent_names()
        return (["team"] if runner.n_agents == 1 and len(agents) > 1 else agents), options

    @property
    def config(self) -> Any:
        """The rover domain's RoverConfig (only for rover runs)."""
        if not self.is_rover:
            raise ValueError(f"{self.run_dir} is a run on {self.spec.env_id!r}, not on the rover domain")
        return self.spec.hooks.config(self.spec)

    def runner(self, n_envs: int, env_wrapper=None) -> BatchedOptionRunner:
        hp = self.hyperparams
        runner = make_runner(
            self.spec,
            self.library,
            hp.decision_mode,
            n_envs,
            hp.decision_period,
            hp.selector.gamma,
            horizon=hp.horizon,
            break_stalls=hp.break_stalls,
            team_choice=hp.team_choice,
        )
        if env_wrapper is not None:
            runner.env = env_wrapper(runner.env)
        return runner

    def model(self, runner: BatchedOptionRunner) -> OptionSelectors:
        """The team the run delivers: model.zip, or for a run stopped before its end the
        checkpoint's networks (with keep_best its kept ones, the team its tests measured)."""
        path = self.run_dir / "model.zip"
        if path.exists():
            return OptionSelectors.load(path, runner)
        if not has_checkpoint(self.run_dir):
            raise FileNotFoundError(f"{self.run_dir} holds neither model.zip nor a checkpoint")
        return OptionSelectors.load(
            checkpoint_model_path(self.run_dir), runner, kept_networks=self.hyperparams.keep_best
        )


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """A selector run folder's config.yml; errors name the folder or the file."""
    config_path = Path(run_dir) / "config.yml"
    if not config_path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a selector run folder (no config.yml)")
    try:
        meta = yaml.safe_load(config_path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{config_path}: not valid yaml ({err})") from None
    if not isinstance(meta, dict) or not {"hyperparams", "skills", "seed"} <= set(meta):
        raise ValueError(f"{config_path}: expected the keys hyperparams, skills and seed")
    return meta


def load_run(run_dir: str | Path) -> LoadedRun:
    run_dir = Path(run_dir)
    meta = read_run_config(run_dir)
    hp = SelectorRunHyperparams.from_dict(meta["hyperparams"])
    env_id = meta.get("env_id", DEFAULT_ENV_ID)
    spec = EnvSpec(env_id, hp.env_kwargs)
    library = run_library(spec, meta["skills"], hp)
    check_input_digests(meta.get(DIGESTS_KEY), input_digests(meta["skills"], env_id), str(run_dir / "config.yml"))
    return LoadedRun(run_dir, spec, library, hp, int(meta["seed"]), meta)
