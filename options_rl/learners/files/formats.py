"""The selector files' JSON records as dataclasses: what an OptionSelectors produces for its
files and consumes from them, each read back with every key checked.

- `ModelHeader`: the `data` entry every model zip and checkpoint starts with.
- `TrainingState`: the counters, rewards and RNG state a checkpoint adds (what resuming needs
  beyond the networks, the optimiser and the buffers).

The JSON layout is the one earlier files have, so they still load.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

from options_rl.learners.config import SelectorConfig


class HeaderSource(Protocol):
    """What a model header is read from (an OptionSelectors)."""

    @property
    def config(self) -> SelectorConfig: ...

    @property
    def n_agents(self) -> int: ...

    @property
    def n_options(self) -> int: ...

    @property
    def obs_dim(self) -> int: ...

    @property
    def option_names(self) -> list[str]: ...

    @property
    def agent_names(self) -> list[str] | None: ...

    @property
    def state_dim(self) -> int | None: ...

    @property
    def seed(self) -> int: ...

    @property
    def episodes_done(self) -> int: ...


MODEL_FORMAT = "options-rl/option-selectors"
MODEL_VERSION = 1


def _field(data: dict[str, Any], key: str, kinds: type | tuple[type, ...], source: str) -> Any:
    if key not in data:
        raise ValueError(f"{source}: the record has no {key!r}")
    value = data[key]
    allowed = kinds if isinstance(kinds, tuple) else (kinds,)
    if not isinstance(value, allowed) or (isinstance(value, bool) and bool not in allowed):
        raise ValueError(f"{source}: {key}={value!r} is not of type {kinds}")
    return value


@dataclass(frozen=True)
class ModelHeader:
    """What a selector file was made by and for.

    Attributes:
        config: the SelectorConfig it was trained with.
        n_agents: N, agents (one Q-network each, or one shared).
        n_options: K, options per agent.
        obs_dim: D, observation features per agent.
        option_names: the K options' names, in order (loading checks them against the env's).
        agent_names: the env's agent names (None in files from before they were kept).
        state_dim: the global state's features (QMIX's mixer), None where no state is used.
        seed: the training seed.
        episodes_done: episodes trained when the file was written.
    """

    config: SelectorConfig
    n_agents: int
    n_options: int
    obs_dim: int
    option_names: list[str]
    agent_names: list[str] | None
    state_dim: int | None
    seed: int
    episodes_done: int

    @classmethod
    def of(cls, model: HeaderSource) -> ModelHeader:
        """The header of `model` as it is now."""
        return cls(
            config=model.config,
            n_agents=int(model.n_agents),
            n_options=int(model.n_options),
            obs_dim=int(model.obs_dim),
            option_names=list(model.option_names),
            agent_names=None if model.agent_names is None else list(model.agent_names),
            state_dim=None if model.state_dim is None else int(model.state_dim),
            seed=int(model.seed),
            episodes_done=int(model.episodes_done),
        )

    def to_json(self) -> dict[str, Any]:
        """The JSON `data` entry (format and version first)."""
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "config": self.config.to_dict(),
            "n_agents": self.n_agents,
            "n_options": self.n_options,
            "obs_dim": self.obs_dim,
            "option_names": self.option_names,
            "agent_names": self.agent_names,
            "state_dim": self.state_dim,
            "seed": self.seed,
            "episodes_done": self.episodes_done,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], source: str) -> ModelHeader:
        """The header of a file's `data` entry (format and version already checked).

        Args:
            data: the JSON object.
            source: the file, for the messages.

        Raises:
            ValueError: a key missing or of the wrong type, or a config that does not check.
        """
        names = _field(data, "option_names", list, source)
        agents = data.get("agent_names")
        if agents is not None and not isinstance(agents, list):
            raise ValueError(f"{source}: agent_names={agents!r} is not a list")
        state_dim = data.get("state_dim")
        if state_dim is not None and (isinstance(state_dim, bool) or not isinstance(state_dim, int)):
            raise ValueError(f"{source}: state_dim={state_dim!r} is not an integer")
        return cls(
            config=SelectorConfig.from_dict(_field(data, "config", dict, source)),
            n_agents=_field(data, "n_agents", int, source),
            n_options=_field(data, "n_options", int, source),
            obs_dim=_field(data, "obs_dim", int, source),
            option_names=[str(n) for n in names],
            agent_names=None if agents is None else [str(a) for a in agents],
            state_dim=state_dim,
            seed=_field(data, "seed", int, source),
            episodes_done=_field(data, "episodes_done", int, source),
        )


@dataclass(frozen=True)
class TrainingState:
    """Where training stands, beyond the networks, optimiser and buffers.

    Attributes:
        batches_done: batches of episodes collected (each batch's start seed follows from it).
        updates_done: gradient steps taken.
        total_episodes: where the current `learn` ends.
        last_loss: the last gradient step's loss (NaN before learning starts).
        episode_rewards: every training episode's team return so far.
        rng_state: the model's numpy generator state (exploration, replay sampling).
        env_steps: primitive env steps of the training episodes so far, over every env copy
            (0 in checkpoints written before they were counted).
    """

    batches_done: int
    updates_done: int
    total_episodes: int
    last_loss: float
    episode_rewards: list[float]
    rng_state: dict[str, Any]
    env_steps: int = 0

    def to_json(self) -> dict[str, Any]:
        """The checkpoint's JSON fields for this state."""
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any], source: str) -> TrainingState:
        """The state in a checkpoint's `data` entry; ValueError naming a missing or bad key."""
        loss = _field(data, "last_loss", (int, float), source)
        return cls(
            batches_done=_field(data, "batches_done", int, source),
            updates_done=_field(data, "updates_done", int, source),
            total_episodes=_field(data, "total_episodes", int, source),
            last_loss=float(loss),
            episode_rewards=[float(r) for r in _field(data, "episode_rewards", list, source)],
            rng_state=_field(data, "rng_state", dict, source),
            env_steps=_field(data, "env_steps", int, source) if "env_steps" in data else 0,
        )
