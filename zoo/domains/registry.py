"""Which env a zoo command runs: a PettingZoo registry id (`MultiRover-v0`) or a
"module:factory" path (`mpe2.simple_spread_v3:parallel_env`), its kwargs, and the domain's
hooks (a native batched core, a sync event, a library check, a scene, skill training) with
generic fallbacks for any env.

Domain hooks live in the domain packages (envs/<domain>/hooks.py) and are found through
`DOMAIN_HOOKS`; an env without hooks runs through VectorParallelEnv with no sync event,
a library checked by its spaces, and time-series logging.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field
from typing import Any

from pettingzoo import ParallelEnv

from options_rl.options import OptionLibrary
from options_rl.validation import UserCodeError
from options_rl.wrappers import ObservationChanged, VectorParallelEnv
from options_rl.wrappers.decision_points import SyncEvent
from options_rl.zoo.runs.hyperparams import parse_yaml_value
from options_rl.zoo.runs.trust import check_env_factory_trusted, extra_trusted

DEFAULT_ENV_ID = "MultiRover-v0"
# env id -> the module of its domain hooks (an env not listed gets GenericHooks)
DOMAIN_HOOKS = {"MultiRover-v0": "options_rl.envs.multi_rover.hooks"}
# env id -> the zoo function that builds its skill library (`options-rl train skills --env ID`)
SKILL_BUILDERS = {"mpe2.simple_spread_v3:parallel_env": "options_rl.zoo.domains.particle_skills:build_skills"}


def parse_env_kwargs(items: list[str]) -> dict[str, Any]:
    """rl-baselines3-zoo's `--env-kwargs key:value ...`, values read as yaml (never eval)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition(":")
        if not sep or not key:
            raise ValueError(f"--env-kwargs {item!r}: expected key:value")
        out[key] = parse_yaml_value(value, f"--env-kwargs {item!r}")
    return out


class GenericHooks:
    """What the zoo uses for an env whose domain provides no hooks."""

    def make_batched(self, spec: EnvSpec, n_envs: int) -> Any:
        return VectorParallelEnv([spec.make_parallel for _ in range(n_envs)])

    def sync_indices(self, spec: EnvSpec) -> list[int] | None:
        return None

    def check_library(self, spec: EnvSpec, library: OptionLibrary, source: str) -> None:
        env = spec.make_parallel()
        agent = env.possible_agents[0]
        library.check_compatible(
            observation_space=env.observation_space(agent), action_space=env.action_space(agent), source=source
        )

    def agent_names(self, spec: EnvSpec) -> list[str]:
        return list(spec.make_parallel().possible_agents)


@dataclass
class EnvSpec:
    """An env id with its kwargs and its domain's hooks."""

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ValueError(f"--env {self.env_id!r}: expected a PettingZoo registry id or a 'module:factory' path")
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"env_kwargs={self.env_kwargs!r}: must be a mapping")
        module = DOMAIN_HOOKS.get(self.env_id)
        self.hooks: Any = importlib.import_module(module).HOOKS if module else GenericHooks()

    @property
    def is_native(self) -> bool:
        return self.env_id in DOMAIN_HOOKS

    def make_parallel(self) -> ParallelEnv:
        """One PettingZoo ParallelEnv with the kwargs; ValueError naming the id if it cannot be made."""
        if ":" in self.env_id:
            check_env_factory_trusted(self.env_id)
            module_name, _, attr = self.env_id.partition(":")
            try:
                factory = getattr(importlib.import_module(module_name), attr)
            except (ImportError, AttributeError) as err:
                raise ValueError(f"--env {self.env_id!r}: cannot import the factory ({err})") from None
            try:
                inspect.signature(factory).bind(**self.env_kwargs)
            except TypeError as err:  # the kwargs do not fit the factory's parameters: the user's input
                raise ValueError(f"--env {self.env_id!r} with env_kwargs {self.env_kwargs}: {err}") from None
            except ValueError:  # a callable without a signature (a builtin): its own call decides
                pass
            try:
                return factory(**self.env_kwargs)
            except Exception as err:  # inside the user's factory: keep its traceback
                raise UserCodeError(f"--env {self.env_id!r}: the factory raised {type(err).__name__}: {err}") from err
        import pettingzoo

        try:
            return pettingzoo.make("parallel", self.env_id, **self.env_kwargs)
        except Exception as err:  # the registry raises several kinds; name the id and the kwargs
            raise ValueError(
                f"--env {self.env_id!r}: not a registered PettingZoo env, nor a 'module:factory' path "
                f"({type(err).__name__}: {err})"
            ) from None

    def make_batched(self, n_envs: int) -> Any:
        return self.hooks.make_batched(self, n_envs)

    def sync_event(self) -> SyncEvent | None:
        """In termination mode, every agent of an env chooses again when these observation entries change."""
        indices = self.hooks.sync_indices(self)
        return None if indices is None else ObservationChanged(indices)

    def check_library(self, library: OptionLibrary, source: str) -> None:
        self.hooks.check_library(self, library, source)

    def load_library(self, path: Any) -> OptionLibrary:
        library = OptionLibrary.load(path, trusted_modules=extra_trusted())
        self.check_library(library, str(path))
        return library

    def agent_names(self) -> list[str]:
        return self.hooks.agent_names(self)

    def file_name(self) -> str:
        """The env id as a run-folder name (module paths lose their ':')."""
        return self.env_id.split(":")[0].split(".")[-1] if ":" in self.env_id else self.env_id
