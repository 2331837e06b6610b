"""Scores on any return scale: a task's returns normalised so that random option choice is 0
and the best baseline is 1 (as human-normalised Atari scores), from the baselines' run folders
(options-rl baselines) among the task's runs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from options_rl.zoo.runs.records import RunRecord
from options_rl.zoo.training.baselines import RANDOM_CHOICE


@dataclass(frozen=True)
class Normaliser:
    """score -> (score - random) / (best - random).

    Attributes:
        random: random option choice's mean test return.
        best: the best baseline's.
        best_name: which baseline that is.
    """

    random: float
    best: float
    best_name: str

    def __call__(self, scores: np.ndarray) -> np.ndarray:
        return (np.asarray(scores, dtype=np.float64) - self.random) / (self.best - self.random)

    def inverse(self, normalised: np.ndarray) -> np.ndarray:
        """normalised score -> the return it stands for (the inverse of calling it)."""
        return np.asarray(normalised, dtype=np.float64) * (self.best - self.random) + self.random

    def text(self) -> str:
        """How the scores were normalised, for the table's caption."""
        return f"normalised: {RANDOM_CHOICE} {self.random:.3f} = 0, {self.best_name} {self.best:.3f} = 1"


def task_normaliser(runs: list[RunRecord]) -> Normaliser | None:
    """The normaliser of a task's runs: None without random choice and another baseline among
    them, or where no baseline beats random choice."""
    scores = {r.method: r.score_at(0) for r in runs if r.baseline}
    random = scores.pop(RANDOM_CHOICE, None)
    known = {m: s for m, s in scores.items() if s is not None}
    if random is None or not known:
        return None
    best_name = max(known, key=lambda m: known[m])
    if known[best_name] <= random:
        return None
    return Normaliser(random, known[best_name], best_name)
