"""How each kind of option part becomes JSON + arrays in a library file, and back, without
unpickling: MLP policies, Stable-Baselines3 policies (weights + a description of their class,
spaces and architecture; the class found in SB3's own algorithm registries, never by attribute
path), scripted callables named by "module:function" (found only in options_rl.registry), and
predicates (SensorThreshold or a scripted callable)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.options.mlp import MLPPolicy
from options_rl.options.option import SB3Policy, SensorThreshold
from options_rl.registry import DEFAULT_TRUSTED_MODULES, SCRIPTED, UntrustedCodeError, is_registered, path_of, resolve


# ---------------------------------------------------------------------- spaces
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
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "start": np.asarray(space.start).tolist()}
    raise ValueError(f"cannot save a {type(space).__name__} space (Box, Discrete and MultiDiscrete are supported)")


def space_from_spec(spec: Any) -> spaces.Space:
    if not isinstance(spec, dict):
        raise ValueError(f"space spec {spec!r} is not a mapping")
    kind = spec.get("type")
    if kind == "Box":
        return spaces.Box(
            low=np.asarray(spec["low"], dtype=spec["dtype"]),
            high=np.asarray(spec["high"], dtype=spec["dtype"]),
            dtype=spec["dtype"],
        )
    if kind == "Discrete":
        return spaces.Discrete(int(spec["n"]), start=int(spec.get("start", 0)))
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(spec["nvec"], start=spec.get("start"))
    raise ValueError(f"unknown space spec {spec!r}")


# ---------------------------------------------------------------------- SB3 classes
def sb3_policy_classes() -> dict[str, type]:
    """'module:qualname' -> class of every policy that SB3's algorithms (and sb3-contrib's, where
    installed) list in their `policy_aliases`: the only policy classes a library may name."""
    import inspect

    import stable_baselines3
    from stable_baselines3.common.base_class import BaseAlgorithm

    packages: list[Any] = [stable_baselines3]
    try:
        import sb3_contrib

        packages.append(sb3_contrib)
    except ImportError:
        pass
    out: dict[str, type] = {}
    for package in packages:
        for name in getattr(package, "__all__", dir(package)):
            algo = getattr(package, name, None)
            if inspect.isclass(algo) and issubclass(algo, BaseAlgorithm):
                for cls in algo.policy_aliases.values():
                    out[f"{cls.__module__}:{cls.__qualname__}"] = cls
    return out


def sb3_kwarg_classes() -> dict[str, type]:
    """'module:qualname' -> class of what an SB3 policy's kwargs may name: torch's parameter-free
    activations and its optimizers, SB3's feature extractors."""
    import torch
    from stable_baselines3.common import torch_layers

    activations = [
        torch.nn.ReLU, torch.nn.Tanh, torch.nn.ELU, torch.nn.LeakyReLU, torch.nn.GELU, torch.nn.SiLU,
        torch.nn.Sigmoid, torch.nn.Softplus, torch.nn.SELU, torch.nn.CELU, torch.nn.Mish, torch.nn.Hardtanh,
        torch.nn.ReLU6, torch.nn.Identity,
    ]  # fmt: skip
    optimizers = [
        obj for obj in vars(torch.optim).values() if isinstance(obj, type) and issubclass(obj, torch.optim.Optimizer)
    ]
    extractors = [torch_layers.FlattenExtractor, torch_layers.NatureCNN, torch_layers.CombinedExtractor]
    return {f"{c.__module__}:{c.__qualname__}": c for c in activations + optimizers + extractors}


def _allowed_class(path: Any, allowed: dict[str, type], what: str) -> type:
    if not isinstance(path, str) or path not in allowed:
        raise UntrustedCodeError(f"{what}: class {path!r} is not one that SB3's registries list; refusing it")
    return allowed[path]


# ---------------------------------------------------------------------- policies
def policy_to_spec(policy: Any, prefix: str, option: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(JSON spec, arrays) of a policy: an MLPPolicy, an SB3 model (through SB3Policy) or a
    scripted function importable by name."""
    if isinstance(policy, MLPPolicy):
        arrays = {}
        for layer, (w, b) in enumerate(zip(policy.weights, policy.biases)):
            arrays[f"{prefix}/w{layer}"], arrays[f"{prefix}/b{layer}"] = w, b
        return {
            "type": "mlp",
            "layer_sizes": policy.layer_sizes,
            "activation": policy.activation,
            "output_activation": policy.output_activation,
            "input_indices": None if policy.input_indices is None else policy.input_indices.tolist(),
        }, arrays
    if isinstance(policy, SB3Policy):
        return _sb3_to_spec(policy, prefix, option)
    return scripted_to_spec(policy, option, "policy"), {}


def policy_from_spec(
    spec: Any,
    arrays: dict[str, np.ndarray],
    prefix: str,
    option: str,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    trusted: tuple[str, ...] = DEFAULT_TRUSTED_MODULES,
) -> Any:
    if not isinstance(spec, dict):
        raise ValueError(f"option {option!r}: policy spec {spec!r} is not a mapping")
    kind = spec.get("type")
    if kind == "mlp":
        return _mlp_from_spec(spec, arrays, prefix, option, observation_space, action_space)
    if kind == "sb3":
        return _sb3_from_spec(spec, arrays, prefix, option)
    if kind == "scripted":
        return scripted_from_spec(spec, f"option {option!r} policy", trusted)
    raise ValueError(f"option {option!r}: unknown policy type {kind!r}")


TRUST_HINT = "pass trusted_modules=[{module!r}] to OptionLibrary.load (the zoo: --trust-module {module})"


def scripted_to_spec(fn: Any, option: str, label: str) -> dict[str, Any]:
    """{"type": "scripted", "path"[, "kwargs"]} of a registered function, or of an object whose
    registered class describes it (`to_spec`); ValueError where a file could not name it again."""
    if hasattr(fn, "to_spec") and not isinstance(fn, type):
        spec = fn.to_spec()
        if spec.get("type") != "scripted" or is_registered(SCRIPTED, type(fn)):
            return spec
        cls = type(fn)
    else:
        cls = fn
        if is_registered(SCRIPTED, fn):
            return {"type": "scripted", "path": path_of(fn)}
    try:
        name = path_of(cls)
    except ValueError:
        name = None
    if name is None:
        raise ValueError(
            f"option {option!r}: its {label} {fn!r} cannot be saved: a library names scripted code by its "
            "module path, so use a module-level function or class (or an MLPPolicy or SB3 model for a policy)"
        )
    raise ValueError(
        f"option {option!r}: its {label} {name!r} is not registered, so no library file could name it: "
        "decorate it with @options_rl.registry.register_scripted"
    )


def scripted_from_spec(spec: dict[str, Any], what: str, trusted: tuple[str, ...] = DEFAULT_TRUSTED_MODULES) -> Callable:
    """A scripted callable: the registered function that `path` names, or the registered class it
    names, built with `kwargs` only after the registry has found it (options_rl.registry)."""
    obj = resolve(SCRIPTED, spec.get("path"), what, trusted, TRUST_HINT)
    kwargs = spec.get("kwargs")
    if kwargs is not None:
        if not isinstance(obj, type) or not isinstance(kwargs, dict):
            raise ValueError(f"{what}: kwargs {kwargs!r} need a class at {spec.get('path')!r}")
        try:
            obj = obj(**kwargs)
        except TypeError as err:
            raise ValueError(f"{what}: {spec.get('path')}(**{kwargs}) fails ({err})") from None
    if not callable(obj):
        raise ValueError(f"{what}: {spec.get('path')!r} is not callable")
    return obj


def _mlp_from_spec(
    spec: dict[str, Any],
    arrays: dict[str, np.ndarray],
    prefix: str,
    option: str,
    observation_space: spaces.Space,
    action_space: spaces.Space,
) -> MLPPolicy:
    sizes = spec["layer_sizes"]
    if not isinstance(sizes, list) or len(sizes) < 2 or not all(isinstance(s, int) and s >= 1 for s in sizes):
        raise ValueError(f"option {option!r}: layer sizes {sizes!r} must be a list of positive integers")
    weights: list[np.ndarray] = []
    biases: list[np.ndarray] = []
    for layer, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        for key, shape, out in ((f"{prefix}/w{layer}", (a, b), weights), (f"{prefix}/b{layer}", (b,), biases)):
            if key not in arrays:
                raise ValueError(f"option {option!r} lacks array {key!r}")
            if arrays[key].shape != shape:
                raise ValueError(
                    f"option {option!r} array {key!r} has shape {arrays[key].shape}, layer sizes {sizes} need {shape}"
                )
            out.append(arrays[key])
    obs_dim = int(np.prod(observation_space.shape or (0,)))
    indices = spec.get("input_indices")
    if indices is not None and (
        not isinstance(indices, list)
        or not indices
        or not all(isinstance(k, int) and 0 <= k < obs_dim for k in indices)
    ):
        raise ValueError(f"option {option!r} reads input indices {indices!r} outside the {obs_dim}-dim observation")
    if isinstance(action_space, spaces.Box) and sizes[-1] != int(np.prod(action_space.shape)):
        raise ValueError(
            f"option {option!r} outputs {sizes[-1]} values, the action space has {int(np.prod(action_space.shape))}"
        )
    return MLPPolicy(
        weights,
        biases,
        activation=spec["activation"],
        output_activation=spec["output_activation"],
        input_indices=indices,
    )


def _kwargs_to_json(kwargs: dict[str, Any], option: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if isinstance(value, type):
            out[key] = {"__class__": f"{value.__module__}:{value.__qualname__}"}
        elif value is None or isinstance(value, (bool, int, float, str, list, dict)):
            out[key] = value
        else:
            raise ValueError(f"option {option!r}: SB3 policy_kwargs[{key!r}]={value!r} cannot be saved as JSON")
    return out


def _kwargs_from_json(kwargs: dict[str, Any], option: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if isinstance(value, dict) and set(value) == {"__class__"}:
            out[key] = _allowed_class(
                value["__class__"], sb3_kwarg_classes(), f"option {option!r} policy_kwargs[{key!r}]"
            )
        else:
            out[key] = value
    return out


def _sb3_to_spec(policy: SB3Policy, prefix: str, option: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    from stable_baselines3.common.policies import BasePolicy

    model = policy.model
    net = model.policy if hasattr(model, "policy") else model
    if not isinstance(net, BasePolicy):
        raise ValueError(f"option {option!r}: {type(model).__name__} is neither an SB3 algorithm nor an SB3 policy")
    cls = type(net)
    kwargs = {
        k: v
        for k, v in net._get_constructor_parameters().items()
        if k not in ("observation_space", "action_space", "lr_schedule")
    }
    arrays = {f"{prefix}/sb3/{k}": v.detach().cpu().numpy() for k, v in net.state_dict().items()}
    spec = {
        "type": "sb3",
        "policy_class": f"{cls.__module__}:{cls.__qualname__}",
        "observation_space": space_to_spec(net.observation_space),
        "action_space": space_to_spec(net.action_space),
        "policy_kwargs": _kwargs_to_json(kwargs, option),
        "parameters": sorted(net.state_dict()),
    }
    return spec, arrays


def _sb3_from_spec(spec: dict[str, Any], arrays: dict[str, np.ndarray], prefix: str, option: str) -> SB3Policy:
    import torch

    cls = _allowed_class(spec.get("policy_class"), sb3_policy_classes(), f"option {option!r} policy")
    kwargs = _kwargs_from_json(dict(spec.get("policy_kwargs", {})), option)
    try:
        net = cls(
            space_from_spec(spec["observation_space"]),
            space_from_spec(spec["action_space"]),
            lr_schedule=lambda _: 0.0,
            **kwargs,
        )
    except TypeError as err:
        raise ValueError(f"option {option!r}: {spec.get('policy_class')} cannot be rebuilt ({err})") from None
    wanted = set(net.state_dict())
    stored = {k[len(prefix) + 5 :] for k in arrays if k.startswith(f"{prefix}/sb3/")}
    if wanted != stored:
        raise ValueError(
            f"option {option!r}: the SB3 policy's parameters {sorted(wanted ^ stored)[:5]} are missing or unexpected"
        )
    state = {k: torch.as_tensor(arrays[f"{prefix}/sb3/{k}"]) for k in wanted}
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise ValueError(f"option {option!r}: non-finite SB3 weights in {bad[:3]}")
    net.load_state_dict(state)
    net.set_training_mode(False)
    return SB3Policy(net)


# ---------------------------------------------------------------------- predicates
def predicate_to_spec(fn: Callable | None, option: str, label: str) -> dict[str, Any] | None:
    if fn is None:
        return None
    return scripted_to_spec(fn, option, label)


def predicate_from_spec(
    spec: Any, option: str, label: str, obs_dim: int, trusted: tuple[str, ...] = DEFAULT_TRUSTED_MODULES
) -> Callable | None:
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
        if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not math.isfinite(threshold):
            raise ValueError(f"option {option!r}: {label} threshold {threshold!r} must be a finite number")
        return SensorThreshold(indices, threshold)
    if spec.get("type") == "scripted":
        return scripted_from_spec(spec, f"option {option!r} {label}", trusted)
    raise ValueError(f"option {option!r}: unknown {label} spec {spec!r}")
