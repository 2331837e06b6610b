"""Batched semi-MDP rollouts: B envs x N agents, each agent running its chosen option.

This is the one implementation of "run the chosen options until the next decision";
ParallelOptionWrapper (PettingZoo, B = 1) and OptionWrapper (Gymnasium, B = N = 1) run it, and
the selectors train on it directly over the batched core. The decision modes, the termination
triggers and their defaults are defined once, in decision_points.py; `step` returns as soon as
any agent needs a decision, and the choices of agents that do not need one are ignored.

Envs end on their own: a batch is B episodes, one per env; an episode's end ends every option
of that env, and an env whose episode ended is left alone until every env's episode has ended
(not stepped where the env steps some copies only, `steps_active_only` as VectorParallelEnv;
its further steps ignored elsewhere). An agent that leaves its episode early (the env's `alive`
mask) ends its option there and decides no more. Rewards and observations are checked finite
and actions in the env's space (env_checks.py); primitive actions follow the env's action space
(Box of any dtype, Discrete, MultiDiscrete); `terminated` and `truncated` stay apart, per env
and per agent.

The runner owns the env and the episodes; each agent's running option (starting, accruing,
ending, acting) is `RunningOptions` (running_options.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from options_rl.options import Option
from options_rl.wrappers.decision_points import (
    DEFAULT_DECISION_MODE,
    DEFAULT_GAMMA,
    DEFAULT_TERMINATION_TRIGGER,
    DecisionPoint,
    Segment,
    SyncEvent,
)
from options_rl.wrappers.env_checks import check_finite_env_output
from options_rl.wrappers.group_options import check_group_options
from options_rl.wrappers.protocol import (
    agent_observation_space,
    agents_terminated,
    env_alive,
    env_has_state,
    env_obs_dim,
    env_state,
    env_state_dim,
    find_horizon,
    observation_rank,
)
from options_rl.wrappers.running_options import RunningOptions
from options_rl.wrappers.stalls import StallConvention, stall_memory


class BatchedOptionRunner:
    """Runs options for B envs x N agents over an env with the batched protocol: `running` holds
    each agent's option (RunningOptions); `alive` and `needs_decision` are [B, N]; `done`,
    `terminated`, `truncated` and `episode_return` [B]."""

    def __init__(
        self,
        env: Any,
        options: Sequence[Option],
        *,
        gamma: float = DEFAULT_GAMMA,
        decision_mode: str = DEFAULT_DECISION_MODE,
        period: int | None = None,
        sync_event: SyncEvent | None = None,
        termination_trigger: str = DEFAULT_TERMINATION_TRIGGER,
        horizon: int | None = None,
        break_stalls: bool | str = False,
    ) -> None:
        """The options of every agent of a batched env.

        Args:
            env: an env with the batched protocol (protocol.py).
            options: the K options every agent chooses from.
            gamma: the discount per primitive step (an option of k steps is discounted by gamma^k).
            decision_mode: "termination" or "fixed" (decision_points.py).
            period: the primitive steps between decisions in the fixed mode (None: the shortest max_steps).
            sync_event: where it fires for an env, every agent of that env chooses again (None: never).
            termination_trigger: "enter" or "level" (decision_points.py).
            horizon: the episode length in primitive steps, where the env does not say (see `horizon`).
            break_stalls: keep the stall convention (stalls.py): where every agent of an env
                observes exactly what it did at the env's last decision point, the env's first
                deciding agent may not choose its last option again (`decision_mask`); "episode":
                the same where the team meets the state of any earlier decision point of the
                episode; True is "last".
        """
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1
        ):
            raise ValueError(f"horizon={horizon!r}: must be an integer >= 1 (primitive steps per episode)")
        self._horizon = None if horizon is None else int(horizon)
        self.env = env
        shape = (env.n_envs, env.n_agents)
        self.running = RunningOptions(
            options,
            shape,
            gamma=gamma,
            decision_mode=decision_mode,
            period=period,
            termination_trigger=termination_trigger,
            sync_event=sync_event,
            obs_ndim=observation_rank(agent_observation_space(env)),
        )
        check_group_options(self.running.options, getattr(env, "groups", None))
        memory = stall_memory(break_stalls)
        self.stalls = None if memory is None else StallConvention(shape, memory)
        self.needs_decision = np.ones(shape, dtype=bool)
        self.alive = np.ones(shape, dtype=bool)
        self._obs: np.ndarray | None = None
        self._env_has_alive = False
        self.done = np.zeros(env.n_envs, dtype=bool)
        self.terminated = np.zeros(env.n_envs, dtype=bool)
        self.truncated = np.zeros(env.n_envs, dtype=bool)
        self.episode_return = np.zeros(env.n_envs)
        self.episode_steps = np.zeros(env.n_envs, dtype=np.int64)  # primitive steps of each copy's episode
        self._steps_of_past_batches = 0  # episode_steps summed at every reset
        self.action_space: spaces.Space | None = getattr(env, "action_space", None)
        if callable(self.action_space):  # PettingZoo style: action_space(agent)
            self.action_space = None

    @property
    def env_steps(self) -> int:
        """Primitive steps taken inside episodes, over every copy and every reset (a run's env steps)."""
        return self._steps_of_past_batches + int(self.episode_steps.sum())

    @property
    def obs(self) -> np.ndarray:
        """The agents' observations [B, N, *obs shape] now (after reset)."""
        if self._obs is None:
            raise RuntimeError("the runner has not been reset")
        return self._obs

    @property
    def options(self) -> list[Option]:
        """The K options every agent chooses from."""
        return self.running.options

    @property
    def current(self) -> np.ndarray:
        """[B, N]: the option each agent runs (-1: none)."""
        return self.running.current

    @property
    def gamma(self) -> float:
        """The discount of the semi-MDP (an option of k steps is discounted by gamma^k)."""
        return self.running.gamma

    @property
    def decision_mode(self) -> str:
        """Either "termination" or "fixed" (see decision_points.py)."""
        return self.running.decision_mode

    @property
    def period(self) -> int:
        """The primitive steps between decisions in the fixed mode."""
        return self.running.period

    @property
    def termination_trigger(self) -> str:
        """Either "enter" or "level" (see decision_points.py)."""
        return self.running.termination_trigger

    @property
    def sync_event(self) -> SyncEvent | None:
        """The event that makes every agent of an env choose again, or None."""
        return self.running.sync_event

    @property
    def n_options(self) -> int:
        """K, the number of options every agent chooses from."""
        return self.running.n_options

    @property
    def n_envs(self) -> int:
        """B, the envs stepped together."""
        return int(self.env.n_envs)

    @property
    def n_agents(self) -> int:
        """N, the agents of each env."""
        return int(self.env.n_agents)

    @property
    def obs_dim(self) -> int:
        """D of the env's observations [B, N, D]."""
        return env_obs_dim(self.env)

    @property
    def observation_space(self) -> spaces.Space:
        """One agent's observation space: the env's where it declares one, else an unbounded Box [D]."""
        return agent_observation_space(self.env)

    @property
    def horizon(self) -> int | None:
        """The episode length in primitive steps: the one given, else the env's (`find_horizon`), or None."""
        return self._horizon if self._horizon is not None else find_horizon(self.env)

    @property
    def replayable(self) -> bool:
        """Whether an episode depends on its reset seed and the actions alone (the env says so
        with `replayable = True`): then a batch is replayed from its seed and its choices."""
        return bool(getattr(self.env, "replayable", False))

    @property
    def has_state(self) -> bool:
        """Whether the env gives a global state (for QMIX's mixer)."""
        return env_has_state(self.env)

    def state(self) -> np.ndarray:
        """The env's global state [B, S]; a clear error where the env has none."""
        return env_state(self.env)

    @property
    def state_dim(self) -> int:
        """S of the global state [B, S]: the env's `state_dim` or `state_space`, else one state() call."""
        return env_state_dim(self.env)

    @property
    def has_initiation_sets(self) -> bool:
        """Whether any option has an initiation set (else every option may always start)."""
        return self.running.has_initiation_sets

    def reset(self, **reset_kwargs: Any) -> DecisionPoint:
        """Reset every env (reset_kwargs go to the env's reset, such as seed); the first DecisionPoint, where every agent chooses."""
        self._obs = np.asarray(self.env.reset(**reset_kwargs))
        self._env_has_alive = getattr(self.env, "alive", None) is not None
        self.running.clear()
        if self.stalls is not None:
            self.stalls.clear()
        self.alive[...] = env_alive(self.env, None, self.current.shape)
        self.needs_decision[...] = self.alive
        self.done[...] = False
        self.terminated[...] = False
        self.truncated[...] = False
        self.episode_return[...] = 0.0
        self._steps_of_past_batches += int(self.episode_steps.sum())
        self.episode_steps[...] = 0
        check_finite_env_output(self._obs, None, self.episode_steps, np.ones(self.env.n_envs, dtype=bool))
        zeros = np.zeros(self.current.shape)
        no = np.zeros(self.env.n_envs, dtype=bool)
        return DecisionPoint(
            self._obs,
            self.needs_decision.copy(),
            zeros,
            zeros.astype(np.int64),
            self.done.copy(),
            self.episode_return.copy(),
            terminated=no,
            truncated=no.copy(),
            team_return=np.zeros(self.env.n_envs),
            ended=np.zeros(self.current.shape, dtype=bool),
            alive=self.alive.copy(),
            agent_terminal=np.zeros(self.current.shape, dtype=bool),
        )

    def action_mask(self, obs: np.ndarray | None = None) -> np.ndarray:
        """[B, N, K] bool: which options may start at each agent's observation."""
        return self.running.action_mask(self.obs if obs is None else obs)

    def initiation_mask(self, obs: np.ndarray | None = None) -> np.ndarray | None:
        """`action_mask(obs)` where an option has an initiation set, None where every option may start."""
        return self.action_mask(obs) if self.has_initiation_sets else None

    @property
    def break_stalls(self) -> bool | str:
        """The stall convention the runner keeps (stalls.py): False, True (the last decision
        point) or "episode"."""
        if self.stalls is None:
            return False
        return True if self.stalls.memory == "last" else self.stalls.memory

    def decision_mask(self, obs: np.ndarray | None = None) -> np.ndarray | None:
        """[B, N, K] bool: the options each agent may choose at this decision, at obs [B, N, ...]
        (default: the runner's observations now): `initiation_mask(obs)`, and with
        `break_stalls` the stall convention's exclusion; None where every option is allowed
        (then a run without a stall draws as one without the convention)."""
        mask = self.initiation_mask(obs)
        if self.stalls is None:
            return mask
        obs = self.obs if obs is None else np.asarray(obs)
        return self.stalls.mask(obs, self.needs_decision, mask, self.n_options)

    def step(self, choices: np.ndarray) -> DecisionPoint:
        """Start choices[b, i] for every agent that needs a decision, then run until the next one
        (or until every env's episode has ended)."""
        if self._obs is None or self.done.all():
            raise RuntimeError("step() called before reset() or after the episodes ended")
        self.running.start(np.asarray(choices), self.needs_decision, self.obs, self.alive)
        if self.stalls is not None:
            self.stalls.record(self.obs, np.asarray(choices), self.needs_decision & self.alive)
        seg = Segment(self._obs, ~self.done, self.env.n_envs, self.current.shape)
        # Fast path (e.g. the rover core): no alive mask, every env running and every agent in
        # it; nothing of that changes inside this call, since an env's end ends the call.
        fast = not self._env_has_alive and bool(self.alive.all()) and bool(seg.active.all())
        while True:
            prev_obs = seg.obs
            actions = self.primitive_actions(prev_obs, everyone=fast)
            # an env that can step some copies only is never asked to step one whose episode has ended
            if not fast and getattr(self.env, "steps_active_only", False):
                obs, reward, terminated, truncated, info = self.env.step(actions, active=seg.active)
            else:
                obs, reward, terminated, truncated, info = self.env.step(actions)
            seg.obs = np.asarray(obs)
            seg.steps += 1
            reward = np.asarray(reward, dtype=np.float64)
            if reward.ndim == 1:
                reward = reward[:, None]
            self.episode_steps += seg.active
            check_finite_env_output(seg.obs, reward, self.episode_steps, seg.active)
            terminated = np.asarray(terminated, dtype=bool)
            truncated = np.asarray(truncated, dtype=bool)
            advance = self._advance_everyone if fast else self._advance_live
            ended, finished_env = advance(seg, prev_obs, reward, terminated, truncated, info)
            if ended.any() or not seg.active.any():  # (an env can end after all its agents have left)
                break
        return self._decision_point(seg, info, ended, finished_env)

    def _advance_everyone(
        self,
        seg: Segment,
        prev_obs: np.ndarray,
        reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        info: dict[str, Any],
    ) -> tuple[np.ndarray, np.ndarray]:
        """One primitive step's bookkeeping where every agent of every env runs (the fast
        path); returns (options ended [B, N], envs finished [B])."""
        team_reward = reward.mean(axis=1)
        seg.add_team_reward(team_reward, self.gamma)
        self.episode_return += team_reward
        self.running.accrue_everyone(reward)
        ended = self.running.ended(prev_obs, seg.obs, info)
        finished_env = terminated | truncated
        if finished_env.any():
            ended = ended | finished_env[:, None]
            seg.agent_terminal |= np.broadcast_to(terminated[:, None], ended.shape) & finished_env[:, None]
            self.alive &= ~finished_env[:, None]
            self._finish(terminated, truncated & ~terminated, finished_env)
            seg.active = seg.active & ~finished_env
        return ended, finished_env

    def _advance_live(
        self,
        seg: Segment,
        prev_obs: np.ndarray,
        reward: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        info: dict[str, Any],
    ) -> tuple[np.ndarray, np.ndarray]:
        """One primitive step's bookkeeping for the agents still in running envs (envs that
        ended, agents that left: untouched); returns (options ended [B, N], envs finished [B])."""
        active = seg.active
        live = active[:, None] & self.alive
        team_reward = np.where(active, reward.mean(axis=1), 0.0)
        seg.add_team_reward(team_reward, self.gamma)
        self.episode_return += team_reward
        self.running.accrue(reward, live)
        terminated = terminated & active
        truncated = truncated & active & ~terminated
        finished_env = terminated | truncated
        still_alive = env_alive(self.env, info, self.current.shape) & ~finished_env[:, None]
        left = live & ~still_alive  # agents whose episode ended at this step
        if left.any():
            seg.agent_terminal |= left & agents_terminated(info, terminated, self.current.shape)
        ended = live & (self.running.ended(prev_obs, seg.obs, info) | left)
        self.alive &= still_alive | ~active[:, None]
        self._finish(terminated, truncated, finished_env)
        seg.active = active & ~finished_env
        return ended, finished_env

    def _decision_point(
        self, seg: Segment, info: dict[str, Any], ended: np.ndarray, finished_env: np.ndarray
    ) -> DecisionPoint:
        """Where a step ends: who decides next, the ended options' returns and durations."""
        obs = seg.obs
        self._obs = obs
        next_obs = obs  # an env that ended and auto-reset reports its final observation in info
        final = info.get("final_obs") if isinstance(info, dict) else None
        if final is not None and finished_env.any():
            next_obs = np.where(finished_env[:, None, None], np.asarray(final), obs)
        self.needs_decision = ended & self.alive & seg.active[:, None]
        return DecisionPoint(
            obs,
            self.needs_decision.copy(),
            np.where(ended, self.running.option_return, 0.0),
            np.where(ended, self.running.elapsed, 0),
            self.done.copy(),
            self.episode_return.copy(),
            info,
            seg.steps,
            terminated=self.terminated.copy(),
            truncated=self.truncated.copy(),
            team_return=seg.team_return,
            ended=ended,
            alive=self.alive.copy(),
            agent_terminal=seg.agent_terminal,
            next_obs=next_obs,
        )

    def primitive_actions(self, obs: np.ndarray, everyone: bool | None = None) -> np.ndarray:
        """Each agent's running option applied to its observation.

        Args:
            obs: [B, N, D] observations.
            everyone: True to act for every agent, False for the live ones only (None: the runner's
                own choice for its env).

        Returns:
            [B, N, *action shape] actions, in the env's action space and dtype (where it declares one).
        """
        if everyone is None:
            everyone = bool(self.alive.all()) and not self.done.any()
        running = None if everyone else (self.current >= 0) & self.alive & ~self.done[:, None]
        return self.running.actions(obs, running, self.action_space)

    # ------------------------------------------------------------------ internals
    def _finish(self, terminated: np.ndarray, truncated: np.ndarray, finished: np.ndarray) -> None:
        self.terminated |= terminated
        self.truncated |= truncated
        self.done |= finished
