"""Greedy returns at points of training, kept in one npz (SB3's EvalCallback layout:
`timesteps` [K] episodes done, `results` [K, n] returns), rewritten atomically at each point."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from options_rl.common_io import atomic_write_bytes


class EvaluationLog:
    """The evaluations of one run in `path` (None: kept in memory only); `extra` arrays (e.g. the
    starts' seed) are stored beside them."""

    def __init__(self, path: Path | None, extra: dict[str, np.ndarray] | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.extra = dict(extra or {})
        self.episodes: list[int] = []
        self.results: list[np.ndarray] = []

    def add(self, episodes: int, returns: np.ndarray) -> float:
        """Record the returns [n] at `episodes` done, write the file; returns their mean."""
        self.episodes.append(int(episodes))
        self.results.append(np.asarray(returns, dtype=np.float64))
        if self.path is None:
            return self.last_mean
        buffer = io.BytesIO()
        arrays = {"timesteps": np.asarray(self.episodes), "results": np.stack(self.results), **self.extra}
        np.savez(buffer, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as its options
        atomic_write_bytes(self.path, buffer.getvalue())
        return float(self.results[-1].mean())

    def restore(self, episodes_done: int) -> None:
        """Continue the file of an interrupted run: keep its evaluations up to `episodes_done`."""
        if self.path is None:
            raise ValueError("an in-memory evaluation log has no file to continue")
        timesteps, results = read_evaluations(self.path)
        keep = timesteps <= episodes_done
        self.episodes = timesteps[keep].tolist()
        self.results = list(results[keep])

    @property
    def last_episodes(self) -> int | None:
        return self.episodes[-1] if self.episodes else None

    @property
    def last_mean(self) -> float:
        return float(self.results[-1].mean())

    def means(self) -> dict[int, float]:
        """{episodes done: mean return}."""
        return {e: float(r.mean()) for e, r in zip(self.episodes, self.results)}


def read_evaluations(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps [K], results [K, n]) of an evaluation file; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing")
    try:
        with np.load(path, allow_pickle=False) as ev:
            return np.asarray(ev["timesteps"]), np.asarray(ev["results"])
    except Exception as err:  # numpy raises several types for a damaged npz
        raise ValueError(f"{path} is corrupt or not an evaluation file ({type(err).__name__}: {err})") from err
