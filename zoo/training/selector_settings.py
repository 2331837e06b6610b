"""A selector run's settings (the zoo's keys around SelectorConfig), the seed streams of its
starts, and the runners it trains and is tested on."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from options_rl.config_utils import dataclass_from_dict
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.options import OptionLibrary
from options_rl.validation import check_bool, check_choice, check_int, check_real
from options_rl.wrappers import BatchedOptionRunner
from options_rl.wrappers.decision_points import DECISION_MODES
from options_rl.wrappers.stalls import stall_memory
from options_rl.wrappers.team import (
    JOINT_OPTIONS_AUTO_LIMIT,
    TeamBatchedEnv,
    TeamSyncEvent,
    count_joint_options,
    joint_options,
)
from options_rl.zoo.domains.registry import EnvSpec

EVALUATION_SEED_BASE = 10_000  # validation starts of seed s: the seed stream 10_000 + s
# Test starts: one fixed seed, the same for every method and training seed, so that runs are
# compared on the same held-out start states; validation (10_000 + s, s < MAX_SEED) and the
# training batches (SeedSequence([s, batch]) hashes) never use it.
TEST_STARTS_SEED = 987_654_321
MAX_SEED = 1_000_000
# Validation episodes run as one batch of envs (tests run in chunks of 1,000): a bound on their memory.
MAX_EVAL_EPISODES = 20_000
MAX_EPISODES = 100_000_000
MAX_JOINT_OPTIONS = 4096  # team_choice=true: a Q-network output per joint option


@dataclass(frozen=True)
class SelectorRunHyperparams:
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_episodes: int = 15000
    decision_mode: str = "fixed"
    decision_period: int | None = None  # fixed mode: steps between decisions (None: the options' max_steps)
    # termination mode: the most primitive steps an option runs before its agent chooses again
    # (None: each option's own max_steps, as its library holds it)
    option_max_steps: int | None = None
    eval_every: int = 500
    n_eval_episodes: int = 200
    n_test_episodes: int = 1000  # test episodes on the held-out TEST_STARTS_SEED starts
    test_every: int = 1000  # episodes between tests (for sample-efficiency curves); the last one is the final test
    checkpoint_every: int = 2500
    # tests and model.zip use the Q-networks of the best validation so far (SB3's EvalCallback
    # best model; the validation starts are not the test's), not the latest ones
    keep_best: bool = False
    horizon: int | None = None  # primitive steps per episode, where the env does not say (max_cycles)
    solved_at: float | None = None  # a run solves the task at this test return (report; rovers: 0.9)
    env_workers: int = 1  # subprocesses stepping a PettingZoo env's copies (AsyncVectorParallelEnv); same results
    # the stall convention (wrappers/stalls.py): where an env's agents observe exactly what they
    # did at its last decision point, its first deciding agent may not choose its last option;
    # "episode": the same at any earlier decision point of the episode
    break_stalls: bool | str = False
    # one selector choosing every agent's option jointly (wrappers/team.py): true, false, or
    # "auto": jointly where the agents have at most JOINT_OPTIONS_AUTO_LIMIT combinations
    team_choice: bool | str = False
    selector: SelectorConfig = SelectorConfig()

    def __post_init__(self) -> None:
        def label(name: str) -> str:
            return f"selector hyperparameter {name}"

        object.__setattr__(self, "keep_best", check_bool(label("keep_best"), self.keep_best))
        try:
            stall_memory(self.break_stalls)
        except ValueError as err:
            raise ValueError(f"{label('break_stalls')}: {err}") from None
        if self.team_choice not in (False, True, "auto"):
            raise ValueError(f"{label('team_choice')}={self.team_choice!r}: must be true, false or 'auto'")
        object.__setattr__(self, "env_workers", check_int(label("env_workers"), self.env_workers, 1, 1024))
        for name in ("decision_period", "horizon", "option_max_steps"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_int(label(name), getattr(self, name), 1, MAX_EPISODES))
        check_choice(label("decision_mode"), self.decision_mode, DECISION_MODES)
        if self.option_max_steps is not None and self.decision_mode != "termination":
            raise ValueError(
                f"{label('option_max_steps')}={self.option_max_steps}: for decision_mode 'termination' "
                f"(decision_mode {self.decision_mode!r} chooses every decision_period steps)"
            )
        for name in (
            "n_episodes",
            "eval_every",
            "n_eval_episodes",
            "checkpoint_every",
            "n_test_episodes",
            "test_every",
        ):
            object.__setattr__(self, name, check_int(label(name), getattr(self, name), 1, MAX_EPISODES))
        check_int(
            label("n_eval_episodes"),
            self.n_eval_episodes,
            1,
            MAX_EVAL_EPISODES,
            " (the validation episodes run as one batch of envs, whose memory grows with it)",
        )
        if self.solved_at is not None:
            object.__setattr__(self, "solved_at", check_real(label("solved_at"), self.solved_at))
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"{label('env_kwargs')}={self.env_kwargs!r}: must be a mapping of the env's kwargs")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelectorRunHyperparams:
        if not isinstance(data, dict):
            raise ValueError(f"selector hyperparameters: expected a mapping, got {type(data).__name__}")
        data = dict(data)
        data["selector"] = SelectorConfig.from_dict(data.get("selector", {}))
        return dataclass_from_dict(cls, data, "selector hyperparameters")

    def to_dict(self) -> dict[str, Any]:
        return {
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "selector"},
            "selector": self.selector.to_dict(),
        }


def run_library(spec: EnvSpec, source: Any, hp: SelectorRunHyperparams) -> OptionLibrary:
    """The library a run chooses from: `spec.load_library(source)`, its options ending after
    hp.option_max_steps where that is set."""
    library = spec.load_library(source)
    return library if hp.option_max_steps is None else library.with_max_steps(hp.option_max_steps)


def make_runner(
    spec: EnvSpec,
    library: OptionLibrary,
    decision_mode: str,
    n_envs: int,
    period: int | None = None,
    gamma: float = 1.0,
    horizon: int | None = None,
    env_workers: int = 1,
    break_stalls: bool | str = False,
    team_choice: bool | str = False,
) -> BatchedOptionRunner:
    """The env's batched form running the library's options (its copies stepped by `env_workers`
    subprocesses where more than 1); in termination mode the domain's sync event (for the
    rovers: the sequence advanced) makes every agent of an env choose again. With team_choice
    (true, or "auto" where the agents have at most JOINT_OPTIONS_AUTO_LIMIT combinations) the
    agents are one team choosing among the joint options (wrappers/team.py)."""
    env: Any = spec.make_batched(n_envs, env_workers)
    options: list[Any] = list(library)
    sync_event: Any = spec.sync_event()
    if chooses_jointly(team_choice, options, env):
        agents = env
        env = TeamBatchedEnv(agents)
        options = joint_options(options, agents)
        sync_event = None if sync_event is None else TeamSyncEvent(sync_event, env)
    return BatchedOptionRunner(
        env,
        options,
        decision_mode=decision_mode,
        period=period,
        gamma=gamma,
        sync_event=sync_event,
        horizon=horizon,
        break_stalls=break_stalls,
    )


def chooses_jointly(team_choice: bool | str, options: list[Any], env: Any) -> bool:
    """Whether a run's agents choose as one team: team_choice true, or "auto" with at most
    JOINT_OPTIONS_AUTO_LIMIT joint options (a single agent never does)."""
    if team_choice is False or int(env.n_agents) < 2:
        return False
    count = count_joint_options(options, env)
    if team_choice == "auto":
        return count <= JOINT_OPTIONS_AUTO_LIMIT
    if count > MAX_JOINT_OPTIONS:
        raise ValueError(
            f"team_choice=true: {count} joint options ({env.n_agents} agents), more than {MAX_JOINT_OPTIONS}: "
            "choose per agent (team_choice false or 'auto')"
        )
    return True


def run_runner(spec: EnvSpec, library: OptionLibrary, hp: SelectorRunHyperparams, n_envs: int) -> BatchedOptionRunner:
    """make_runner with a run's settings (decision mode and period, gamma, horizon, env workers,
    the stall convention), for n_envs copies."""
    return make_runner(
        spec,
        library,
        hp.decision_mode,
        n_envs,
        hp.decision_period,
        hp.selector.gamma,
        hp.horizon,
        hp.env_workers,
        hp.break_stalls,
        hp.team_choice,
    )


def changed_settings(saved: dict[str, Any], wanted: dict[str, Any], prefix: str = "") -> list[str]:
    """'key: saved -> wanted' for every leaf where two nested mappings differ."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += changed_settings(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out


def make_test_runners(
    spec: EnvSpec, library: OptionLibrary, hp: SelectorRunHyperparams, chunk: int = 1000
) -> list[BatchedOptionRunner]:
    """Runners for the hp.n_test_episodes test episodes, in batches of `chunk` envs."""
    sizes = [min(chunk, hp.n_test_episodes - lo) for lo in range(0, hp.n_test_episodes, chunk)]
    return [run_runner(spec, library, hp, n) for n in sizes]


def test_returns(model: OptionSelectors, runners: list[BatchedOptionRunner]) -> np.ndarray:
    """Greedy team returns [sum of the runners' envs] on the test starts: batch c from seed
    TEST_STARTS_SEED + c."""
    return np.concatenate([model.evaluate(runner, seed=TEST_STARTS_SEED + c) for c, runner in enumerate(runners)])
