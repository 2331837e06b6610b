"""Speed benchmarks that print figures: `python -m zoo.bench env`.

Runs on one core (BLAS and numba threads pinned to 1) so the figures compare with the
goals in the issues. Numba kernels are compiled (or loaded from cache) before timing.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from envs.multi_rover import BatchedRoverCore, RoverConfig, parallel_env  # noqa: E402
from envs.multi_rover.kernels import warm_up  # noqa: E402


def _rate(run: Callable[[], int], min_seconds: float) -> float:
    """Agent-steps per second of `run` (which returns the agent-steps it did), repeated >= min_seconds."""
    run()  # warm caches
    done, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < min_seconds:
        done += run()
    return done / elapsed


class SkillMLPs:
    """Four skill-sized MLPs (20 -> 16 tanh -> 2 tanh); rover i runs skill i % 4."""

    def __init__(self, n_sensors: int, n_skills: int = 4, hidden: int = 16, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.w1 = rng.normal(0, 0.5, (n_skills, n_sensors, hidden)).astype(np.float32)
        self.b1 = np.zeros((n_skills, 1, hidden), np.float32)
        self.w2 = rng.normal(0, 0.5, (n_skills, hidden, 2)).astype(np.float32)
        self.b2 = np.zeros((n_skills, 1, 2), np.float32)
        self.n_sensors, self.n_skills = n_sensors, n_skills

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        B, N, _ = obs.shape
        # Group rovers by skill: [K, B * N / K, D] so each skill is one matmul.
        grouped = obs[:, :, : self.n_sensors].reshape(B, N // self.n_skills, self.n_skills, -1)
        grouped = grouped.transpose(2, 0, 1, 3).reshape(self.n_skills, -1, self.n_sensors)
        h = np.tanh(grouped @ self.w1 + self.b1)
        out = np.tanh(h @ self.w2 + self.b2)
        return out.reshape(self.n_skills, B, N // self.n_skills, 2).transpose(1, 2, 0, 3).reshape(B, N, 2)


def bench_env(min_seconds: float) -> None:
    warm_up()
    cfg = RoverConfig()
    n = cfg.n_rovers
    mlps = SkillMLPs(cfg.n_sensors)
    rng = np.random.default_rng(0)
    rows: list[tuple[str, float]] = []
    for n_envs in (1, 64, 1024):
        core = BatchedRoverCore(cfg, n_envs=n_envs)
        fixed_actions = rng.uniform(-1, 1, (n_envs, n, 2))

        def episode_random(core=core, actions=fixed_actions) -> int:
            core.reset(seed=0)
            for _ in range(cfg.max_cycles):
                core.step(actions)
            return core.n_envs * n * cfg.max_cycles

        def episode_mlp(core=core) -> int:
            obs = core.reset(seed=0)
            for _ in range(cfg.max_cycles):
                obs, *_ = core.step(mlps(obs))
            return core.n_envs * n * cfg.max_cycles

        rows.append((f"batched core, B={n_envs:<5d} fixed actions", _rate(episode_random, min_seconds)))
        rows.append((f"batched core, B={n_envs:<5d} 4 MLPs acting", _rate(episode_mlp, min_seconds)))

    env = parallel_env()
    pz_actions = {a: rng.uniform(-1, 1, 2) for a in env.possible_agents}

    def episode_pz() -> int:
        env.reset(seed=0)
        while env.agents:
            env.step(pz_actions)
        return n * cfg.max_cycles

    pz_rate = _rate(episode_pz, min_seconds)
    rows.append(("PettingZoo face loop, fixed actions", pz_rate))
    print(f"{'multi-rover env (8 rovers, 8 POIs, T=60), one core':<44s} {'agent-steps/s':>14s} {'vs PZ loop':>11s}")
    for name, rate in rows:
        print(f"{name:<44s} {rate:>14,.0f} {rate / pz_rate:>10.1f}x")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m zoo.bench", description=__doc__)
    parser.add_argument("what", choices=["env"], help="which benchmark to run")
    parser.add_argument("--seconds", type=float, default=1.0, help="minimum timing per row")
    args = parser.parse_args(argv)
    {"env": bench_env}[args.what](args.seconds)


if __name__ == "__main__":
    main()
