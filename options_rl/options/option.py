"""Option: the options framework's (initiation set I, policy pi, termination beta) triple."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from gymnasium import spaces

from options_rl.options.mlp import MLPPolicy
from options_rl.validation import UserCodeError

# One observation (an array of the env's shape, or an int for a Discrete space) -> an action
# (an array, or an int for a Discrete action space); batched: [M, *obs shape] -> [M, ...].
Policy = Callable[[Any], Any]
Predicate = Callable[[Any], Any]  # one observation -> bool; batched: [M, *obs shape] -> [M] bool


class SensorThreshold:
    """Predicate `max(obs[indices]) >= threshold`, batched over leading dims; serialisable.

    Rover skills end with it: their closest-sensor of the skill's type reaches 1 / obs_radius
    exactly when the rover is inside the radius of a POI of that type.

    Args:
        indices: the observation entries read (a non-empty list).
        threshold: the value the largest of them must reach.
    """

    batched = True

    def __init__(self, indices: Sequence[int], threshold: float) -> None:
        self.indices = np.asarray(indices, dtype=np.int64)
        if self.indices.ndim != 1 or len(self.indices) == 0:
            raise ValueError(f"SensorThreshold: indices={list(indices)!r} must be a non-empty list")
        self.threshold = float(threshold)

    def __call__(self, obs: np.ndarray) -> np.ndarray | bool:
        out = np.asarray(obs)[..., self.indices].max(axis=-1) >= self.threshold
        return bool(out) if out.ndim == 0 else out

    def to_spec(self) -> dict[str, Any]:
        """The JSON spec an OptionLibrary stores for this predicate (no code named)."""
        return {"type": "sensor_threshold", "indices": self.indices.tolist(), "threshold": self.threshold}


class ThresholdTable:
    """The SensorThreshold predicates of K options (equally many indices each) evaluated
    together: for agents each running one of the options, whether its predicate holds. One
    gather over all K predicates instead of K masked gathers (about 3x faster for the rovers'
    6,000 agents); the same values, as the max and the comparison are exact (thresholds are
    compared in the dtype the scalar comparison uses)."""

    def __init__(self, predicates: Sequence[SensorThreshold]) -> None:
        if len({len(p.indices) for p in predicates}) != 1:
            raise ValueError("ThresholdTable: the predicates must read equally many indices")
        self.indices = np.stack([p.indices for p in predicates])  # [K, m]
        self.thresholds = np.array([p.threshold for p in predicates])  # [K]

    @classmethod
    def of(cls, predicates: Sequence[Any]) -> ThresholdTable | None:
        """The table of these predicates, or None unless all are SensorThresholds of one size."""
        if not predicates or not all(isinstance(p, SensorThreshold) for p in predicates):
            return None
        try:
            return cls(predicates)
        except ValueError:  # of different sizes: evaluated option by option
            return None

    def __call__(self, obs: np.ndarray, current: np.ndarray) -> np.ndarray:
        """obs [..., D], current [...] (option indices, -1: none) -> [...] bool (False where none)."""
        obs = np.asarray(obs)
        # As `max >= float` compares: in a floating obs dtype, else in float64.
        dtype = obs.dtype if np.issubdtype(obs.dtype, np.floating) else np.float64
        holds = obs[..., self.indices].max(axis=-1) >= self.thresholds.astype(dtype)  # [..., K]
        picked = np.take_along_axis(holds, np.maximum(current, 0)[..., None], axis=-1)[..., 0]
        return picked & (current >= 0)


class Option:
    """A temporally extended action: the options framework's (initiation set, policy, termination).

    Every callable takes one observation in the env's own shape (a vector [D], an image
    [H, W, C], a grid, or an int for a Discrete space). One marked `batched = True` (as
    MLPPolicy is, or with the `batched` decorator) is instead called once on a batch
    [M, *obs shape] and returns [M, ...]; otherwise `act_batch` loops over the batch.

    Args:
        policy: obs -> primitive action, in the env's action space.
        name: the option's name (unique within a library; reports and traces use it).
        max_steps: the most primitive steps one run of the option takes (an integer >= 1).
        termination: obs -> bool, beta: whether the option ends at this observation (None: only
            `max_steps` ends it). When it is tested is the wrappers' `termination_trigger`.
        initiation: obs -> bool, the initiation set: whether the option may start here (None:
            everywhere). The wrappers report it as `action_mask`.

    Options that read the simulator (`env.unwrapped`) instead of the observation work the same,
    as closures over the env, but cannot be saved in an OptionLibrary (which stores no code).
    """

    def __init__(
        self,
        policy: Policy,
        *,
        name: str,
        max_steps: int = 10,
        termination: Predicate | None = None,
        initiation: Predicate | None = None,
    ) -> None:
        if not callable(policy):
            raise TypeError(f"Option {name!r}: policy must be callable, got {type(policy).__name__}")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"Option {name!r}: max_steps={max_steps!r} must be an integer >= 1")
        for label, fn in (("termination", termination), ("initiation", initiation)):
            if fn is not None and not callable(fn):
                raise TypeError(f"Option {name!r}: {label} must be callable or None")
        self.policy = policy
        self.name = str(name)
        self.max_steps = int(max_steps)
        self.termination = termination
        self.initiation = initiation

    def __repr__(self) -> str:
        return f"Option({self.name!r}, max_steps={self.max_steps})"

    def __deepcopy__(self, memo: dict[int, Any]) -> Option:
        """The option itself: a frozen skill is shared, never copied (Gymnasium deep-copies a
        wrapper's constructor arguments into its spec, and an SB3 policy inside an option
        cannot be deep-copied)."""
        return self

    def with_max_steps(self, max_steps: int) -> Option:
        """The same option (policy, termination and initiation shared) ending after at most `max_steps`."""
        return Option(
            self.policy, name=self.name, max_steps=max_steps, termination=self.termination, initiation=self.initiation
        )

    # ------------------------------------------------------------------ single observation
    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for one observation (in the env's observation shape)."""
        return np.asarray(self.policy(obs))

    def terminates(self, obs: np.ndarray) -> bool:
        """Whether the option ends at this observation (never, without a termination)."""
        return False if self.termination is None else bool(self.termination(obs))

    def can_start(self, obs: np.ndarray) -> bool:
        """Whether the option may start at this observation (always, without an initiation set)."""
        return True if self.initiation is None else bool(self.initiation(obs))

    # ------------------------------------------------------------------ batches [..., *obs shape]
    # `obs_ndim` is the rank of one observation: 1 for vectors [D] (the default), 3 for images
    # [H, W, C], 0 for Discrete observations; the leading axes are the batch.
    def act_batch(self, obs: np.ndarray, obs_ndim: int = 1) -> np.ndarray:
        """Actions for observations [..., *obs shape] -> [..., *action shape], one call where the policy is `batched`.

        Args:
            obs: observations [..., *obs shape].
            obs_ndim: the rank of one observation (1: vectors [D]; 3: images; 0: Discrete).
        """
        return _batched(self.policy, obs, lambda x: np.asarray(self.policy(x)), obs_ndim)

    def terminates_batch(self, obs: np.ndarray, obs_ndim: int = 1) -> np.ndarray:
        """[...] bool: the termination at each of observations [..., *obs shape].

        Args:
            obs: observations [..., *obs shape].
            obs_ndim: the rank of one observation (1: vectors [D]; 3: images; 0: Discrete).
        """
        if self.termination is None:
            return np.zeros(_batch_shape(obs, obs_ndim), dtype=bool)
        termination = self.termination
        return np.asarray(_batched(termination, obs, lambda x: bool(termination(x)), obs_ndim), dtype=bool)

    def can_start_batch(self, obs: np.ndarray, obs_ndim: int = 1) -> np.ndarray:
        """[...] bool: the initiation set at each of observations [..., *obs shape].

        Args:
            obs: observations [..., *obs shape].
            obs_ndim: the rank of one observation (1: vectors [D]; 3: images; 0: Discrete).
        """
        if self.initiation is None:
            return np.ones(_batch_shape(obs, obs_ndim), dtype=bool)
        initiation = self.initiation
        return np.asarray(_batched(initiation, obs, lambda x: bool(initiation(x)), obs_ndim), dtype=bool)

    # ------------------------------------------------------------------ adapters
    @classmethod
    def from_sb3(
        cls,
        model: Any,
        *,
        name: str,
        max_steps: int = 10,
        termination: Predicate | None = None,
        initiation: Predicate | None = None,
    ) -> Option:
        """Wrap a trained Stable-Baselines3 model: its deterministic `predict` is the policy.

        Args:
            model: an SB3 algorithm or policy with `predict(obs, deterministic=True)`.
            name: the option's name.
            max_steps: the most primitive steps it runs.
            termination: obs -> bool, where it ends early (None: only max_steps).
            initiation: obs -> bool, where it may start (None: everywhere).

        Returns:
            The option (saved by OptionLibrary with the policy's weights, never pickled).
        """
        if not hasattr(model, "predict"):
            raise TypeError(f"Option.from_sb3: {type(model).__name__} has no predict()")
        return cls(SB3Policy(model), name=name, max_steps=max_steps, termination=termination, initiation=initiation)


class SB3Policy:
    """Adapter: an SB3 model's deterministic predict as a batched policy.

    torch's CPU matrix products pick their kernels by the number of rows (seen: 1-15 rows and
    11,999 rows give other bits than the same rows inside 12,000), so a row's action would
    depend on the rows beside it. The rows are therefore always predicted in blocks of exactly
    `block_rows` (the last one padded by repeating its final row): every row goes through the
    same product shape, and its action is a function of that row alone.

    Args:
        model: an SB3 algorithm or policy with `predict(obs, deterministic=True)`.
    """

    batched = True
    block_rows = 256

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """obs [*obs shape] or [..., *obs shape] (the model's observation space's shape) ->
        action [*action shape] or [..., *action shape]."""
        space = getattr(self.model, "observation_space", None)
        shape = tuple(space.shape) if isinstance(space, spaces.Space) and space.shape is not None else None
        obs = np.asarray(obs)
        if shape is None:  # a model without a space: vectors [D]
            shape = obs.shape[-1:]
        if not isinstance(space, spaces.Discrete):
            obs = obs.astype(np.float32, copy=False)
        lead = obs.shape[: obs.ndim - len(shape)]
        flat = obs.reshape((-1,) + shape)
        rows, block = len(flat), self.block_rows
        if rows == 0:  # no observation: one block of zeros gives the actions' shape and dtype
            padded = np.zeros((block,) + shape, flat.dtype)
        elif rows % block:
            padded = np.concatenate([flat, np.repeat(flat[-1:], -rows % block, axis=0)])
        else:
            padded = flat
        parts = [self.model.predict(padded[k : k + block], deterministic=True)[0] for k in range(0, len(padded), block)]
        action = np.concatenate([np.asarray(p) for p in parts])[:rows]
        return action.reshape(lead + action.shape[1:]) if lead else action[0]


F = TypeVar("F", bound=Callable[..., Any])


def batched(fn: F) -> F:
    """Mark a scripted policy or predicate as batched: it takes observations [M, D] and returns
    [M, ...] (actions) or [M] bool, so options call it once per step for all agents instead of
    once per agent. Returns fn itself, marked (`fn.batched = True`).

    Example:
        @batched
        def go_right(obs):  # [M, D] -> [M]
            return np.full(len(obs), 2)
    """
    fn.batched = True  # type: ignore[attr-defined]
    return fn


def _batch_shape(obs: np.ndarray, obs_ndim: int) -> tuple[int, ...]:
    """The leading (batch) axes of observations [..., *obs shape] whose one observation has rank obs_ndim."""
    shape = np.shape(obs)
    if len(shape) < obs_ndim:
        raise ValueError(f"observations of shape {shape} have fewer axes than one observation (rank {obs_ndim})")
    return shape[: len(shape) - obs_ndim]


def _batched(fn: Callable, obs: np.ndarray, one: Callable[[np.ndarray], Any], obs_ndim: int = 1) -> np.ndarray:
    obs = np.asarray(obs)
    if getattr(fn, "batched", False):  # the hot path (the rovers' MLPs): one call, nothing else
        try:
            return np.asarray(fn(obs))
        except Exception as err:
            if isinstance(fn, LIBRARY_CALLABLES) or isinstance(err, UserCodeError):  # named already
                raise
            raise UserCodeError(f"scripted {fn!r} raised {type(err).__name__}: {err}") from err
    lead = _batch_shape(obs, obs_ndim)
    try:
        flat = obs.reshape((-1,) + obs.shape[len(lead) :])
        out = np.stack([np.asarray(one(x)) for x in flat])
    except Exception as err:
        if isinstance(fn, LIBRARY_CALLABLES) or isinstance(err, UserCodeError):  # named already
            raise
        raise UserCodeError(f"scripted {fn!r} raised {type(err).__name__}: {err}") from err
    return out.reshape(lead + out.shape[1:])


# The library's own policies and predicates: their errors are the library's, not the user's code.
LIBRARY_CALLABLES: tuple[type, ...] = (MLPPolicy, SB3Policy, SensorThreshold)
