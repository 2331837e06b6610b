"""AsyncVectorParallelEnv: VectorParallelEnv's B envs stepped by K subprocess workers, in the
manner of gymnasium's AsyncVectorEnv (factories sent with cloudpickle, observations and rewards
written into shared memory, the rest through a pipe).

    env = AsyncVectorParallelEnv([make_env] * 64, n_workers=2)
    obs = env.reset(seed=0)                                        # [B, N, D]
    obs, reward, terminated, truncated, info = env.step(actions)   # as VectorParallelEnv's

Worker k runs a VectorParallelEnv over a contiguous block of the envs, so stepping, resets,
auto-resets and seeds are VectorParallelEnv's own code: for the same factories and seeds both
give the same observations, rewards and ends. A worker that dies is reported by its number
and its envs; an error inside an env is raised here with the worker's traceback.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Callable, Sequence
from multiprocessing import shared_memory
from typing import Any

import cloudpickle
import numpy as np
from pettingzoo import ParallelEnv

from options_rl.wrappers.vector_parallel_env import VectorParallelEnv, block_env_seeds

# name -> (dtype, trailing shape after [B, N]) of the arrays the workers write into shared memory
SHARED = {"obs": (np.float32, True), "final_obs": (np.float32, True), "reward": (np.float64, False)}
SHARED_FLAGS = ("terminations", "truncations", "alive")


def _arrays(buffers: dict[str, shared_memory.SharedMemory], shape: tuple[int, int], obs_dim: int) -> dict[str, Any]:
    out = {}
    for name, (dtype, with_obs) in SHARED.items():
        out[name] = np.ndarray(shape + ((obs_dim,) if with_obs else ()), dtype=dtype, buffer=buffers[name].buf)
    for name in SHARED_FLAGS:
        out[name] = np.ndarray(shape, dtype=bool, buffer=buffers[name].buf)
    return out


def _meta(envs: VectorParallelEnv) -> dict[str, Any]:
    """What the parent learns of a block's envs (checked equal across blocks)."""
    meta = {k: getattr(envs, k, None) for k in ("observation_space", "action_space", "obs_dim", "horizon", "groups")}
    meta.update(agents=envs.agents, state_space=getattr(envs, "state_space", None))
    return meta


def _reset_block(envs: VectorParallelEnv, views: dict[str, Any], block: tuple[int, int], data: Any) -> list:
    """Reset a block's envs into the shared arrays; returns their infos."""
    lo, hi = block
    views["obs"][lo:hi] = envs.reset_each(data[0], data[1])
    views["alive"][lo:hi] = envs.alive
    return list(envs.last_infos)


def _step_block(envs: VectorParallelEnv, views: dict[str, Any], block: tuple[int, int], data: tuple) -> tuple:
    """Step a block's envs (data: (actions, active or None), as VectorParallelEnv.step takes them)
    into the shared arrays; returns (terminated, truncated, final states by env index, infos,
    copies stepped so far) for the pipe."""
    lo, hi = block
    obs, reward, terminated, truncated, info = envs.step(*data)
    for name, value in (("obs", obs), ("reward", reward), ("final_obs", info["final_obs"])):
        views[name][lo:hi] = value
    for name in SHARED_FLAGS:
        views[name][lo:hi] = info[name] if name != "alive" else envs.alive
    final_states = {lo + b: s for b, s in info.get("final_state", {}).items()}
    return terminated, truncated, final_states, info["agent_infos"], envs.copies_stepped


def _worker(payload: bytes, block: tuple[int, int], conn: Any) -> None:
    """Worker loop: builds its envs, sends their spaces, then answers reset / step / state / close."""
    try:
        env_fns, horizon, group_map = cloudpickle.loads(payload)
        envs = VectorParallelEnv(env_fns, horizon=horizon, group_map=group_map)
        conn.send(("ready", _meta(envs)))
        names, shape = conn.recv()
        buffers = {name: shared_memory.SharedMemory(name=n) for name, n in names.items()}
        views = _arrays(buffers, shape, envs.obs_dim)
    except Exception as err:  # noqa: BLE001 - everything goes back to the parent, named
        conn.send(("error", f"{type(err).__name__}: {err}", traceback.format_exc()))
        return
    while True:
        command, data = conn.recv()
        try:
            if command == "reset":
                conn.send(("ok", _reset_block(envs, views, block, data)))
            elif command == "step":
                conn.send(("ok", _step_block(envs, views, block, data)))
            elif command == "state":
                conn.send(("ok", envs.state()))
            elif command == "close":
                envs.close()
                conn.send(("ok", None))
                break
        except Exception as err:  # noqa: BLE001
            conn.send(("error", f"{type(err).__name__}: {err}", traceback.format_exc()))
    for buffer in buffers.values():
        buffer.close()


class EnvWorkerError(RuntimeError):
    """A worker of an AsyncVectorParallelEnv died, or an env inside it raised."""


class AsyncVectorParallelEnv:
    """B PettingZoo ParallelEnvs over `n_workers` blocks stepped at once; VectorParallelEnv's protocol.

    Every block runs in a subprocess, or (`parent_block=True`) block 0 runs in this process while
    the other n_workers - 1 run in subprocesses: the parent's core steps envs instead of waiting
    for the workers, and half as much goes through the pipes on 2 workers.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], ParallelEnv]],
        n_workers: int = 2,
        *,
        horizon: int | None = None,
        context: str = "spawn",
        group_map: dict[str, list[str]] | None = None,
        parent_block: bool = False,
    ) -> None:
        """B envs in `n_workers` blocks.

        Args:
            env_fns: B factories of the same env.
            n_workers: the blocks stepped at once (1 .. B).
            horizon: primitive steps per episode where the env does not say (as VectorParallelEnv's).
            context: the multiprocessing start method ("spawn", "forkserver", "fork").
            group_map: group name -> its agents (as VectorParallelEnv's).
            parent_block: step block 0 in this process instead of a subprocess.
        """
        if len(env_fns) == 0:
            raise ValueError("AsyncVectorParallelEnv needs at least one env factory")
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or not 1 <= n_workers <= len(env_fns):
            raise ValueError(
                f"n_workers={n_workers!r}: must be an integer in [1, {len(env_fns)}] (one env per worker at least)"
            )
        self.n_envs = len(env_fns)
        bounds = np.linspace(0, self.n_envs, n_workers + 1).round().astype(int)
        self.blocks = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]
        self.closed = True  # until the shared memory exists
        self._local: VectorParallelEnv | None = None
        if parent_block:
            lo, hi = self.blocks[0]
            self._local = VectorParallelEnv(list(env_fns[lo:hi]), horizon=horizon, group_map=group_map)
        ctx: Any = mp.get_context(context)
        self._conns: dict[int, Any] = {}
        self._processes: dict[int, Any] = {}
        for k, block in enumerate(self.blocks):
            if k == 0 and self._local is not None:
                continue
            parent, child = ctx.Pipe()
            payload = cloudpickle.dumps((list(env_fns[block[0] : block[1]]), horizon, group_map))
            process = ctx.Process(target=_worker, args=(payload, block, child), daemon=True)
            process.start()
            child.close()
            self._conns[k] = parent
            self._processes[k] = process
        try:
            metas = [self._receive(k, expect="ready") for k in self._conns]
        except EnvWorkerError:
            self._stop()
            raise
        if self._local is not None:
            metas.insert(0, _meta(self._local))
        meta = metas[0]
        for k, other in enumerate(metas[1:], start=1):
            for key in ("agents", "observation_space", "action_space"):
                if other[key] != meta[key]:
                    self._stop()
                    raise ValueError(f"env worker {k}'s envs have {key} {other[key]}, worker 0's have {meta[key]}")
        self.agents = list(meta["agents"])
        self.n_agents = len(self.agents)
        self.observation_space, self.action_space = meta["observation_space"], meta["action_space"]
        self.obs_dim, self.horizon, self.groups = int(meta["obs_dim"]), meta["horizon"], meta["groups"]
        if meta["state_space"] is not None:
            self.state_space = meta["state_space"]
        self._shape = (self.n_envs, self.n_agents)
        self._buffers = {}
        for name, (dtype, with_obs) in SHARED.items():
            size = int(np.prod(self._shape)) * (self.obs_dim if with_obs else 1) * np.dtype(dtype).itemsize
            self._buffers[name] = shared_memory.SharedMemory(create=True, size=max(size, 1))
        for name in SHARED_FLAGS:
            self._buffers[name] = shared_memory.SharedMemory(create=True, size=max(int(np.prod(self._shape)), 1))
        self._views = _arrays(self._buffers, self._shape, self.obs_dim)
        for conn in self._conns.values():
            conn.send(({name: b.name for name, b in self._buffers.items()}, self._shape))
        self.alive = np.zeros(self._shape, dtype=bool)
        self.last_infos: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        self._copies_stepped = dict.fromkeys(range(len(self.blocks)), 0)
        self.closed = False

    @property
    def copies_stepped(self) -> int:
        """ParallelEnv.step calls made, over every copy and worker."""
        return sum(self._copies_stepped.values())

    # ------------------------------------------------------------------ the batched protocol
    def reset(self, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None) -> np.ndarray:
        """Reset every env, as VectorParallelEnv.reset (the same seeds for the same envs).

        Args:
            seed: env b resets with seed + b; K seeds reset K equal blocks (block_env_seeds).
            options: passed to every env's reset.

        Returns:
            Observations [B, N, D].
        """
        env_seeds = block_env_seeds(seed, self.n_envs)
        for k, conn in self._conns.items():
            lo, hi = self.blocks[k]
            conn.send(("reset", (env_seeds[lo:hi], options)))
        if self._local is not None:
            lo, hi = self.blocks[0]
            self.last_infos[lo:hi] = _reset_block(self._local, self._views, self.blocks[0], (env_seeds[lo:hi], options))
        for k in self._conns:
            lo, hi = self.blocks[k]
            self.last_infos[lo:hi] = self._receive(k)
        self.alive = self._views["alive"].copy()
        return self._views["obs"].copy()

    steps_active_only = True  # step(actions, active=mask): only the copies in the mask (VectorParallelEnv.step)

    def step(
        self, actions: np.ndarray, active: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env, as VectorParallelEnv.step.

        Args:
            actions: [B, N, *action shape] every agent's action.
            active: [B] bool, the copies to step (a worker whose block has none is not asked at
                all); None: every copy, with auto-resets.

        Returns:
            (obs [B, N, D], rewards [B, N], terminated [B], truncated [B], info).
        """
        actions = np.asarray(actions)
        if actions.shape[:2] != self._shape:
            raise ValueError(f"actions: expected shape ({self.n_envs}, {self.n_agents}, ...), got {actions.shape}")
        if active is not None:
            active = np.asarray(active, dtype=bool)
            if active.shape != (self.n_envs,):
                raise ValueError(f"active: expected shape ({self.n_envs},), got {active.shape}")
        asked = []
        for k, (lo, hi) in enumerate(self.blocks):
            if active is not None and not active[lo:hi].any():  # nothing to step: no round trip
                self._views["reward"][lo:hi] = 0.0
                self._views["terminations"][lo:hi] = False
                self._views["truncations"][lo:hi] = False
                continue
            asked.append(k)
            if k in self._conns:
                self._conns[k].send(("step", (actions[lo:hi], None if active is None else active[lo:hi])))
        terminated, truncated = np.zeros(self.n_envs, dtype=bool), np.zeros(self.n_envs, dtype=bool)
        final_states: dict[int, np.ndarray] = {}
        answers = {}
        if self._local is not None and 0 in asked:  # while the workers step theirs
            lo, hi = self.blocks[0]
            data = (actions[lo:hi], None if active is None else active[lo:hi])
            answers[0] = _step_block(self._local, self._views, self.blocks[0], data)
        answers.update({k: self._receive(k) for k in asked if k in self._conns})
        for k in asked:
            lo, hi = self.blocks[k]
            te, tr, states, infos, stepped = answers[k]
            terminated[lo:hi], truncated[lo:hi] = te, tr
            final_states.update(states)
            self.last_infos[lo:hi] = infos
            self._copies_stepped[k] = stepped
        self.alive = self._views["alive"].copy()
        info: dict[str, Any] = {
            "alive": self.alive.copy(),
            "terminations": self._views["terminations"].copy(),
            "truncations": self._views["truncations"].copy(),
            "final_obs": self._views["final_obs"].copy(),
            "agent_infos": list(self.last_infos),
        }
        if final_states:
            info["final_state"] = final_states
        return self._views["obs"].copy(), self._views["reward"].copy(), terminated, truncated, info

    def state(self) -> np.ndarray:
        """The envs' global states [B, S]."""
        for conn in self._conns.values():
            conn.send(("state", None))
        parts = {k: self._receive(k) for k in self._conns}
        if self._local is not None:
            parts[0] = self._local.state()
        return np.concatenate([parts[k] for k in range(len(self.blocks))])

    def close(self) -> None:
        """Stop the workers and free the shared memory (also on a dead worker)."""
        if getattr(self, "closed", True):
            return
        self.closed = True
        for k, conn in self._conns.items():
            try:
                if self._processes[k].is_alive():
                    conn.send(("close", None))
                    self._receive(k)
            except (EnvWorkerError, OSError, EOFError):
                pass
        if self._local is not None:
            self._local.close()
        for process in self._processes.values():
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
        for buffer in self._buffers.values():
            buffer.close()
            buffer.unlink()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    # ------------------------------------------------------------------ internals
    def _stop(self) -> None:
        """End the workers of a construction that failed (no shared memory exists yet)."""
        for process in self._processes.values():
            process.terminate()
            process.join(timeout=5)
        if self._local is not None:
            self._local.close()

    def _receive(self, k: int, expect: str = "ok") -> Any:
        """Worker k's answer; EnvWorkerError naming the worker where it died or its env raised."""
        conn, process = self._conns[k], self._processes[k]
        lo, hi = self.blocks[k]
        try:
            message = conn.recv()
        except (EOFError, ConnectionResetError):  # the worker ended, closing its end: its exit code says how
            process.join(timeout=5)
            raise EnvWorkerError(
                f"env worker {k} (envs {lo}-{hi - 1}) died with exit code {process.exitcode}"
            ) from None
        if message[0] == "error":
            raise EnvWorkerError(f"env worker {k} (envs {lo}-{hi - 1}): {message[1]}\n{message[2]}")
        if message[0] != expect:
            raise EnvWorkerError(f"env worker {k}: expected {expect!r}, got {message[0]!r}")
        return message[1]
