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

from options_rl.learners.data.collector import CollectedBatch, SemiMDPCollector

PREFIX = "replay_log/"
DIGEST_BYTES = 8


# How a batch's observations are digested: logs written before the "kind" array existed hold
# blake2b digests; new logs use sha256 (truncated), which CPUs with SHA extensions compute about
# twice as fast. A log keeps its kind when a resumed run appends to it.
DIGESTS = {"blake2b": 0, "sha256": 1}
NEW_DIGEST = "sha256"


def observation_digest(batch: CollectedBatch, kind: str = NEW_DIGEST) -> np.ndarray:
    """8 bytes of a batch's observation arrays (agents', next, team's and states) [8], by `kind`
    (one of DIGESTS)."""
    if kind == "blake2b":
        h: Any = hashlib.blake2b(digest_size=DIGEST_BYTES)
    elif kind == "sha256":
        h = hashlib.sha256()
    else:
        raise ValueError(f"observation_digest: kind={kind!r} must be one of {sorted(DIGESTS)}")
    arrays = [batch.agents.observations, batch.agents.next_observations]
    if batch.team is not None:
        arrays += [batch.team.observations, batch.team.states]
    for array in arrays:
        h.update(np.ascontiguousarray(array).reshape(-1).view(np.uint8).data)  # the bytes, not a copy
    return np.frombuffer(h.digest()[:DIGEST_BYTES], dtype=np.uint8).copy()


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

    def __init__(self, capacities: Sequence[int], digest_kind: str = NEW_DIGEST) -> None:
        if digest_kind not in DIGESTS:
            raise ValueError(f"ReplayLog: digest_kind={digest_kind!r} must be one of {sorted(DIGESTS)}")
        self.digest_kind = digest_kind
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
            PREFIX + "digest_kind": np.array([DIGESTS[self.digest_kind]], dtype=np.int64),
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
        log = cls(capacities, digest_kind_of(arrays))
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


def digest_kind_of(arrays: dict[str, np.ndarray]) -> str:
    """The digest kind a checkpoint's log was written with (blake2b where it names none)."""
    stored = arrays.get(PREFIX + "digest_kind")
    if stored is None:
        return "blake2b"
    kinds = {code: name for name, code in DIGESTS.items()}
    if stored.shape != (1,) or int(stored[0]) not in kinds:
        raise ValueError(f"replay log: digest kind {stored.tolist()} is not one of {sorted(kinds)}")
    return kinds[int(stored[0])]


def _no_bootstrap(agents: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
    return np.zeros(len(agents))  # lambda returns are stored; only the observations are replayed


def _no_team_bootstrap(obs: np.ndarray, alive: np.ndarray, states: np.ndarray) -> np.ndarray:
    return np.zeros(len(obs))  # the team's returns are stored too


def replays_as_logged(
    learner: Any, collector: SemiMDPCollector, logged: LoggedBatch, digest_kind: str, batch_seed: Callable[[int], int]
) -> CollectedBatch | None:
    """The batch `logged` replays to, if it has the rows and the observations that were
    trained on; None where it does not (or the replay is refused)."""
    try:
        batch = collector.replay(batch_seed(logged.index), logged.choices, _no_bootstrap, _no_team_bootstrap)
    except ValueError:
        return None
    rows = learner.rows_stored(batch.agents, batch.team)
    if not np.array_equal(rows, logged.rows) or not np.array_equal(
        observation_digest(batch, digest_kind), logged.digest
    ):
        return None
    return batch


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
    for logged in log.batches:
        batch = replays_as_logged(learner, collector, logged, log.digest_kind, batch_seed)
        if batch is None:
            raise not_replayed(logged.index)
        learner.store(batch.agents, batch.team)


def not_replayed(index: int) -> ValueError:
    return ValueError(
        f"replay log: batch {index} replays to other episodes than it was trained on: this compact "
        "checkpoint rebuilds its replay buffers by replaying episodes, and here they come out different "
        "(another CPU or library version, or other env settings or decision timing than the run's). "
        "Its networks still load (the run's model file acts and evaluates); its training resumes on the "
        "machine that wrote it, which verified the replay when it wrote the checkpoint"
    )
