"""How each kind of option part becomes JSON + arrays in a library file, and back, without
unpickling: MLP policies, Stable-Baselines3 policies (weights + a description of their class,
spaces and architecture), scripted callables named by "module:function" (imported only from trusted modules:
options/trust.py), and predicates (SensorThreshold or a scripted callable)."""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.options.mlp import MLPPolicy
from options_rl.options.option import SB3Policy, SensorThreshold
from options_rl.options.trust import DEFAULT_TRUSTED_MODULES, import_trusted

# Classes an SB3 description may name: SB3's own policies and torch's activation modules.
SB3_CLASS_PREFIXES = ("stable_baselines3.",)
KWARG_CLASS_PREFIXES = ("torch.nn.", "torch.optim.", "stable_baselines3.")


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


# ---------------------------------------------------------------------- "module:function" paths
def callable_path(fn: Any) -> str | None:
    """'module:qualname' of an importable function or class instance's class; None for lambdas,
    closures and objects defined in __main__ (they cannot be found again by name)."""
    module, qualname = getattr(fn, "__module__", None), getattr(fn, "__qualname__", None)
    if module is None or qualname is None or "<" in qualname or module == "__main__":
        return None
    return f"{module}:{qualname}"


def import_path(path: Any, what: str) -> Any:
    """The object that 'module:qualname' names; ValueError naming the path if it is not there.
    Only for paths checked against a prefix allowlist first (_restricted_class)."""
    if not isinstance(path, str) or ":" not in path:
        raise ValueError(f"{what}: {path!r} is not a 'module:function' path")
    module_name, _, qualname = path.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{what}: module {module_name!r} of {path!r} cannot be imported ({err})") from None
    for part in qualname.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{what}: {path!r} names nothing ({module_name!r} has no {qualname!r})")
        obj = getattr(obj, part)
    return obj


def _restricted_class(path: Any, prefixes: tuple[str, ...], what: str) -> type:
    if not isinstance(path, str) or not path.startswith(prefixes):
        raise ValueError(f"{what}: class {path!r} is not from {prefixes}; refusing to import it")
    cls = import_path(path, what)
    if not isinstance(cls, type):
        raise ValueError(f"{what}: {path!r} is not a class")
    return cls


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
    if hasattr(policy, "to_spec"):  # a scripted callable object: {"type": "scripted", "path", "kwargs"}
        return policy.to_spec(), {}
    path = callable_path(policy)
    if path is not None:
        return {"type": "scripted", "path": path}, {}
    raise ValueError(
        f"option {option!r}: its policy {policy!r} cannot be saved: use an MLPPolicy, an SB3 model "
        "(Option.from_sb3) or a module-level function"
    )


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


def scripted_from_spec(spec: dict[str, Any], what: str, trusted: tuple[str, ...] = DEFAULT_TRUSTED_MODULES) -> Callable:
    """A scripted callable: the function that `path` names, or the class it names built with
    `kwargs`; imported only from the `trusted` modules (options/trust.py)."""
    obj = import_trusted(spec.get("path"), what, trusted, TRUST_HINT)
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
            out[key] = _restricted_class(
                value["__class__"], KWARG_CLASS_PREFIXES, f"option {option!r} policy_kwargs[{key!r}]"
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

    cls = _restricted_class(spec.get("policy_class"), SB3_CLASS_PREFIXES, f"option {option!r} policy")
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
    if hasattr(fn, "to_spec"):
        return fn.to_spec()
    path = callable_path(fn)
    if path is not None:
        return {"type": "scripted", "path": path}
    raise ValueError(
        f"option {option!r}: its {label} {fn!r} cannot be saved (use SensorThreshold, a module-level function or None)"
    )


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
