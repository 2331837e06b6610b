"""Env-steps per second of a PettingZoo env's copies stepped in this process
(VectorParallelEnv) and by subprocess workers (AsyncVectorParallelEnv), for `options-rl bench
env-workers [--env ID --env-kwargs K:V ...]`: by default mpe2's simple_spread_v3 (the particle
domain); any env the zoo runs (`--env`, as `train selector` takes it), such as BusyEnv, a
documented env whose steps take a set CPU time; 50 copies, random actions, auto-resets included."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from options_rl.registry import register_env_factory


def particle_env() -> Any:
    """One copy of the particle domain's env (3 agents, 25 steps, Discrete(5) actions)."""
    from mpe2 import simple_spread_v3

    return simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=False)


class BusyEnv(ParallelEnv):
    """A documented slow env for the workers' bench: 2 agents, Discrete(3) actions, episodes of
    `max_cycles` steps, and each step busy for `ms` milliseconds of CPU (as a simulator would be:
    a sleep would free the core and flatter the workers)."""

    metadata = {"name": "busy_env_v0", "render_modes": []}

    def __init__(self, ms: float = 2.0, max_cycles: int = 25) -> None:
        if not ms >= 0:
            raise ValueError(f"ms={ms!r}: the CPU time of a step must be >= 0 milliseconds")
        self.ms, self.max_cycles = float(ms), int(max_cycles)
        self.possible_agents = ["agent_0", "agent_1"]
        self.agents: list[str] = []
        self.t = 0
        self._observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self._action_space = spaces.Discrete(3)

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(2, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        end = time.perf_counter() + self.ms / 1e3
        while time.perf_counter() < end:
            pass
        self.t += 1
        done = self.t >= self.max_cycles
        obs = {a: np.array([self.t / self.max_cycles, float(actions[a]) / 2], np.float32) for a in self.agents}
        out = (obs, dict.fromkeys(self.agents, 0.0), dict.fromkeys(self.agents, False))
        truncs = dict.fromkeys(self.agents, done)
        infos: dict[str, dict[str, Any]] = {a: {} for a in self.agents}
        if done:
            self.agents = []
        return (*out, truncs, infos)


@register_env_factory
def busy_env(ms: float = 2.0, max_cycles: int = 25) -> BusyEnv:
    """`options-rl bench env-workers --env options_rl.zoo.benchmarks.env_workers:busy_env --env-kwargs ms:2`."""
    return BusyEnv(ms, max_cycles)


def random_actions(env: Any, rng: np.random.Generator) -> np.ndarray:
    """[B, N, ...] random actions of the env's (group) action space."""
    space = env.action_space
    shape = (env.n_envs, env.n_agents)
    if isinstance(space, spaces.Discrete):
        return space.start + rng.integers(0, space.n, shape)
    return np.stack([np.stack([space.sample() for _ in range(shape[1])]) for _ in range(shape[0])])


def env_steps_per_second(env: Any, min_seconds: float, seed: int = 0) -> float:
    """Copies stepped per second (B per call) over at least `min_seconds`, after a warm-up step."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.step(random_actions(env, rng))
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < min_seconds:
        env.step(random_actions(env, rng))
        steps += env.n_envs
    return steps / elapsed


def bench_env_workers(
    min_seconds: float,
    n_envs: int = 50,
    make_env: Callable[[], Any] = particle_env,
    rounds: int = 3,
    training: bool = False,
) -> dict[str, float]:
    """Rows: in this process, then 1, 2 and every core's workers, and 2 and every core's blocks with
    one stepped in this process (parent_block), measured in turn `rounds` times
    (each row's median is printed: a shared machine's load moves between rounds); env-steps/s
    and the speed-up over this process; with `training`, the env steps per second of selector
    training in this process (training_env_steps_per_second) beside them."""
    from options_rl.wrappers import AsyncVectorParallelEnv, VectorParallelEnv

    cores = os.cpu_count() or 1
    envs: dict[str, Any] = {"in this process": VectorParallelEnv([make_env] * n_envs)}
    for k in sorted({1, 2, cores}):
        envs[f"{k} worker{'s' if k > 1 else ''}"] = AsyncVectorParallelEnv([make_env] * n_envs, n_workers=k)
    for k in sorted({2, cores} - {1}):  # block 0 stepped by this process, the rest by k - 1 workers
        envs[f"{k} blocks, 1 here"] = AsyncVectorParallelEnv([make_env] * n_envs, n_workers=k, parent_block=True)
    try:
        samples: dict[str, list[float]] = {name: [] for name in envs}
        for _ in range(rounds):
            for name, env in envs.items():
                samples[name].append(env_steps_per_second(env, min_seconds))
    finally:
        for env in envs.values():
            env.close()
    rates = {name: float(np.median(values)) for name, values in samples.items()}
    base = rates["in this process"]
    print(
        f"{n_envs} copies of the env, random actions; {cores} cores; one step of one copy: {1e3 / base:.3f} ms; "
        f"median of {rounds} rounds"
    )
    print(f"{'stepped by':<20s} {'env-steps/s':>12s} {'vs in-process':>14s}   (each round)")
    for name, rate in rates.items():
        each = ", ".join(f"{v:,.0f}" for v in samples[name])
        print(f"{name:<20s} {rate:>12,.0f} {rate / base:>13.2f}x   ({each})")
    if training:
        rate, inside = training_env_steps_per_second(make_env, n_envs, min_seconds * rounds)
        rates["training selectors"], rates["share of steps inside episodes"] = rate, inside
        print(
            f"{'training selectors':<20s} {rate:>12,.0f} {rate / base:>13.2f}x   "
            f"(in this process: VDN over 'hold action k for 5 steps' options; {100 * inside:.1f}% of the "
            "copies' steps inside episodes)"
        )
    return rates


def hold(action: int) -> Callable[[np.ndarray], np.ndarray]:
    """A policy that plays `action` for every agent (batched over [M, D] observations)."""

    def policy(obs: np.ndarray) -> np.ndarray:
        return np.full(np.shape(obs)[:-1], action, dtype=np.int64)

    policy.batched = True  # type: ignore[attr-defined]
    return policy


def training_env_steps_per_second(make_env: Callable[[], Any], n_envs: int, min_seconds: float) -> tuple[float, float]:
    """(env steps inside episodes per second, their share of every copy's steps) of selector
    training in this process, over options that each hold one of a Discrete action space's
    actions for 5 steps: what the learner's work leaves of the env's own rate, and how many of
    the steps taken belong to an episode."""
    from options_rl.learners import OptionSelectors, SelectorConfig
    from options_rl.options import Option

    space = make_env().action_space(make_env().possible_agents[0])
    if not isinstance(space, spaces.Discrete):
        raise ValueError(f"the training row needs a Discrete action space, the env has {space}")
    options = [Option(hold(space.start + k), name=f"hold_{k}", max_steps=5) for k in range(space.n)]
    config = SelectorConfig(
        mixer="vdn", n_parallel_episodes=n_envs, learning_starts=n_envs, batch_size=64, bootstrap_truncation=False
    )
    model = OptionSelectors(make_env, options, config, seed=0)
    model.learn(n_envs)  # warm-up: the first batch and its updates
    steps, start = model.env_steps_done, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < min_seconds:
        model.learn(n_envs, reset_num_episodes=False)
    return (model.env_steps_done - steps) / elapsed, model.runner.env_steps / model.runner.env.copies_stepped
