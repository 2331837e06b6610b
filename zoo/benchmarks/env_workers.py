"""Env-steps per second of a PettingZoo env's copies stepped in this process
(VectorParallelEnv) and by subprocess workers (AsyncVectorParallelEnv), for `options-rl bench
env-workers`: by default mpe2's simple_spread_v3 (the particle domain), 50 copies, random
actions, auto-resets included."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def particle_env() -> Any:
    """One copy of the particle domain's env (3 agents, 25 steps, Discrete(5) actions)."""
    from mpe2 import simple_spread_v3

    return simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=False)


def env_steps_per_second(env: Any, n_actions: int, min_seconds: float, seed: int = 0) -> float:
    """Copies stepped per second (B per call) over at least `min_seconds`, after a warm-up step."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    shape = (env.n_envs, env.n_agents)
    env.step(rng.integers(0, n_actions, shape))
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < min_seconds:
        env.step(rng.integers(0, n_actions, shape))
        steps += env.n_envs
    return steps / elapsed


def bench_env_workers(
    min_seconds: float, n_envs: int = 50, make_env: Callable[[], Any] = particle_env, rounds: int = 3
) -> dict[str, float]:
    """Rows: in this process, then 1, 2 and every core's workers, and 2 and every core's blocks with
    one stepped in this process (parent_block), measured in turn `rounds` times
    (each row's median is printed: a shared machine's load moves between rounds); env-steps/s
    and the speed-up over this process."""
    from options_rl.wrappers import AsyncVectorParallelEnv, VectorParallelEnv

    cores = os.cpu_count() or 1
    envs: dict[str, Any] = {"in this process": VectorParallelEnv([make_env] * n_envs)}
    for k in sorted({1, 2, cores}):
        envs[f"{k} worker{'s' if k > 1 else ''}"] = AsyncVectorParallelEnv([make_env] * n_envs, n_workers=k)
    for k in sorted({2, cores} - {1}):  # block 0 stepped by this process, the rest by k - 1 workers
        envs[f"{k} blocks, 1 here"] = AsyncVectorParallelEnv([make_env] * n_envs, n_workers=k, parent_block=True)
    n_actions = int(envs["in this process"].action_space.n)
    try:
        samples: dict[str, list[float]] = {name: [] for name in envs}
        for _ in range(rounds):
            for name, env in envs.items():
                samples[name].append(env_steps_per_second(env, n_actions, min_seconds))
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
    return rates
