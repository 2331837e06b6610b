"""Aggregate statistics over training seeds with rliable (Agarwal et al. 2021): interquartile
mean, mean and median with 95% stratified-bootstrap confidence intervals, probability of
improvement, performance profiles and IQM sample-efficiency curves.

Score matrices are [runs, tasks]: one row per training seed, one column per task; the
stratified bootstrap resamples runs within each task.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

BOOTSTRAP_REPS = 2000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95% confidence interval."""

    value: float
    low: float
    high: float

    def text(self, digits: int = 3) -> str:
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def _rliable():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # arch's import-time deprecation notices
        from rliable import library, metrics
    return library, metrics


def _check(scores: np.ndarray, what: str) -> np.ndarray:
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    if scores.ndim != 2 or scores.shape[0] == 0:
        raise ValueError(f"{what}: expected scores [runs, tasks] with at least one run, got shape {scores.shape}")
    if not np.isfinite(scores).all():
        raise ValueError(f"{what}: scores contain NaN or inf")
    return scores


def _intervals(
    scores: dict[str, np.ndarray], func: Callable[..., np.ndarray], reps: int, seed: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    library, _ = _rliable()
    # rliable's stratified resampling draws from numpy's global generator (np.random.choice),
    # whatever random_state says: seed that too, and put it back, so a report is reproducible.
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # arch: RandomState is deprecated in favour of Generator
            return library.get_interval_estimates(
                scores, func, reps=reps, confidence_interval_size=CONFIDENCE, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(state)


def aggregate(scores: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, Estimate]:
    """IQM, mean and median of `scores` [runs, tasks] (or [runs]) with 95% stratified-bootstrap CIs.
    The median is that of all run-task scores (for one task: the median seed), not rliable's
    median of per-task means, which for one task would be the mean again."""
    _, metrics = _rliable()
    matrix = _check(scores, "aggregate")
    names = ("iqm", "mean", "median")

    def func(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), np.median(x)])

    points, intervals = _intervals({"m": matrix}, func, reps, seed)
    return {
        name: Estimate(float(points["m"][i]), float(intervals["m"][0, i]), float(intervals["m"][1, i]))
        for i, name in enumerate(names)
    }


def probability_of_improvement(x: np.ndarray, y: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> Estimate:
    """P(X > Y): the probability that a run of X beats a run of Y on a random task (Mann-Whitney),
    with its 95% stratified-bootstrap CI; x and y are [runs, tasks] (runs may differ in number)."""
    _, metrics = _rliable()
    x, y = _check(x, "probability_of_improvement x"), _check(y, "probability_of_improvement y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"probability_of_improvement: {x.shape[1]} tasks against {y.shape[1]}")

    def improvement(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([metrics.probability_of_improvement(a, b)])

    points, intervals = _intervals({"xy": [x, y]}, improvement, reps, seed)  # type: ignore[dict-item]
    return Estimate(float(points["xy"][0]), float(intervals["xy"][0, 0]), float(intervals["xy"][1, 0]))


def iqm_curve(scores: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> list[Estimate]:
    """IQM with its 95% CI at each point of `scores` [runs, tasks, points] (or [runs, points])."""
    _, metrics = _rliable()
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 2:
        scores = scores[:, None, :]
    if scores.ndim != 3 or not np.isfinite(scores).all():
        raise ValueError(f"iqm_curve: expected finite scores [runs, tasks, points], got shape {scores.shape}")

    def func(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x[..., p]) for p in range(x.shape[-1])])

    points, intervals = _intervals({"m": scores}, func, reps, seed)
    return [
        Estimate(float(points["m"][p]), float(intervals["m"][0, p]), float(intervals["m"][1, p]))
        for p in range(scores.shape[-1])
    ]


def performance_profile(
    scores: dict[str, np.ndarray], taus: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable's score-distribution profiles: per method, the fraction of runs with score > tau
    [len(taus)] and its 95% CI [2, len(taus)]."""
    library, _ = _rliable()
    checked = {name: _check(s, f"performance_profile {name}") for name, s in scores.items()}
    state = np.random.get_state()
    np.random.seed(seed)  # rliable draws its bootstrap for profiles from the global generator
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            return library.create_performance_profile(checked, taus, reps=reps, confidence_interval_size=CONFIDENCE)
    finally:
        np.random.set_state(state)
