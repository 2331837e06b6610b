"""Baselines for any env and skill library, in the same semi-MDP and on the same starts as the
learned selectors: random option choice, each option for everyone, the best fixed assignment of
options to agents, and the scripted teams a domain provides.

The best fixed assignment is searched on validation starts and reported on the test starts:
exhaustively over the K^N assignments where they fit the budget, else by coordinate search
(from the best "everyone runs option k", each agent in turn takes its best option with the
others fixed, until a round changes nothing or the budget is spent). Where an assigned option
may not start (its initiation set), the agent takes the lowest-index option that may.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from options_rl.wrappers import BatchedOptionRunner, DecisionPoint

# (decision point, runner) -> choices [B, N] option indices (read only where agents decide)
Chooser = Callable[[DecisionPoint, BatchedOptionRunner], np.ndarray]
RANDOM_CHOICE = "random_choice"


@dataclass
class BaselineResult:
    """One baseline: its name (the method in reports), what it is, and its returns.

    Attributes:
        name: the method name reports use.
        description: one line for tables.
        test_returns: [n_test] team returns on the held-out test starts.
        assignment: option names by agent, for fixed assignments.
        validation_mean: the mean return on the validation starts, where it was chosen on them.
    """

    name: str
    description: str
    test_returns: np.ndarray
    assignment: list[str] | None = None
    validation_mean: float | None = None


def allowed_or_first(choices: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """choices [B, N], where a choice may not start (mask [B, N, K] False) the lowest-index
    option that may (option 0 where none may, which the runner then refuses by name)."""
    if mask is None:
        return choices
    ok = np.take_along_axis(mask, choices[..., None], axis=-1)[..., 0]
    return np.where(ok, choices, mask.argmax(axis=-1))


def fixed_chooser(assignment: Sequence[int]) -> Chooser:
    """Agent i always runs option assignment[i] (within the initiation sets)."""
    fixed = np.asarray(assignment, dtype=np.int64)

    def choose(point: DecisionPoint, runner: BatchedOptionRunner) -> np.ndarray:
        choices = np.broadcast_to(fixed, point.needs_decision.shape).copy()
        return allowed_or_first(choices, runner.initiation_mask(point.obs))

    return choose


def random_chooser(seed: int) -> Chooser:
    """Uniform choice among the options that may start, from its own generator."""
    rng = np.random.default_rng(seed)

    def choose(point: DecisionPoint, runner: BatchedOptionRunner) -> np.ndarray:
        mask = runner.initiation_mask(point.obs)
        shape = (*point.needs_decision.shape, runner.n_options)
        scores = rng.random(shape)
        if mask is not None:
            scores = np.where(mask, scores, -1.0)
        return scores.argmax(axis=-1)

    return choose


def play(runners: Sequence[BatchedOptionRunner], choose: Chooser, seed: int) -> np.ndarray:
    """Team returns [sum of the runners' envs] of `choose`; runner c starts from seed + c (the
    selectors' test protocol)."""
    returns = []
    for c, runner in enumerate(runners):
        point = runner.reset(seed=seed + c)
        while not point.done.all():
            point = runner.step(choose(point, runner))
        returns.append(point.episode_return)
    return np.concatenate(returns)


def best_fixed_assignment(
    value: Callable[[tuple[int, ...]], float], candidates: Sequence[Sequence[int]], budget: int
) -> tuple[tuple[int, ...], float, str, int]:
    """The assignment (option per agent) of the highest value.

    Args:
        value: assignment -> its mean return on the validation starts.
        candidates: [N] the options each agent may be assigned (all K, or its group's).
        budget: the most assignments to evaluate.

    Returns:
        (assignment, its value, "exhaustive" or "coordinate search", assignments evaluated).
    """
    widest = max(len(c) for c in candidates)
    if budget < widest:
        raise ValueError(f"--budget {budget}: must be at least the number of options ({widest})")
    seen: dict[tuple[int, ...], float] = {}

    def score(assignment: tuple[int, ...]) -> float:
        if assignment not in seen:
            seen[assignment] = value(assignment)
        return seen[assignment]

    if int(np.prod([len(c) for c in candidates])) <= budget:
        best = max(itertools.product(*candidates), key=score)
        return best, seen[best], "exhaustive", len(seen)
    # start from "everyone runs their j-th option", the best j
    best = max((tuple(c[min(j, len(c) - 1)] for c in candidates) for j in range(widest)), key=score)
    improved = True
    while improved and len(seen) < budget:
        improved = False
        for agent, options in enumerate(candidates):
            for k in options:
                if len(seen) >= budget:
                    break
                candidate = best[:agent] + (k,) + best[agent + 1 :]
                if score(candidate) > score(best):
                    best, improved = candidate, True
    return best, seen[best], "coordinate search", len(seen)


def assignable_options(runners: Sequence[BatchedOptionRunner], seed: int) -> list[list[int]]:
    """[N] the options each agent may start at the first decision of some start (every option
    where none has an initiation set; an agent group's own options where agents form groups)."""
    runner = runners[0]
    if not runner.has_initiation_sets:
        return [list(range(runner.n_options)) for _ in range(runner.n_agents)]
    allowed = np.zeros((runner.n_agents, runner.n_options), dtype=bool)
    for c, each in enumerate(runners):
        point = each.reset(seed=seed + c)
        allowed |= np.asarray(each.initiation_mask(point.obs)).any(axis=0)
    return [np.flatnonzero(row).tolist() or [0] for row in allowed]


def compute_baselines(
    spec: Any,
    library: Any,
    make_runners: Callable[[int], list[BatchedOptionRunner]],
    n_test: int,
    n_validation: int,
    budget: int,
    seeds: tuple[int, int],
) -> list[BaselineResult]:
    """Every baseline of an env and library.

    Args:
        spec: the env (EnvSpec: its agents and its domain's scripted teams).
        library: the K options.
        make_runners: n -> runners holding n envs in all (the selectors' test protocol).
        n_test: episodes on the held-out test starts.
        n_validation: episodes on the validation starts, where the fixed assignment is chosen.
        budget: the most assignments the search evaluates.
        seeds: (the test starts' seed, the validation starts' seed).

    Returns:
        random choice first, then each option for everyone, the best fixed assignment and the
        domain's scripted teams.
    """
    test_seed, validation_seed = seeds
    names = list(library.names)
    grouped = any(getattr(o, "group", None) is not None for o in library)
    test_runners, validation_runners = make_runners(n_test), make_runners(n_validation)
    candidates = assignable_options(validation_runners, validation_seed)
    results = [
        BaselineResult(
            RANDOM_CHOICE,
            "random option choice (uniform over the options that may start)",
            play(test_runners, random_chooser(test_seed), test_seed),
        )
    ]
    for k, name in enumerate(names):
        assignment = [k if k in c else c[0] for c in candidates]  # in its group, else the first of its own
        results.append(
            BaselineResult(
                f"everyone_{name}",
                f"every agent runs {name}" + (" (where it may start; else its first option)" if grouped else ""),
                play(test_runners, fixed_chooser(assignment), test_seed),
                [names[j] for j in assignment],
            )
        )

    def validation_value(assignment: tuple[int, ...]) -> float:
        return float(play(validation_runners, fixed_chooser(assignment), validation_seed).mean())

    best, value, how, evaluated = best_fixed_assignment(validation_value, candidates, budget)
    results.append(
        BaselineResult(
            "best_fixed_assignment",
            f"best fixed assignment ({how} over {evaluated} on the validation starts): "
            + ", ".join(names[k] for k in best),
            play(test_runners, fixed_chooser(best), test_seed),
            [names[k] for k in best],
            value,
        )
    )
    for name, (description, choose) in spec.scripted_teams(library).items():
        results.append(BaselineResult(name, description, play(test_runners, choose, test_seed)))
    return results
