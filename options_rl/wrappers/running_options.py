"""RunningOptions: which option each of B envs x N agents runs, since when, and what it earned.

The option side of the semi-MDP for BatchedOptionRunner: starting the chosen options (checking
the choices and the options' initiation sets), accruing each option's discounted return and
duration, deciding when an option ends (its termination, its `max_steps`, a sync event, or
every `period` steps in the fixed mode) and the primitive actions of the running options. The
runner owns the env and the episodes; definitions of the modes: decision_points.py.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.options import Option
from options_rl.options.mlp import MLPPolicy
from options_rl.options.option import SensorThreshold, ThresholdTable
from options_rl.wrappers.decision_points import DECISION_MODES, TERMINATION_TRIGGERS, SyncEvent
from options_rl.wrappers.env_checks import check_actions_in_space
from options_rl.wrappers.protocol import primitive_action_template

__all__ = ["RunningOptions", "start_mask", "any_initiation_set"]


def any_initiation_set(options: Sequence[Option]) -> bool:
    """Whether any option has an initiation set (else every option may always start)."""
    return any(o.initiation is not None for o in options)


def start_mask(options: Sequence[Option], obs: np.ndarray, obs_ndim: int = 1) -> np.ndarray:
    """[B, N, K] bool: which of the K options may start at each agent's observation obs
    [B, N, *obs shape] (one observation of rank obs_ndim)."""
    return np.stack([o.can_start_batch(obs, obs_ndim) for o in options], axis=-1)


def check_options_fit_observations(options: Sequence[Option], obs_ndim: int) -> None:
    """The library's vector-only parts (MLP policies, sensor thresholds) refused, by name, on
    observations that are not vectors (obs_ndim != 1)."""
    if obs_ndim == 1:
        return
    for option in options:
        for label, part in (
            ("policy", option.policy),
            ("termination", option.termination),
            ("initiation", option.initiation),
        ):
            if isinstance(part, (MLPPolicy, SensorThreshold)):
                raise ValueError(
                    f"option {option.name!r}: its {label} ({type(part).__name__}) reads vector observations [D], "
                    f"but one observation here has rank {obs_ndim}: flatten them "
                    "(gymnasium.wrappers.FlattenObservation) or give the option callables of the env's shape"
                )


class RunningOptions:
    """The options of B x N agents.

    Attributes:
        current: [B, N] the option each agent runs (-1: none).
        elapsed: [B, N] primitive steps since it started.
        option_return: [B, N] its discounted return so far, sum_j gamma^j r_j.
        discount: [B, N] gamma^elapsed.
        fired: [B, N] each running option's termination predicate at the last step.
    """

    def __init__(
        self,
        options: Sequence[Option],
        shape: tuple[int, int],
        *,
        gamma: float,
        decision_mode: str,
        period: int | None,
        termination_trigger: str,
        sync_event: SyncEvent | None,
        obs_ndim: int = 1,
    ) -> None:
        """shape: (B, N); period None: the shortest option's max_steps; obs_ndim: the rank of
        one agent's observation (1: vectors [D]; 3: images [H, W, C]; 0: Discrete)."""
        if len(options) == 0:
            raise ValueError("BatchedOptionRunner needs at least one option")
        if decision_mode not in DECISION_MODES:
            raise ValueError(f"decision_mode={decision_mode!r}: must be one of {DECISION_MODES}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma={gamma!r}: must be in [0, 1]")
        if termination_trigger not in TERMINATION_TRIGGERS:
            raise ValueError(f"termination_trigger={termination_trigger!r}: must be 'enter' or 'level'")
        self.options = list(options)
        check_options_fit_observations(self.options, obs_ndim)
        self.obs_ndim = int(obs_ndim)
        self.gamma, self.decision_mode, self.termination_trigger = float(gamma), decision_mode, termination_trigger
        self.sync_event = sync_event
        self.max_steps = np.array([o.max_steps for o in self.options], dtype=np.int64)
        self._threshold_table = ThresholdTable.of([o.termination for o in self.options]) if obs_ndim == 1 else None
        if period is None:
            period = int(self.max_steps.min())
        if isinstance(period, bool) or not isinstance(period, (int, np.integer)) or period < 1:
            raise ValueError(f"period={period!r}: must be an integer >= 1")
        self.period = int(period)
        self.current = np.full(shape, -1, dtype=np.int64)
        self.elapsed = np.zeros(shape, dtype=np.int64)
        self.option_return = np.zeros(shape)
        self.discount = np.ones(shape)
        self.fired = np.zeros(shape, dtype=bool)

    @property
    def n_options(self) -> int:
        """K, the number of options every agent chooses from."""
        return len(self.options)

    @property
    def has_initiation_sets(self) -> bool:
        """Whether any option has an initiation set (else every option may always start)."""
        return any_initiation_set(self.options)

    def action_mask(self, obs: np.ndarray) -> np.ndarray:
        """[B, N, K] bool: which options may start at each agent's observation obs [B, N, *obs shape]."""
        return start_mask(self.options, obs, self.obs_ndim)

    def clear(self) -> None:
        """No agent runs an option (a reset)."""
        self.current[...] = -1
        self.elapsed[...] = 0

    def start(self, choices: np.ndarray, starting: np.ndarray, obs: np.ndarray, alive: np.ndarray) -> None:
        """Start choices[b, i] [B, N] where starting [B, N] (agents that left, alive False, run
        none), at observations obs [B, N, *obs shape]; a clear error names a bad choice."""
        if choices.shape != self.current.shape:
            raise ValueError(f"choices: expected shape {self.current.shape} (envs, agents), got {choices.shape}")
        if not np.issubdtype(choices.dtype, np.integer):
            raise ValueError(f"choices must be integer option indices, got dtype {choices.dtype}")
        picked = choices[starting]
        if ((picked < 0) | (picked >= self.n_options)).any():
            b, i = np.argwhere(starting & ((choices < 0) | (choices >= self.n_options)))[0]
            raise ValueError(
                f"agent {i} (env {b}) chose {int(choices[b, i])}: must be an option index in [0, {self.n_options})"
            )
        for k, option in enumerate(self.options):
            sel = starting & (choices == k)
            if option.initiation is not None and sel.any():
                allowed = option.can_start_batch(obs[sel], self.obs_ndim)
                if not allowed.all():
                    b, i = np.argwhere(sel)[np.argmin(allowed)]
                    raise ValueError(
                        f"agent {i} (env {b}) chose option {option.name!r}, whose initiation set "
                        "excludes its state (see action_mask)"
                    )
        self.current[starting] = choices[starting]
        if not alive.all():
            self.current[~alive] = -1
        if self.decision_mode == "termination":
            self.fired[starting] = self.termination(obs)[starting]
        self.elapsed[starting] = 0
        self.option_return[starting] = 0.0
        self.discount[starting] = 1.0

    def accrue_everyone(self, reward: np.ndarray) -> None:
        """Every agent's option earns its reward [B, N] (or [B, 1]) of one primitive step."""
        self.option_return += self.discount * reward
        self.discount *= self.gamma
        self.elapsed += 1

    def accrue(self, reward: np.ndarray, live: np.ndarray) -> None:
        """The options of the `live` agents [B, N] earn their reward of one primitive step."""
        self.option_return += np.where(live, self.discount * reward, 0.0)
        self.discount = np.where(live, self.discount * self.gamma, self.discount)
        self.elapsed += live

    def ended(self, prev_obs: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """[B, N]: whose option ends after the step prev_obs -> obs (updates `fired`)."""
        if self.decision_mode == "fixed":
            return self.elapsed >= self.period
        fired = self.termination(obs)
        ended = self.elapsed >= self.max_steps[self.current]
        ended |= (fired & ~self.fired) if self.termination_trigger == "enter" else fired
        self.fired = fired
        if self.sync_event is not None:
            ended |= np.asarray(self.sync_event(prev_obs, obs, info), dtype=bool)[:, None]
        return ended

    def termination(self, obs: np.ndarray) -> np.ndarray:
        """[B, N]: each agent's running option's termination predicate at obs [B, N, *obs shape]."""
        if self._threshold_table is not None:
            return self._threshold_table(obs, self.current)
        fired = np.zeros(self.current.shape, dtype=bool)
        for k, option in enumerate(self.options):
            if option.termination is None:
                continue
            sel = self.current == k
            if sel.any():
                fired[sel] = option.terminates_batch(obs[sel], self.obs_ndim)
        return fired

    def actions(self, obs: np.ndarray, running: np.ndarray | None, action_space: spaces.Space | None) -> np.ndarray:
        """The running options applied to obs [B, N, *obs shape] for the agents `running` [B, N] (None:
        every agent); [B, N, *action shape] in action_space's dtype where one is given."""
        actions: np.ndarray | None = None
        for k, option in enumerate(self.options):
            sel = self.current == k if running is None else running & (self.current == k)
            if not sel.any():
                continue
            act = np.asarray(option.act_batch(obs[sel], self.obs_ndim))
            if actions is None:
                actions = primitive_action_template(action_space, self.current.shape, act.shape[1:])
            if actions.dtype.kind in "iu" and act.dtype.kind == "f":
                if not np.array_equal(act, np.round(act)):
                    raise ValueError(
                        f"option {option.name!r} returned non-integer actions {act[:3].tolist()} for a "
                        f"{type(action_space).__name__} action space"
                    )
            if action_space is not None:
                check_actions_in_space(act, action_space, option.name, sel)
            actions[sel] = act
        if actions is None:
            actions = primitive_action_template(action_space, self.current.shape)
        return actions
