"""ParallelOptionWrapper: a PettingZoo ParallelEnv -> a semi-MDP of option choices per agent.

It runs the same BatchedOptionRunner as batched training (B = 1, through ParallelEnvAsBatched).

API in termination mode: `infos[agent]["needs_decision"]` says which agents choose next;
`step` reads the actions of those agents and ignores the others' (their options go on).
An agent's reward is the discounted return of its option, reported at the step its option
ends (0.0 while it is still running); every option ends at the episode's end.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from options_rl.options import Option
from options_rl.wrappers.batched_options import BatchedOptionRunner, SyncEvent
from options_rl.wrappers.choices import option_index


class ParallelEnvAsBatched:
    """The batched protocol (B = 1) over a PettingZoo ParallelEnv whose agents all live to the end."""

    n_envs = 1

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        self.agents = list(env.possible_agents)
        self.n_agents = len(self.agents)
        self.infos: dict[str, Any] = {}
        self.last_terminated = False

    def reset(self, **kwargs: Any) -> np.ndarray:
        obs, self.infos = self.env.reset(**kwargs)
        return self._stack(obs)

    def step(self, actions: np.ndarray):
        obs, rewards, terms, truncs, self.infos = self.env.step({a: actions[0, i] for i, a in enumerate(self.agents)})
        missing = [a for a in self.agents if a not in obs]
        if missing:
            raise RuntimeError(f"agents {missing} left the episode early: option wrappers need every agent to the end")
        reward = np.array([[rewards[a] for a in self.agents]], dtype=np.float64)
        terminated = np.array([all(terms[a] for a in self.agents)])
        truncated = np.array([all(truncs[a] for a in self.agents)])
        self.last_terminated = bool(terminated[0])
        return self._stack(obs), reward, terminated, truncated, {"agent_infos": self.infos}

    def _stack(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([np.asarray(obs[a]) for a in self.agents])[None]


class ParallelOptionWrapper(ParallelEnv):
    """Each agent's action space becomes Discrete(len(options))."""

    def __init__(
        self,
        env: ParallelEnv,
        options: Sequence[Option],
        gamma: float = 1.0,
        *,
        decision_mode: str = "fixed",
        period: int | None = None,
        sync_event: SyncEvent | None = None,
        termination_trigger: str = "enter",
    ) -> None:
        self.env = env
        self.options = list(options)
        self.metadata = dict(
            getattr(env, "metadata", {}), name=f"options_{getattr(env, 'metadata', {}).get('name', 'env')}"
        )
        self.render_mode = getattr(env, "render_mode", None)
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self._batched = ParallelEnvAsBatched(env)
        self.runner = BatchedOptionRunner(
            self._batched,
            self.options,
            gamma=gamma,
            decision_mode=decision_mode,
            period=period,
            sync_event=sync_event,
            termination_trigger=termination_trigger,
        )
        self._action_space = spaces.Discrete(len(self.options))
        if hasattr(env, "state_space"):
            self.state_space = env.state_space

    def observation_space(self, agent: str) -> spaces.Space:
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        point = self.runner.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        mask = self.runner.action_mask()
        infos = {
            a: {**self._batched.infos.get(a, {}), "needs_decision": True, "action_mask": mask[0, i].astype(np.int8)}
            for i, a in enumerate(self.agents)
        }
        return self._per_agent(point.obs), infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called before reset() or after the episode ended")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: option index}}, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise ValueError(f"actions name agents {unknown} that are not in this env ({self.possible_agents})")
        choices = np.full((1, len(self.possible_agents)), -1, dtype=np.int64)
        for i, agent in enumerate(self.possible_agents):
            if self.runner.needs_decision[0, i]:
                if agent not in actions:
                    raise ValueError(f"no option chosen for {agent}, which needs a decision")
                choices[0, i] = option_index(actions[agent], len(self.options), agent)
        running = self.runner.current[0].copy()
        choices_made = np.where(self.runner.needs_decision[0], choices[0], running)
        point = self.runner.step(choices)
        done = bool(point.done[0])
        mask = self.runner.action_mask()
        agents = self.agents
        rewards = {a: float(point.option_return[0, i]) for i, a in enumerate(agents)}
        infos = {
            a: {
                **self._batched.infos.get(a, {}),
                "needs_decision": bool(point.needs_decision[0, i]),
                "option": self.options[choices_made[i]].name,
                "option_index": int(choices_made[i]),
                "option_duration": int(point.option_duration[0, i]),
                "primitive_steps": point.steps,
                "action_mask": mask[0, i].astype(np.int8),
            }
            for i, a in enumerate(agents)
        }
        terminated = done and self._batched.last_terminated
        terminations = {a: terminated for a in agents}
        truncations = {a: done and not terminated for a in agents}
        if done:
            self.agents = []
        return self._per_agent(point.obs), rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    def _per_agent(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[0, i] for i, a in enumerate(self.possible_agents)}
