"""Optuna's parts of the zoo's hyperparameter search (the command is options-rl optimize): the
search space, sampling, samplers and pruners, the storage several processes share, stale
trials, and the staged objective that trains a trial's seeds through the job runner."""

from __future__ import annotations

import copy
import os
import socket
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from options_rl.zoo.runs.hyperparams import apply_overrides
from options_rl.zoo.sweeps.runner import JobRunner

SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "halving", "none")
TRIAL_SEED_BASE = 100_000  # trial t trains seeds TRIAL_SEED_BASE + 10 t + k: never a reporting seed


def load_search_space(algo: str, path: Path | None = None) -> dict[str, dict[str, Any]]:
    text = (
        Path(path).read_text()
        if path is not None
        else resources.files("options_rl.zoo").joinpath("hyperparams", "search_spaces.yml").read_text()
    )
    spaces = yaml.safe_load(text) or {}
    if algo not in spaces:
        raise ValueError(f"no search space for {algo!r} (found: {list(spaces)})")
    for key, spec in spaces[algo].items():
        if not isinstance(spec, dict) or spec.get("type") not in ("float", "int", "categorical"):
            raise ValueError(f"search space {algo}.{key}={spec!r}: needs type float, int or categorical")
    return spaces[algo]


def sample(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """{dotted key: value} drawn by the trial from the search space."""
    params = {}
    for key, spec in space.items():
        if spec["type"] == "float":
            params[key] = trial.suggest_float(key, spec["low"], spec["high"], log=spec.get("log", False))
        elif spec["type"] == "int":
            params[key] = trial.suggest_int(key, spec["low"], spec["high"], log=spec.get("log", False))
        else:
            params[key] = trial.suggest_categorical(key, spec["choices"])
    return params


def with_params(base: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    return apply_overrides(
        copy.deepcopy(base), [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip()}" for k, v in params.items()]
    )


def make_sampler(name: str, seed: int | None, n_startup_trials: int = 5) -> Any:
    import optuna

    if name == "tpe":
        return optuna.samplers.TPESampler(n_startup_trials=n_startup_trials, seed=seed, multivariate=True)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    raise ValueError(f"--sampler {name!r}: must be one of {SAMPLERS}")


def make_pruner(name: str, n_evaluations: int, n_startup_trials: int = 5) -> Any:
    import optuna

    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials, n_warmup_steps=n_evaluations // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"--pruner {name!r}: must be one of {PRUNERS}")


def make_storage(storage: str | None) -> Any:
    """None (in memory), an RDB URL, or a *.log path: Optuna's JournalStorage on a file."""
    if storage is None or "://" in storage:
        return storage
    if not storage.endswith(".log"):
        raise ValueError(f"--storage {storage!r}: give an RDB URL (sqlite:///study.db) or a *.log file path")
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(storage))


def trial_owner() -> str:
    """'host:pid' of this process: where a running trial lives."""
    return f"{socket.gethostname()}:{os.getpid()}"


def owner_is_dead(owner: Any) -> bool:
    """Whether a trial's 'host:pid' owner is a process of this host that no longer runs (owners
    on other hosts cannot be checked from here, and count as alive)."""
    if not isinstance(owner, str) or owner.count(":") != 1:
        return False
    host, _, pid = owner.partition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def fail_stale_trials(study: Any) -> list[int]:
    """Mark FAIL the RUNNING trials whose process died (a SIGKILL leaves them RUNNING forever in a
    JournalStorage, which has no heartbeat) and queue their parameters again; returns their numbers."""
    import optuna

    stale = [
        t
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
        if owner_is_dead(t.user_attrs.get("owner"))
    ]
    for trial in stale:
        study._storage.set_trial_user_attr(trial._trial_id, "stale", True)
        study._storage.set_trial_state_values(trial._trial_id, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(dict(trial.params), user_attrs={"retry_of": trial.number}, skip_if_exists=False)
    return [t.number for t in stale]


def staged_objective(evaluate_stage: Callable[[int, int], float], budgets: list[int]) -> Callable[[Any], float]:
    """An Optuna objective that calls evaluate_stage(trial_number, budget) at each budget,
    reports the value and prunes where the pruner says so; its value is the last stage's."""
    import optuna

    def objective(trial: Any) -> float:
        trial.set_user_attr("owner", trial_owner())  # so a later process can tell that it died
        value = float("nan")
        for budget in budgets:
            value = evaluate_stage(trial, budget)
            trial.report(value, step=budget)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return value

    return objective


class SelectorTrials:
    """Trains a trial's seeds in stages through the job runner; the value of a stage is the mean
    greedy reward on the seeds' validation starts at that budget."""

    def __init__(
        self,
        base: dict[str, Any],
        space: dict[str, dict[str, Any]],
        skills: str,
        env_id: str,
        folder: Path,
        n_seeds: int,
        runner: JobRunner,
    ) -> None:
        self.base, self.space, self.skills, self.env_id = base, space, skills, env_id
        self.folder, self.n_seeds, self.runner = folder, n_seeds, runner

    def __call__(self, trial: Any, budget: int) -> float:
        from options_rl.zoo.training.selector_jobs import selector_job
        from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

        params = sample(trial, self.space)  # the same values at every stage: Optuna repeats a trial's suggestions
        hp = SelectorRunHyperparams.from_dict(with_params(self.base, params))
        jobs = []
        for k in range(self.n_seeds):
            seed = TRIAL_SEED_BASE + 10 * trial.number + k
            run_dir = self.folder / f"trial_{trial.number}" / f"seed_{seed}"
            run_dir.mkdir(parents=True, exist_ok=True)
            job = selector_job(run_dir, self.skills, hp, seed, method=f"trial {trial.number}", env_id=self.env_id)
            jobs.append(job.with_kwargs(resume=True, stop_at=budget))
        report = self.runner.run(jobs)
        if report.interrupted:
            raise KeyboardInterrupt
        scores = []
        for r in report.results:
            at = [e for e in r["evaluations"] if budget <= e < budget + r["episodes_per_batch"]]
            if not at:
                raise ValueError(
                    f"trial {trial.number}: no evaluation at {budget} episodes; make the stage budgets "
                    f"multiples of eval_every"
                )
            scores.append(r["evaluations"][min(at)])
        return float(sum(scores) / len(scores))
