"""OptionLibrary: an ordered list of options plus metadata, saved as one safe .npz file.

The file holds the options' arrays and a JSON description (no pickled code): names, step
limits, each policy (an MLP, a Stable-Baselines3 policy rebuilt from its class, spaces and
weights, or a scripted function named by "module:function"), termination and initiation
predicates, the observation and action spaces, the env config the skills were made for and
training figures. The metadata carries its own checksum, each array one too. Loading builds
scripted code only where options_rl.registry lists it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.common_io import load_npz_with_meta, save_npz_with_meta
from options_rl.options.codecs import (
    policy_from_spec,
    policy_to_spec,
    predicate_from_spec,
    predicate_to_spec,
    space_from_spec,
    space_to_spec,
)
from options_rl.options.option import Option
from options_rl.registry import UntrustedCodeError
from options_rl.registry import trusted_modules as trusted_modules_of

FORMAT = "options-rl/option-library"
VERSION = 2
READABLE_VERSIONS = (1, 2)  # version 1: MLP policies only, same layout

__all__ = ["FORMAT", "VERSION", "OptionLibrary", "space_from_spec", "space_to_spec"]


class OptionLibrary(Sequence[Option]):
    """Ordered options plus metadata: observation/action spaces, env config, training figures.

    Args:
        options: the options, in the order a selector's choices index them (unique names).
        observation_space: the space the options' callables read.
        action_space: the space of their primitive actions.
        env_config: the env's settings the options were made for (kept in the file, checked by
            the zoo on load), or None.
        training: figures of how the options were made (fitness, generations), or None.
    """

    def __init__(
        self,
        options: Sequence[Option],
        *,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        env_config: dict[str, Any] | None = None,
        training: dict[str, Any] | None = None,
    ) -> None:
        if len(options) == 0:
            raise ValueError("OptionLibrary needs at least one option")
        names = [o.name for o in options]
        if len(set(names)) != len(names):
            raise ValueError(f"OptionLibrary: option names must be unique, got {names}")
        self.options = list(options)
        self.observation_space = observation_space
        self.action_space = action_space
        self.env_config = dict(env_config or {})
        self.training = dict(training or {})

    def __len__(self) -> int:
        return len(self.options)

    def __getitem__(self, index):
        return self.options[index]

    def __iter__(self) -> Iterator[Option]:
        return iter(self.options)

    @property
    def names(self) -> list[str]:
        """The options' names, in order."""
        return [o.name for o in self.options]

    def with_max_steps(self, max_steps: int) -> OptionLibrary:
        """The same library (spaces, env config, training figures) with every option ending
        after at most `max_steps` primitive steps (`Option.with_max_steps`)."""
        return OptionLibrary(
            [option.with_max_steps(max_steps) for option in self.options],
            observation_space=self.observation_space,
            action_space=self.action_space,
            env_config=self.env_config,
            training=self.training,
        )

    # ------------------------------------------------------------------ save / load
    def save(self, path: str | Path) -> Path:
        """Write the library atomically to `path` (.npz)."""
        arrays: dict[str, np.ndarray] = {}
        described = []
        for i, option in enumerate(self.options):
            policy_spec, policy_arrays = policy_to_spec(option.policy, f"option{i}", option.name)
            arrays.update(policy_arrays)
            described.append(
                {
                    "name": option.name,
                    "max_steps": option.max_steps,
                    "policy": policy_spec,
                    "termination": predicate_to_spec(option.termination, option.name, "termination"),
                    "initiation": predicate_to_spec(option.initiation, option.name, "initiation"),
                }
            )
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "options": described,
            "observation_space": space_to_spec(self.observation_space),
            "action_space": space_to_spec(self.action_space),
            "env_config": self.env_config,
            "training": self.training,
        }
        return save_npz_with_meta(path, meta, arrays)

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        env_config: dict[str, Any] | None = None,
        trusted_modules: Sequence[str] = (),
    ) -> OptionLibrary:
        """Read a library without unpickling; check its format, shapes and checksums, and (if
        given) that it was made for these spaces and `env_config`.

        Args:
            path: the .npz file.
            observation_space: the space the options' policies will observe, checked if given.
            action_space: the space their actions must lie in, checked if given.
            env_config: the env's config the library must have been made for, checked if given.
            trusted_modules: modules (and their submodules) the loader may import to find the
                scripted policies and predicates they register (`@register_scripted`), besides
                the library's own (options_rl.registry.DEFAULT_TRUSTED_MODULES). A file may name
                only registered code; anything else is refused before it is imported or built.

        Raises:
            UntrustedCodeError: the file names code that is not registered.
            ValueError: naming the file and what else is wrong.
        """
        trusted = trusted_modules_of(trusted_modules)
        meta, arrays = load_npz_with_meta(path, "option library")
        try:
            library = cls._from_meta(meta, arrays, trusted)
        except (KeyError, TypeError, IndexError, AttributeError) as err:
            raise ValueError(f"{path}: the library's metadata is malformed ({type(err).__name__}: {err})") from err
        except UntrustedCodeError as err:
            raise UntrustedCodeError(f"{path}: {err}") from None
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from err
        library.check_compatible(
            observation_space=observation_space, action_space=action_space, env_config=env_config, source=str(path)
        )
        return library

    @classmethod
    def _from_meta(cls, meta: dict[str, Any], arrays: dict[str, np.ndarray], trusted: tuple[str, ...]) -> OptionLibrary:
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r} is not {FORMAT!r}")
        if meta.get("version") not in READABLE_VERSIONS:
            raise ValueError(f"version {meta.get('version')!r} is not supported (expected one of {READABLE_VERSIONS})")
        obs_space = space_from_spec(meta["observation_space"])
        act_space = space_from_spec(meta["action_space"])
        obs_dim = int(np.prod(obs_space.shape or (0,)))
        options = []
        if not isinstance(meta["options"], list):
            raise ValueError(f"options {meta['options']!r} is not a list")
        for i, spec in enumerate(meta["options"]):
            name = spec["name"]
            policy = policy_from_spec(spec["policy"], arrays, f"option{i}", name, obs_space, act_space, trusted)
            options.append(
                Option(
                    policy,
                    name=name,
                    max_steps=spec["max_steps"],
                    termination=predicate_from_spec(spec["termination"], name, "termination", obs_dim, trusted),
                    initiation=predicate_from_spec(spec["initiation"], name, "initiation", obs_dim, trusted),
                )
            )
        return cls(
            options,
            observation_space=obs_space,
            action_space=act_space,
            env_config=meta.get("env_config"),
            training=meta.get("training"),
        )

    def check_compatible(
        self,
        *,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        env_config: dict[str, Any] | None = None,
        source: str = "option library",
    ) -> None:
        """Refuse a library made for another env, naming the first mismatch.

        Args:
            observation_space: the space the options' policies will observe, checked if given.
            action_space: the space their actions must lie in, checked if given.
            env_config: the env's own config (for a domain that provides one), checked if given.
            source: what the library is called in the messages (its file, for instance).

        Raises:
            ValueError: the first mismatch, with both values.
        """
        if observation_space is not None and observation_space.shape != self.observation_space.shape:
            raise ValueError(
                f"{source}: made for observations of shape {self.observation_space.shape}, "
                f"the env has {observation_space.shape}"
            )
        if action_space is not None and (
            type(action_space) is not type(self.action_space)
            or action_space.shape != self.action_space.shape
            or getattr(action_space, "n", None) != getattr(self.action_space, "n", None)
        ):
            raise ValueError(f"{source}: made for actions in {self.action_space}, the env has {action_space}")
        if env_config is not None:
            for key in sorted(set(env_config) | set(self.env_config)):
                mine, theirs = self.env_config.get(key), env_config.get(key)
                if mine != theirs:
                    raise ValueError(f"{source}: trained with env_config[{key!r}]={mine!r}, the env has {theirs!r}")
