"""SelectorConfig: every hyperparameter of the option selectors, validated (thesis defaults)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from options_rl.config_utils import dataclass_from_dict

TARGETS = ("mc", "smdp")
REPLAYS = ("uniform", "prioritized")
LOSSES = ("mse", "huber")
MIXERS = ("none", "vdn", "qmix")


@dataclass(frozen=True)
class SelectorConfig:
    """Defaults follow the thesis: hidden 15, Adam 1e-3, MSE, 100k replay, gamma 1, MC target,
    epsilon 0.2 -> 0.05. Keys beyond the thesis (hysteresis, committed exploration, mixers)
    default to the thesis' behaviour."""

    hidden_sizes: tuple[int, ...] = (15,)
    activation: str = "relu"
    learning_rate: float = 1e-3
    learning_rate_final: float | None = None  # None: constant; else linear to this value
    loss: str = "mse"
    buffer_size: int = 100_000
    batch_size: int = 64
    gamma: float = 1.0
    target: str = "mc"
    double_q: bool = False
    target_update_interval: int = 100  # gradient steps between target-network copies (smdp)
    exploration_initial_eps: float = 0.2
    exploration_final_eps: float = 0.05
    exploration_fraction: float = 0.5  # share of training over which epsilon decays
    n_parallel_episodes: int = 50
    updates_per_episode: float = 1.0
    learning_starts: int = 100  # episodes before the first update
    replay: str = "uniform"
    per_alpha: float = 0.6
    per_beta_initial: float = 0.4
    per_eps: float = 1e-6
    # cooperative-game variants (issue: coordinated option selection)
    hysteretic_weight: float = 1.0  # weight of errors where Q over-estimates the target (1 = plain)
    hysteretic_weight_final: float | None = None  # None: constant; else linear to this over training
    lenient: bool = False  # forgive targets below Q with a per state-option decaying probability
    leniency_k: float = 2.0
    leniency_decay: float = 0.995
    committed_exploration: float = 0.0  # per-episode probability a rover explores by holding one option
    team_exploration: float = 0.0  # per-episode probability a random group of rovers holds one option together
    mixer: str = "none"  # none (independent), vdn or qmix (team value from the global state)
    mixer_embed: int = 32

    def __post_init__(self) -> None:
        def fail(name: str, why: str) -> None:
            raise ValueError(f"SelectorConfig.{name}={getattr(self, name)!r}: {why}")

        object.__setattr__(self, "hidden_sizes", tuple(self.hidden_sizes))
        if not self.hidden_sizes or any(not isinstance(h, int) or h < 1 for h in self.hidden_sizes):
            fail("hidden_sizes", "must be a non-empty list of positive integers")
        for name, choices in (("target", TARGETS), ("replay", REPLAYS), ("loss", LOSSES), ("mixer", MIXERS),
                              ("activation", ("relu", "tanh"))):
            if getattr(self, name) not in choices:
                fail(name, f"must be one of {choices}")
        for name in ("buffer_size", "batch_size", "target_update_interval", "n_parallel_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                fail(name, "must be an integer >= 1")
        if isinstance(self.learning_starts, bool) or not isinstance(self.learning_starts, int) or self.learning_starts < 0:
            fail("learning_starts", "must be an integer >= 0")
        if not self.learning_rate > 0:
            fail("learning_rate", "must be > 0")
        if self.learning_rate_final is not None and not self.learning_rate_final > 0:
            fail("learning_rate_final", "must be > 0 or null")
        for name in ("gamma", "exploration_initial_eps", "exploration_final_eps", "exploration_fraction",
                     "per_beta_initial", "committed_exploration", "team_exploration"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                fail(name, "must be in [0, 1]")
        if not self.updates_per_episode > 0:
            fail("updates_per_episode", "must be > 0")
        if not 0.0 < self.hysteretic_weight <= 1.0:
            fail("hysteretic_weight", "must be in (0, 1]")
        if self.hysteretic_weight_final is not None and not 0.0 < self.hysteretic_weight_final <= 1.0:
            fail("hysteretic_weight_final", "must be in (0, 1] or null")
        if not self.leniency_k > 0 or not 0.0 < self.leniency_decay <= 1.0:
            fail("leniency_k", "leniency_k must be > 0 and leniency_decay in (0, 1]")
        if self.mixer != "none" and (self.target != "mc" or self.replay != "uniform"):
            fail("mixer", "the vdn/qmix mixers train on Monte Carlo team returns with uniform replay "
                          "(target: mc, replay: uniform)")
        if self.mixer != "none" and self.lenient:
            fail("lenient", "lenient learning applies to independent learners (mixer: none)")
        if not self.per_alpha >= 0:
            fail("per_alpha", "must be >= 0")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SelectorConfig":
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out
