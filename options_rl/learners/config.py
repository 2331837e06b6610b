"""SelectorConfig: every hyperparameter of the option selectors, validated (thesis defaults)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from options_rl.config_utils import dataclass_from_dict
from options_rl.learners.acting.exploration import TEAM_TIMINGS
from options_rl.learners.networks.mixers import MIXERS
from options_rl.validation import bytes_text, check_bool, check_choice, check_int, check_int_list, check_real

TARGETS = ("mc", "smdp", "lambda")
SHARING = ("none", "full", "trunk")
REPLAYS = ("uniform", "prioritized")
LOSSES = ("mse", "huber")
# Upper bounds that catch typos (1e10) before they become allocations or endless loops.
MAX_HIDDEN = 4096
MAX_BUFFER = 10_000_000
MAX_BATCH = 1_000_000
MAX_PARALLEL = 100_000
DEFAULT_PARALLEL_EPISODES = 50
MAX_UPDATES_PER_EPISODE = 1000.0


@dataclass(frozen=True)
class SelectorConfig:
    """Every hyperparameter of the option selectors, validated on construction (a bad value
    raises a ValueError that names the field).

    Defaults follow the thesis: hidden 15, Adam 1e-3, MSE, 100k replay, gamma 1, MC target,
    epsilon 0.2 -> 0.05. Keys beyond the thesis (hysteresis, committed exploration, mixers)
    default to the thesis' behaviour. A decision is one agent's option choice; an episode
    counts once per env copy.

    Attributes:
        hidden_sizes: the hidden layers of each agent's Q-network.
        activation: their activation, "relu" or "tanh".
        learning_rate: Adam's step size.
        learning_rate_final: None: constant; else linear from learning_rate to this over training.
        loss: "mse" or "huber" (delta 1), on each TD or Monte Carlo error.
        buffer_size: decisions kept per agent (the joint buffer's team decisions, with a mixer).
        batch_size: decisions per gradient step.
        gamma: the discount per primitive step (an option of k steps is discounted by gamma^k).
        target: "mc" (the return to the episode's end), "smdp" (r + gamma^k max Q_target; with a
            mixer, the team's reward to its next decision point + gamma^k Q_tot of the target
            networks and target mixer there) or "lambda" (lambda-returns over option
            decisions; independent learners).
        double_q: the online network picks the target's option, the target network values it.
        target_update_interval: gradient steps between target-network copies (smdp, lambda).
        max_grad_norm: the largest L2 norm of a gradient step (SB3's and EPyMARL's 10): each
            independent agent's gradient is clipped on its own, a mixer's (every agent's
            Q-network and the mixer) as one; None: no clipping.
        exploration_initial_eps: epsilon at the start.
        exploration_final_eps: epsilon after exploration_fraction of training.
        exploration_fraction: the share of training over which epsilon decays (linearly).
        n_parallel_episodes: episodes per batch: None takes the env's (a runner's or a batched
            env's n_envs; 50 copies of an env built from a factory); a number must match what
            the env runs.
        updates_per_episode: gradient steps per episode (fractions accumulate across batches).
        learning_starts: episodes before the first update.
        replay: "uniform" or "prioritized" (proportional PER).
        per_alpha: PER's priority exponent.
        per_beta_initial: PER's importance-weight exponent at the start (annealed to 1).
        per_eps: PER's floor added to each priority.
        hysteretic_weight: the weight of errors where Q over-estimates the target (1 = plain).
        hysteretic_weight_final: None: constant; else linear to this over training.
        lenient: forgive (ignore) targets below Q with probability 1 - exp(-k T(s, o)), where
            each state-option's temperature T starts at 1 and decays at every visit.
        leniency_k: that k (higher: forgiving for longer).
        leniency_decay: the factor T is multiplied by at every visit.
        committed_exploration: per-episode probability that an agent explores by holding one
            random option for the episode.
        team_exploration: per-episode probability that a random group of agents holds one
            option together.
        mixer: "none" (independent learners), "vdn" (sum), "qmix" (monotonic mixer of the
            global state) or a name given to `register_mixer`.
        learner: "auto" (independent learners without a mixer, the mixing learner with one) or
            a name given to `register_learner` (algorithms/registry.py).
        mixer_embed: QMIX's mixing-network width.
        parameter_sharing: "none" (per-agent nets, the thesis), "full" (one net plus the agent
            index) or "trunk" (shared hidden layers, per-agent heads).
        committed_exploration_final: None: constant; else linear to this over exploration_fraction.
        team_exploration_final: None: constant; else linear to this over exploration_fraction.
        team_exploration_timing: "window" (a random window of the episode) or "joint_decisions"
            (see ExplorationPlan).
        sub_team_exploration: per point where all of an env's agents decide (after the start),
            the probability that a sub-team (an agent and every agent whose last option was its
            own) holds one random option to the next such point.
        sub_team_exploration_final: None: constant; else linear to this over exploration_fraction.
        above_median_replay: mixers: the share of each batch drawn from the team decisions whose
            return beats the replay's median return (the rest, and every batch while none does,
            uniform).
        td_lambda: target "lambda": the lambda of the lambda-returns (1 = MC).
        bootstrap_truncation: a truncated episode (Gymnasium's time limit) is bootstrapped
            through, as a limit outside the task; False where the time limit is the task (a
            fixed horizon the observation does not show, as mpe2's max_cycles with gamma 1):
            a truncated episode then ends every return, as termination.
    """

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
    max_grad_norm: float | None = 10.0  # per independent agent, per team with a mixer; None: none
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
    learner: str = "auto"  # auto: independent without a mixer, else mixing; or a registered learner
    mixer_embed: int = 32
    # sample efficiency (issue: the coordinated team at >= 0.90 after 5,000 episodes)
    parameter_sharing: str = "none"  # none (per-agent nets, the thesis), full (one net + agent index), trunk
    committed_exploration_final: float | None = None  # None: constant; else linear to this over exploration_fraction
    team_exploration_final: float | None = None  # None: constant; else linear to this over exploration_fraction
    team_exploration_timing: str = "window"  # window (a random window) or joint_decisions (see ExplorationPlan)
    # per point where all of an env's agents decide (after the start): the probability that a sub-team
    # (an agent and every agent whose last option was its own) holds one random option to the next
    sub_team_exploration: float = 0.0
    sub_team_exploration_final: float | None = None  # None: constant; else linear to this over exploration_fraction
    # mixers: the share of each batch drawn from the team decisions whose return beats the replay's
    # median return (a self-imitation of the team's better episodes); the rest, and every batch
    # while no decision beats the median, uniform
    above_median_replay: float = 0.0
    td_lambda: float = 0.8  # target "lambda": lambda-returns over option decisions (1 = MC)
    # Gymnasium's truncation: a time limit outside the task, so every target bootstraps through it.
    # False where the time limit is the task (a fixed horizon the observation does not show, as
    # mpe2's max_cycles with gamma 1): a truncated episode then ends every return, as termination.
    bootstrap_truncation: bool = True

    def __post_init__(self) -> None:
        self._check_choices()
        self._check_sizes()
        self._check_reals()
        self._check_combinations()

    @staticmethod
    def _label(name: str) -> str:
        return f"SelectorConfig.{name}"

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _check_choices(self) -> None:
        self._set("hidden_sizes", check_int_list(self._label("hidden_sizes"), self.hidden_sizes, 1, MAX_HIDDEN))
        for name, choices in (
            ("target", TARGETS),
            ("replay", REPLAYS),
            ("loss", LOSSES),
            ("mixer", ("none", *MIXERS)),
            ("activation", ("relu", "tanh")),
            ("parameter_sharing", SHARING),
            ("team_exploration_timing", TEAM_TIMINGS),
        ):
            check_choice(self._label(name), getattr(self, name), choices)
        if not isinstance(self.learner, str) or not self.learner:
            raise ValueError(
                f"{self._label('learner')}={self.learner!r}: must be 'auto' or a registered learner's name"
            )
        for name in ("double_q", "lenient", "bootstrap_truncation"):
            self._set(name, check_bool(self._label(name), getattr(self, name)))

    def _check_sizes(self) -> None:
        memory = (
            f" ({MAX_BUFFER:,} transitions of 8 agents with 12 features already need "
            f"{bytes_text(MAX_BUFFER * 8 * 12 * 4 * 2)})"
        )
        self._set("buffer_size", check_int(self._label("buffer_size"), self.buffer_size, 1, MAX_BUFFER, memory))
        bounds: tuple[tuple[str, int, int | None], ...] = (
            ("batch_size", 1, MAX_BATCH),
            ("target_update_interval", 1, None),
            ("learning_starts", 0, None),
            ("mixer_embed", 1, MAX_HIDDEN),
        )
        if self.n_parallel_episodes is not None:
            bounds += (("n_parallel_episodes", 1, MAX_PARALLEL),)
        for name, low, high in bounds:
            self._set(name, check_int(self._label(name), getattr(self, name), low, high))

    def _check_reals(self) -> None:
        # (name, low, high, low open); None values are allowed where the field's default is None.
        # A learning rate above 1 diverges Adam on any task: refuse it rather than train NaNs.
        bounds = (
            ("learning_rate", 0.0, 1.0, True),
            ("learning_rate_final", 0.0, 1.0, True),
            ("gamma", 0.0, 1.0, False),
            ("exploration_initial_eps", 0.0, 1.0, False),
            ("exploration_final_eps", 0.0, 1.0, False),
            ("exploration_fraction", 0.0, 1.0, False),
            ("per_beta_initial", 0.0, 1.0, False),
            ("committed_exploration", 0.0, 1.0, False),
            ("team_exploration", 0.0, 1.0, False),
            ("td_lambda", 0.0, 1.0, False),
            ("committed_exploration_final", 0.0, 1.0, False),
            ("team_exploration_final", 0.0, 1.0, False),
            ("sub_team_exploration", 0.0, 1.0, False),
            ("sub_team_exploration_final", 0.0, 1.0, False),
            ("above_median_replay", 0.0, 1.0, False),
            ("updates_per_episode", 0.0, MAX_UPDATES_PER_EPISODE, True),
            ("hysteretic_weight", 0.0, 1.0, True),
            ("hysteretic_weight_final", 0.0, 1.0, True),
            ("leniency_k", 0.0, 1e6, True),
            ("leniency_decay", 0.0, 1.0, True),
            ("per_alpha", 0.0, 10.0, False),
            ("per_eps", 0.0, 1.0, True),
            ("max_grad_norm", 0.0, 1e12, True),
        )
        for name, low, high, low_open in bounds:
            value = getattr(self, name)
            if value is None and (name.endswith("_final") or name == "max_grad_norm"):
                continue
            self._set(name, check_real(self._label(name), value, low, high, low_open=low_open))

    def _check_combinations(self) -> None:
        def fail(name: str, why: str) -> None:
            raise ValueError(f"{self._label(name)}={getattr(self, name)!r}: {why}")

        if self.mixer != "none" and (self.target == "lambda" or self.replay != "uniform"):
            fail(
                "mixer",
                "the mixers train on Monte Carlo team returns or semi-MDP TD targets with uniform "
                "replay (target: mc or smdp, replay: uniform)",
            )
        sub_team = self.sub_team_exploration > 0 or (self.sub_team_exploration_final or 0.0) > 0
        team = self.team_exploration > 0 or (self.team_exploration_final or 0.0) > 0
        if sub_team and team and self.team_exploration_timing == "joint_decisions":
            fail(
                "sub_team_exploration",
                "sub-teams are drawn where all agents decide, and team_exploration_timing: joint_decisions "
                "draws the team exploration's groups there too: time it by windows, or use one of them",
            )
        if self.mixer == "none" and self.above_median_replay > 0:
            fail("above_median_replay", "it draws from a mixer's joint buffer (mixer: vdn or qmix)")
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
            self.sub_team_exploration,
            self.sub_team_exploration_final or 0.0,
        )
        return any(v > 0 for v in values)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelectorConfig:
        """The config of a dict (a run's config.yml, a model file), each value checked; unknown keys are refused by name."""
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON data (hidden_sizes as a list)."""
        out = dataclasses.asdict(self)
        out["hidden_sizes"] = list(self.hidden_sizes)
        return out
