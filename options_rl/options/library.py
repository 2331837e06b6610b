"""OptionLibrary: an ordered list of options plus metadata, saved as one safe .npz file.

The file holds the MLP weights and a JSON description (no pickled code): the options'
names, step limits, policy layouts and termination/initiation specs, the observation and
action spaces, the env config the skills were trained on and training figures.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.common_io import load_npz_with_meta, save_npz_with_meta
from options_rl.options.mlp import MLPPolicy
from options_rl.options.option import Option, SensorThreshold

FORMAT = "options-rl/option-library"
VERSION = 1


def space_to_spec(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": space.low.tolist(),
            "high": space.high.tolist(),
        }
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise ValueError(f"cannot save a {type(space).__name__} space (Box and Discrete are supported)")


def space_from_spec(spec: dict[str, Any]) -> spaces.Space:
    if spec.get("type") == "Box":
        return spaces.Box(
            low=np.asarray(spec["low"], dtype=spec["dtype"]),
            high=np.asarray(spec["high"], dtype=spec["dtype"]),
            dtype=spec["dtype"],
        )
    if spec.get("type") == "Discrete":
        return spaces.Discrete(spec["n"], start=spec.get("start", 0))
    raise ValueError(f"unknown space spec {spec!r}")


def _predicate_to_spec(fn: Any, option: str, label: str) -> dict[str, Any] | None:
    if fn is None:
        return None
    if hasattr(fn, "to_spec"):
        return fn.to_spec()
    raise ValueError(f"option {option!r}: its {label} {fn!r} cannot be saved (use SensorThreshold or None)")


def _predicate_from_spec(spec: dict[str, Any] | None, option: str, label: str, obs_dim: int):
    if spec is None:
        return None
    if not isinstance(spec, dict):
        raise ValueError(f"option {option!r}: {label} spec {spec!r} is not a mapping")
    if spec.get("type") == "sensor_threshold":
        indices, threshold = spec.get("indices"), spec.get("threshold")
        if (
            not isinstance(indices, list)
            or not indices
            or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < obs_dim for k in indices)
        ):
            raise ValueError(
                f"option {option!r}: {label} indices {indices!r} must be a non-empty list of "
                f"observation indices in [0, {obs_dim})"
            )
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not np.isfinite(threshold):
            raise ValueError(f"option {option!r}: {label} threshold {threshold!r} must be a finite number")
        return SensorThreshold(indices, threshold)
    raise ValueError(f"option {option!r}: unknown {label} spec {spec!r}")


class OptionLibrary(Sequence[Option]):
    """Ordered options plus metadata: observation/action spaces, env config, training figures."""

    def __init__(
        self,
        options: Sequence[Option],
        *,
        observation_space: spaces.Box,
        action_space: spaces.Box,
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
        return [o.name for o in self.options]

    # ------------------------------------------------------------------ save / load
    def save(self, path: str | Path) -> Path:
        """Write the library atomically to `path` (.npz)."""
        arrays: dict[str, np.ndarray] = {}
        described = []
        for i, option in enumerate(self.options):
            policy = option.policy
            if not isinstance(policy, MLPPolicy):
                raise ValueError(
                    f"option {option.name!r}: only MLPPolicy policies can be saved, got {type(policy).__name__}"
                )
            for layer, (w, b) in enumerate(zip(policy.weights, policy.biases)):
                arrays[f"option{i}/w{layer}"] = w
                arrays[f"option{i}/b{layer}"] = b
            described.append(
                {
                    "name": option.name,
                    "max_steps": option.max_steps,
                    "policy": {
                        "type": "mlp",
                        "layer_sizes": policy.layer_sizes,
                        "activation": policy.activation,
                        "output_activation": policy.output_activation,
                        "input_indices": None if policy.input_indices is None else policy.input_indices.tolist(),
                    },
                    "termination": _predicate_to_spec(option.termination, option.name, "termination"),
                    "initiation": _predicate_to_spec(option.initiation, option.name, "initiation"),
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
        cls, path: str | Path, *, observation_space: spaces.Box | None = None, env_config: dict[str, Any] | None = None
    ) -> OptionLibrary:
        """Read a library; checks its format, shapes and checksums, and (if given) that it was
        made for `observation_space` and `env_config`. Raises ValueError naming what is wrong."""
        meta, arrays = load_npz_with_meta(path, "option library")
        try:
            library = cls._from_meta(path, meta, arrays)
        except (KeyError, TypeError, IndexError, AttributeError) as err:
            raise ValueError(f"{path}: the library's metadata is malformed ({type(err).__name__}: {err})") from err
        except ValueError as err:
            if str(path) in str(err):
                raise
            raise ValueError(f"{path}: {err}") from err
        library.check_compatible(observation_space=observation_space, env_config=env_config, source=str(path))
        return library

    @classmethod
    def _from_meta(cls, path: str | Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> OptionLibrary:
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: format {meta.get('format')!r} is not {FORMAT!r}")
        if meta.get("version") != VERSION:
            raise ValueError(f"{path}: version {meta.get('version')!r} is not supported (expected {VERSION})")
        obs_space = space_from_spec(meta["observation_space"])
        act_space = space_from_spec(meta["action_space"])
        if not isinstance(obs_space, spaces.Box) or not isinstance(act_space, spaces.Box):
            raise ValueError(f"{path}: MLP options need Box observation and action spaces")
        obs_shape, act_shape = obs_space.shape, act_space.shape
        options = []
        for i, spec in enumerate(meta["options"]):
            name = spec["name"]
            pol = spec["policy"]
            if pol.get("type") != "mlp":
                raise ValueError(f"{path}: option {name!r} has unknown policy type {pol.get('type')!r}")
            sizes = pol["layer_sizes"]
            weights: list[np.ndarray] = []
            biases: list[np.ndarray] = []
            for layer, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
                for key, shape, out in (
                    (f"option{i}/w{layer}", (a, b), weights),
                    (f"option{i}/b{layer}", (b,), biases),
                ):
                    if key not in arrays:
                        raise ValueError(f"{path}: option {name!r} lacks array {key!r}")
                    if arrays[key].shape != shape:
                        raise ValueError(
                            f"{path}: option {name!r} array {key!r} has shape {arrays[key].shape}, "
                            f"layer sizes {sizes} need {shape}"
                        )
                    out.append(arrays[key])
            indices = pol.get("input_indices")
            if indices is not None and (max(indices) >= obs_shape[0] or min(indices) < 0):
                raise ValueError(
                    f"{path}: option {name!r} reads input indices outside the {obs_shape[0]}-dim observation"
                )
            if sizes[-1] != act_shape[0]:
                raise ValueError(
                    f"{path}: option {name!r} outputs {sizes[-1]} values, the action space has {act_shape[0]}"
                )
            for key in (f"option{i}/w{layer}" for layer in range(len(sizes) - 1)):
                if not np.isfinite(arrays[key]).all():
                    raise ValueError(f"{path}: option {name!r} array {key!r} holds NaN or infinite weights")
            policy = MLPPolicy(
                weights,
                biases,
                activation=pol["activation"],
                output_activation=pol["output_activation"],
                input_indices=indices,
            )
            obs_dim = int(obs_shape[0])
            options.append(
                Option(
                    policy,
                    name=name,
                    max_steps=spec["max_steps"],
                    termination=_predicate_from_spec(spec["termination"], name, "termination", obs_dim),
                    initiation=_predicate_from_spec(spec["initiation"], name, "initiation", obs_dim),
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
        observation_space: spaces.Box | None = None,
        env_config: dict[str, Any] | None = None,
        source: str = "option library",
    ) -> None:
        """ValueError naming the first mismatch with the env the options are to be used in."""
        if observation_space is not None and observation_space.shape != self.observation_space.shape:
            raise ValueError(
                f"{source}: made for observations of shape {self.observation_space.shape}, "
                f"the env has {observation_space.shape}"
            )
        if env_config is not None:
            for key in sorted(set(env_config) | set(self.env_config)):
                mine, theirs = self.env_config.get(key), env_config.get(key)
                if mine != theirs:
                    raise ValueError(f"{source}: trained with env_config[{key!r}]={mine!r}, the env has {theirs!r}")
