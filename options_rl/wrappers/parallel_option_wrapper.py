"""ParallelOptionWrapper: a PettingZoo ParallelEnv -> a semi-MDP of option choices per agent.

It runs the same BatchedOptionRunner as batched training (B = 1, through VectorParallelEnv).

API in termination mode: `infos[agent]["needs_decision"]` says which agents choose next;
`step` reads the actions of those agents and ignores the others' (their options go on).
An agent's reward is the discounted return of its option, reported at the step its option
ends (0.0 while it is still running); every option ends at the episode's end, and an agent
that leaves the episode early leaves `agents` with its option's return.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from options_rl.options import Option
from options_rl.wrappers.batched_options import BatchedOptionRunner
from options_rl.wrappers.choices import option_index
from options_rl.wrappers.decision_points import (
    DEFAULT_DECISION_MODE,
    DEFAULT_GAMMA,
    DEFAULT_TERMINATION_TRIGGER,
    SyncEvent,
)
from options_rl.wrappers.vector_parallel_env import VectorParallelEnv


class ParallelOptionWrapper(ParallelEnv):
    """A PettingZoo ParallelEnv as a semi-MDP over options: each agent's action space becomes
    Discrete(len(options)), and a step runs the agents' options until one of them needs a
    decision (the same BatchedOptionRunner as the selectors, B = 1).

    Args:
        env: the PettingZoo ParallelEnv (primitive actions).
        options: the K options every agent chooses from.
        gamma: the discount per primitive step (an option of k steps is discounted by gamma^k).
        decision_mode: "termination" (an agent chooses again when its option ends) or "fixed"
            (every agent chooses together every `period` primitive steps).
        period: the primitive steps between decisions in the fixed mode (None: the shortest
            option's `max_steps`).
        sync_event: (prev_obs, obs, info) -> [B] bool: where it fires, every agent of that env
            chooses again (None: never).
        termination_trigger: "enter" (a termination fires when its predicate turns true) or
            "level" (whenever it holds after a step, the textbook beta(s)); decision_points.py.
    """

    def __init__(
        self,
        env: ParallelEnv,
        options: Sequence[Option],
        gamma: float = DEFAULT_GAMMA,
        *,
        decision_mode: str = DEFAULT_DECISION_MODE,
        period: int | None = None,
        sync_event: SyncEvent | None = None,
        termination_trigger: str = DEFAULT_TERMINATION_TRIGGER,
    ) -> None:
        self.env = env
        self.options = list(options)
        name = getattr(env, "metadata", {}).get("name", "env")
        self.metadata = dict(getattr(env, "metadata", {}), name=f"options_{name}")
        self.render_mode = getattr(env, "render_mode", None)
        self.possible_agents = list(env.possible_agents)
        self.agents: list[str] = []
        self._batched = VectorParallelEnv([lambda: env], autoreset=False)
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
        """The env's observation space of `agent`."""
        return self.env.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Discrete:
        """Discrete(K): an agent's action is the index of an option."""
        return self._action_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """PettingZoo's reset.

        Args:
            seed: the env's reset seed.
            options: the env's reset options.

        Returns:
            (observations, infos) by agent.
        """
        point = self.runner.reset(seed=seed, options=options)
        self.agents = [a for i, a in enumerate(self.possible_agents) if point.alive[0, i]]
        mask = self.runner.action_mask()
        agent_infos = self._batched.last_infos[0]
        infos = {
            a: {
                **agent_infos.get(a, {}),
                "needs_decision": True,
                "action_mask": mask[0, self.possible_agents.index(a)].astype(np.int8),
            }
            for a in self.agents
        }
        return self._per_agent(point.obs, self.agents), infos

    def step(self, actions: dict[str, Any]):
        """The chosen options (by agent, for the agents that decide now) run until the next decision
        point: PettingZoo's (observations, rewards, terminations, truncations, infos) by agent.
        """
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
        mask = self.runner.action_mask()
        agents = self.agents  # the agents that were in the episode when this step began
        agent_infos = self._batched.last_infos[0]
        index = {a: self.possible_agents.index(a) for a in agents}
        rewards = {a: float(point.option_return[0, i]) for a, i in index.items()}
        infos = {
            a: {
                **agent_infos.get(a, {}),
                "needs_decision": bool(point.needs_decision[0, i]),
                "option": self.options[choices_made[i]].name,
                "option_index": int(choices_made[i]),
                "option_duration": int(point.option_duration[0, i]),
                "primitive_steps": point.steps,
                "action_mask": mask[0, i].astype(np.int8),
            }
            for a, i in index.items()
        }
        left = {a: not point.alive[0, i] or bool(point.done[0]) for a, i in index.items()}
        terminations = {a: left[a] and bool(point.agent_terminal[0, i]) for a, i in index.items()}
        truncations = {a: left[a] and not terminations[a] for a in agents}
        self.agents = [a for a in agents if not left[a]]
        return self._per_agent(point.obs, agents), rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The env's global state [S] (for QMIX's mixer)."""
        return self.env.state()

    def render(self):
        """The env's render."""
        return self.env.render()

    def close(self) -> None:
        """Close the env."""
        self.env.close()

    def _per_agent(self, obs: np.ndarray, agents: list[str]) -> dict[str, np.ndarray]:
        """Each agent's observation in its own space (where agents form groups, its own part of the
        padded row)."""
        out = {}
        for a in agents:
            row, shape = obs[0, self.possible_agents.index(a)], self.env.observation_space(a).shape
            out[a] = (row if self._batched.groups.homogeneous else row[: int(np.prod(shape))]).reshape(shape)
        return out
