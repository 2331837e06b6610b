"""Compact checkpoints: the replay buffers' observations rebuilt by replaying their episodes.

Where the env's episodes depend on their reset seed and the actions alone (the runner's
`replayable`), the observations in the replay buffers (most of a checkpoint's bytes) follow
from what the selector chose in each batch: every batch is reset from a seed derived from its
index, and the options are deterministic. A `ReplayLog` keeps, for each batch whose rows the
buffers still hold, its index, its choices, the rows it added to each buffer and a digest of
its observations. A checkpoint then stores the log and the buffers' other fields; loading
replays the batches into the buffers (`replay_into`), checks every batch against its digest,
and puts the stored fields back over the replayed ones (lambda returns, priorities and
leniency depended on the networks of their time).
"""

from __future__ import annotations

import hashlib
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from options_rl.learners.collector import CollectedBatch, SemiMDPCollector

PREFIX = "replay_log/"
DIGEST_BYTES = 8


def observation_digest(batch: CollectedBatch) -> np.ndarray:
    """8 bytes (blake2b) of a batch's observation arrays (agents', next, team's and states) [8]."""
    h = hashlib.blake2b(digest_size=DIGEST_BYTES)
    arrays = [batch.agents.observations, batch.agents.next_observations]
    if batch.team is not None:
        arrays += [batch.team.observations, batch.team.states]
    for array in arrays:
        h.update(np.ascontiguousarray(array).reshape(-1).view(np.uint8).data)  # the bytes, not a copy
    return np.frombuffer(h.digest(), dtype=np.uint8).copy()


@dataclass(frozen=True)
class LoggedBatch:
    """One batch: its index (its reset seed derives from it), its choices [C], the rows it added
    to each buffer [K] and its observations' digest [8]."""

    index: int
    choices: np.ndarray
    rows: np.ndarray
    digest: np.ndarray


class ReplayLog:
    """The batches (oldest first) whose rows K ring buffers of the given capacities still hold;
    a batch is dropped once the newer ones have refilled every buffer."""

    def __init__(self, capacities: Sequence[int]) -> None:
        self.capacities = np.asarray(capacities, dtype=np.int64)
        self.batches: deque[LoggedBatch] = deque()
        self.total_rows = np.zeros(len(self.capacities), dtype=np.int64)  # over the logged batches

    def append(self, index: int, choices: np.ndarray, rows: np.ndarray, digest: np.ndarray) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        if rows.shape != self.capacities.shape:
            raise ValueError(f"rows: expected one count per buffer {self.capacities.shape}, got {rows.shape}")
        self.batches.append(LoggedBatch(int(index), np.asarray(choices, dtype=np.int64), rows, digest))
        self.total_rows += rows
        while len(self.batches) > 1 and (self.total_rows - self.batches[0].rows >= self.capacities).all():
            self.total_rows -= self.batches.popleft().rows

    def covers(self, buffers: Sequence[Any]) -> bool:
        """Whether replaying the log rebuilds every row the buffers hold: from the first batch
        while a buffer has not wrapped, else at least a capacity's worth of rows."""
        return all(
            (total >= b.buffer_size) if b.full else (total == b.pos) for b, total in zip(buffers, self.total_rows)
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The log as checkpoint arrays (choices as int16 where every option index fits)."""
        choices = np.concatenate([b.choices for b in self.batches]) if self.batches else np.zeros(0, np.int64)
        small = choices.size == 0 or int(choices.max()) < np.iinfo(np.int16).max
        return {
            PREFIX + "indices": np.array([b.index for b in self.batches], dtype=np.int64),
            PREFIX + "choice_counts": np.array([len(b.choices) for b in self.batches], dtype=np.int64),
            PREFIX + "choices": choices.astype(np.int16 if small else np.int64),
            PREFIX + "rows": np.array([b.rows for b in self.batches], dtype=np.int64).reshape(-1, len(self.capacities)),
            PREFIX + "digests": np.array([b.digest for b in self.batches], dtype=np.uint8).reshape(-1, DIGEST_BYTES),
        }

    @classmethod
    def from_arrays(cls, capacities: Sequence[int], arrays: dict[str, np.ndarray]) -> ReplayLog:
        """Inverse of `arrays`; every shape is checked."""
        missing = [k for k in ("indices", "choice_counts", "choices", "rows", "digests") if PREFIX + k not in arrays]
        if missing:
            raise ValueError(f"replay log: arrays {missing} are missing from the checkpoint")
        indices, counts, choices = (arrays[PREFIX + k] for k in ("indices", "choice_counts", "choices"))
        rows, digests = arrays[PREFIX + "rows"], arrays[PREFIX + "digests"]
        n = len(indices)
        log = cls(capacities)
        if counts.shape != (n,) or rows.shape != (n, len(log.capacities)) or digests.shape != (n, DIGEST_BYTES):
            raise ValueError(
                f"replay log: {n} batches with counts {counts.shape}, rows {rows.shape} (expected "
                f"{(n, len(log.capacities))}) and digests {digests.shape}"
            )
        if int(counts.sum()) != len(choices) or (counts < 0).any():
            raise ValueError(f"replay log: the counts add up to {int(counts.sum())}, there are {len(choices)} choices")
        starts = np.concatenate([[0], np.cumsum(counts)])
        for k in range(n):
            batch = LoggedBatch(
                int(indices[k]), choices[starts[k] : starts[k + 1]].astype(np.int64), rows[k], digests[k]
            )
            log.batches.append(batch)
            log.total_rows += batch.rows
        return log


def replay_into(learner: Any, collector: SemiMDPCollector, log: ReplayLog, batch_seed: Callable[[int], int]) -> None:
    """Rebuild `learner`'s buffers (already restored from the stored fields, positions included)
    by replaying the logged batches into them from where they were first written; refuses a
    batch whose observations differ from those trained on."""
    buffers = learner.ring_buffers()
    if not log.covers(buffers):
        held = [b.size() for b in buffers]
        raise ValueError(f"replay log: its batches add {log.total_rows.tolist()} rows, the buffers hold {held}")
    for buffer, total in zip(buffers, log.total_rows):
        buffer.pos = int((buffer.pos - total) % buffer.buffer_size)

    def no_bootstrap(agents: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        return np.zeros(len(agents))  # lambda returns are stored; only the observations are replayed

    for logged in log.batches:
        try:
            batch = collector.replay(batch_seed(logged.index), logged.choices, no_bootstrap)
        except ValueError as err:
            raise not_replayed(logged.index, str(err)) from None
        rows = learner.rows_stored(batch.agents, batch.team)
        if not np.array_equal(rows, logged.rows) or not np.array_equal(observation_digest(batch), logged.digest):
            raise not_replayed(logged.index, "other observations")
        learner.store(batch.agents, batch.team)


def not_replayed(index: int, what: str) -> ValueError:
    return ValueError(
        f"replay log: batch {index} replays to other episodes than it was trained on ({what}): the env, "
        "its settings or the decision timing differ from the run's, or its episodes do not depend on the "
        "reset seed and the actions alone; this checkpoint cannot be restored here"
    )
