"""SelectorConfig: every hyperparameter of the option selectors, validated (thesis defaults)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from options_rl.config_utils import dataclass_from_dict
from options_rl.learners.exploration import TEAM_TIMINGS
from options_rl.validation import bytes_text, check_bool, check_choice, check_int, check_int_list, check_real

TARGETS = ("mc", "smdp", "lambda")
SHARING = ("none", "full", "trunk")
REPLAYS = ("uniform", "prioritized")
LOSSES = ("mse", "huber")
MIXERS = ("none", "vdn", "qmix")
# Upper bounds that catch typos (1e10) before they become allocations or endless loops.
MAX_HIDDEN = 4096
MAX_BUFFER = 10_000_000
MAX_BATCH = 1_000_000
MAX_PARALLEL = 100_000
DEFAULT_PARALLEL_EPISODES = 50
MAX_UPDATES_PER_EPISODE = 1000.0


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
    # episodes per batch: None takes the env's (a runner's or a batched env's n_envs; 50 copies of
    # an env built from a factory); a number must match what the env runs
    n_parallel_episodes: int | None = None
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
    # sample efficiency (issue: the coordinated team at >= 0.90 after 5,000 episodes)
    parameter_sharing: str = "none"  # none (per-agent nets, the thesis), full (one net + agent index), trunk
    committed_exploration_final: float | None = None  # None: constant; else linear to this over exploration_fraction
    team_exploration_final: float | None = None  # None: constant; else linear to this over exploration_fraction
    team_exploration_timing: str = "window"  # window (a random window) or joint_decisions (see ExplorationPlan)
    td_lambda: float = 0.8  # target "lambda": lambda-returns over option decisions (1 = MC)

    def __post_init__(self) -> None:
        def label(name: str) -> str:
            return f"SelectorConfig.{name}"

        def fail(name: str, why: str) -> None:
            raise ValueError(f"{label(name)}={getattr(self, name)!r}: {why}")

        def setv(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        setv("hidden_sizes", check_int_list(label("hidden_sizes"), self.hidden_sizes, 1, MAX_HIDDEN))
        for name, choices in (
            ("target", TARGETS),
            ("replay", REPLAYS),
            ("loss", LOSSES),
            ("mixer", MIXERS),
            ("activation", ("relu", "tanh")),
            ("parameter_sharing", SHARING),
            ("team_exploration_timing", TEAM_TIMINGS),
        ):
            check_choice(label(name), getattr(self, name), choices)
        for name in ("double_q", "lenient"):
            setv(name, check_bool(label(name), getattr(self, name)))
        setv(
            "buffer_size",
            check_int(
                label("buffer_size"),
                self.buffer_size,
                1,
                MAX_BUFFER,
                f" ({MAX_BUFFER:,} transitions of 8 agents with 12 features already need "
                f"{bytes_text(MAX_BUFFER * 8 * 12 * 4 * 2)})",
            ),
        )
        setv("batch_size", check_int(label("batch_size"), self.batch_size, 1, MAX_BATCH))
        setv("target_update_interval", check_int(label("target_update_interval"), self.target_update_interval, 1))
        if self.n_parallel_episodes is not None:
            setv(
                "n_parallel_episodes",
                check_int(label("n_parallel_episodes"), self.n_parallel_episodes, 1, MAX_PARALLEL),
            )
        setv("learning_starts", check_int(label("learning_starts"), self.learning_starts, 0))
        setv("mixer_embed", check_int(label("mixer_embed"), self.mixer_embed, 1, MAX_HIDDEN))
        # A learning rate above 1 diverges Adam on any task: refuse it rather than train NaNs.
        setv("learning_rate", check_real(label("learning_rate"), self.learning_rate, 0.0, 1.0, low_open=True))
        if self.learning_rate_final is not None:
            setv(
                "learning_rate_final",
                check_real(label("learning_rate_final"), self.learning_rate_final, 0.0, 1.0, low_open=True),
            )
        for name in (
            "gamma",
            "exploration_initial_eps",
            "exploration_final_eps",
            "exploration_fraction",
            "per_beta_initial",
            "committed_exploration",
            "team_exploration",
            "td_lambda",
        ):
            setv(name, check_real(label(name), getattr(self, name), 0.0, 1.0))
        for name in ("committed_exploration_final", "team_exploration_final"):
            if getattr(self, name) is not None:
                setv(name, check_real(label(name), getattr(self, name), 0.0, 1.0))
        setv(
            "updates_per_episode",
            check_real(
                label("updates_per_episode"), self.updates_per_episode, 0.0, MAX_UPDATES_PER_EPISODE, low_open=True
            ),
        )
        setv(
            "hysteretic_weight", check_real(label("hysteretic_weight"), self.hysteretic_weight, 0.0, 1.0, low_open=True)
        )
        if self.hysteretic_weight_final is not None:
            setv(
                "hysteretic_weight_final",
                check_real(label("hysteretic_weight_final"), self.hysteretic_weight_final, 0.0, 1.0, low_open=True),
            )
        setv("leniency_k", check_real(label("leniency_k"), self.leniency_k, 0.0, 1e6, low_open=True))
        setv("leniency_decay", check_real(label("leniency_decay"), self.leniency_decay, 0.0, 1.0, low_open=True))
        setv("per_alpha", check_real(label("per_alpha"), self.per_alpha, 0.0, 10.0))
        setv("per_eps", check_real(label("per_eps"), self.per_eps, 0.0, 1.0, low_open=True))
        if self.mixer != "none" and (self.target != "mc" or self.replay != "uniform"):
            fail(
                "mixer",
                "the vdn/qmix mixers train on Monte Carlo team returns with uniform replay "
                "(target: mc, replay: uniform)",
            )
        if self.mixer != "none" and self.lenient:
            fail("lenient", "lenient learning applies to independent learners (mixer: none)")

    @property
    def parallel_episodes(self) -> int:
        """Episodes per batch where an env is built from a factory: n_parallel_episodes, or the
        thesis' 50 where it is None."""
        return DEFAULT_PARALLEL_EPISODES if self.n_parallel_episodes is None else self.n_parallel_episodes

    @property
    def needs_horizon(self) -> bool:
        """Whether committed or team exploration is ever on (their plans span the episode's horizon)."""
        values = (
            self.committed_exploration,
            self.team_exploration,
            self.committed_exploration_final or 0.0,
            self.team_exploration_final or 0.0,
        )
        return any(v > 0 for v in values)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelectorConfig:
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out
