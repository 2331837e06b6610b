"""Wiring of option selectors to an env (the rovers by default): runners, one seed's run on disk.

A run folder holds config.yml, command.txt, progress.csv, evaluations.npz, model.zip and the
checkpoint (checkpoint.json naming its files). The folder is locked while a process trains in
it; SIGINT and SIGTERM write a checkpoint and stop; `resume` continues from the newest
complete checkpoint and refuses one made with other settings.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.logger import KVWriter, Logger, TensorBoardOutputFormat

from options_rl.common_io import atomic_write_text, remove_stale_temp_files
from options_rl.config_utils import dataclass_from_dict
from options_rl.learners import NonFiniteTrainingError, OptionSelectors, SelectorConfig
from options_rl.learners.persistence import has_checkpoint
from options_rl.options import OptionLibrary
from options_rl.validation import bytes_text, check_choice, check_int
from options_rl.wrappers import BatchedOptionRunner
from options_rl.wrappers.decision_points import DECISION_MODES
from zoo.csv_log import AppendingCSVOutputFormat
from zoo.env_registry import DEFAULT_ENV_ID, EnvSpec
from zoo.evaluation_log import EvaluationLog
from zoo.jobs import Job, one_core
from zoo.progress import progress_bar
from zoo.run_dirs import RunLock, write_run_metadata

EVALUATION_SEED_BASE = 10_000  # validation starts of seed s: the seed stream 10_000 + s
# Test starts: one fixed seed, the same for every method and training seed, so that runs are
# compared on the same held-out start states; validation (10_000 + s, s < MAX_SEED) and the
# training batches (SeedSequence([s, batch]) hashes) never use it.
TEST_STARTS_SEED = 987_654_321
MAX_SEED = 1_000_000
MAX_EPISODES = 100_000_000


@dataclass(frozen=True)
class SelectorRunHyperparams:
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_episodes: int = 15000
    decision_mode: str = "fixed"
    decision_period: int | None = None  # fixed mode: steps between decisions (None: the options' max_steps)
    eval_every: int = 500
    n_eval_episodes: int = 200
    n_test_episodes: int = 1000  # test episodes on the held-out TEST_STARTS_SEED starts
    test_every: int = 1000  # episodes between tests (for sample-efficiency curves); the last one is the final test
    checkpoint_every: int = 2500
    selector: SelectorConfig = SelectorConfig()

    def __post_init__(self) -> None:
        def label(name: str) -> str:
            return f"selector hyperparameter {name}"

        if self.decision_period is not None:
            object.__setattr__(self, "decision_period", check_int(label("decision_period"), self.decision_period, 1))
        check_choice(label("decision_mode"), self.decision_mode, DECISION_MODES)
        for name in (
            "n_episodes",
            "eval_every",
            "n_eval_episodes",
            "checkpoint_every",
            "n_test_episodes",
            "test_every",
        ):
            object.__setattr__(self, name, check_int(label(name), getattr(self, name), 1, MAX_EPISODES))
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"{label('env_kwargs')}={self.env_kwargs!r}: must be a mapping of the env's kwargs")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelectorRunHyperparams:
        if not isinstance(data, dict):
            raise ValueError(f"selector hyperparameters: expected a mapping, got {type(data).__name__}")
        data = dict(data)
        data["selector"] = SelectorConfig.from_dict(data.get("selector", {}))
        return dataclass_from_dict(cls, data, "selector hyperparameters")

    def to_dict(self) -> dict[str, Any]:
        return {
            **{f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "selector"},
            "selector": self.selector.to_dict(),
        }


def make_runner(
    spec: EnvSpec,
    library: OptionLibrary,
    decision_mode: str,
    n_envs: int,
    period: int | None = None,
    gamma: float = 1.0,
) -> BatchedOptionRunner:
    """The env's batched form running the library's options; in termination mode the domain's
    sync event (for the rovers: the sequence advanced) makes every agent of an env choose again."""
    return BatchedOptionRunner(
        spec.make_batched(n_envs),
        list(library),
        decision_mode=decision_mode,
        period=period,
        gamma=gamma,
        sync_event=spec.sync_event(),
    )


def changed_settings(saved: dict[str, Any], wanted: dict[str, Any], prefix: str = "") -> list[str]:
    """'key: saved -> wanted' for every leaf where two nested mappings differ."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += changed_settings(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out


class SelectorRun:
    """One seed's training run in a folder: progress.csv, evaluations.npz, model.zip, checkpoints."""

    def __init__(
        self,
        run_dir: Path,
        library_path: Path,
        hp: SelectorRunHyperparams,
        seed: int,
        env_id: str = DEFAULT_ENV_ID,
        tensorboard_log: str | Path | None = None,
        device: str = "cpu",
    ) -> None:
        """`tensorboard_log`: a folder for TensorBoard event files beside progress.csv (the run
        logs into a subfolder named after its run folder, as rl-baselines3-zoo does); `device`:
        where the learner's networks and batches live (cpu, cuda, auto)."""
        self.run_dir, self.hp, self.seed = Path(run_dir), hp, check_int("seed", seed, 0, MAX_SEED - 1)
        self.tensorboard_log = None if tensorboard_log is None else Path(tensorboard_log)
        self.spec = EnvSpec(env_id, hp.env_kwargs)
        self.library = self.spec.load_library(library_path)
        gamma = hp.selector.gamma
        runner = make_runner(
            self.spec, self.library, hp.decision_mode, hp.selector.n_parallel_episodes, hp.decision_period, gamma
        )
        self.eval_runner = make_runner(
            self.spec, self.library, hp.decision_mode, hp.n_eval_episodes, hp.decision_period, gamma
        )
        self.model = OptionSelectors(runner, hp.selector, seed=self.seed, device=device)
        self.validation = EvaluationLog(self.run_dir / "evaluations.npz")
        self.test_runners: list[BatchedOptionRunner] | None = None
        self.test = EvaluationLog(self.run_dir / "test.npz", extra={"starts_seed": np.array(TEST_STARTS_SEED)})
        self.stop_signal: int | None = None
        self.last_checkpoint_bytes = 0
        self.seconds_before = 0.0  # wall seconds of the earlier segments of a resumed run
        self.time_share = 1.0  # the run's share of the wall time (1 / S for S seeds trained together)
        self.segment_start = time.perf_counter()

    @property
    def stop_requested(self) -> bool:
        return self.stop_signal is not None

    def tensorboard_folder(self) -> Path:
        """tensorboard_log/<the run folder's path below the log folder, joined by '_'>."""
        assert self.tensorboard_log is not None
        parts = self.run_dir.resolve().parts
        name = "_".join(parts[-3:]) if self.run_dir.name.startswith("seed_") else self.run_dir.name
        return self.tensorboard_log / name

    def evaluate_now(self) -> float:
        """Greedy episodes on the run's validation starts, recorded in evaluations.npz."""
        rewards = self.model.evaluate(self.eval_runner, seed=EVALUATION_SEED_BASE + self.seed)
        return self.validation.add(self.model.episodes_done, rewards)

    def test_now(self) -> float:
        """Greedy returns [n_test_episodes] on the held-out test starts, recorded in test.npz."""
        if self.test_runners is None:  # built at the first test, then reused (each test resets them)
            self.test_runners = make_test_runners(self.spec, self.library, self.hp)
        return self.test.add(self.model.episodes_done, test_returns(self.model, self.test_runners))

    def checkpoint(self) -> None:
        seconds = self.seconds_before + self.time_share * (time.perf_counter() - self.segment_start)
        pointer = self.model.save_checkpoint(
            self.run_dir, metadata={"run": self.hp.to_dict(), "seed": self.seed, "seconds": seconds}
        )
        self.last_checkpoint_bytes = sum(pointer["bytes"].values())

    def resume(self) -> None:
        if not has_checkpoint(self.run_dir):
            raise FileNotFoundError(f"{self.run_dir} holds no checkpoint to resume from")
        metadata = self.model.load_checkpoint(self.run_dir)
        self.seconds_before = float(metadata.get("seconds", 0.0))
        saved_run = metadata.get("run", {})
        changed = changed_settings(
            {k: v for k, v in saved_run.items() if k != "n_episodes"},
            {k: v for k, v in self.hp.to_dict().items() if k != "n_episodes"},
        )
        if changed:
            raise ValueError(f"{self.run_dir}: the checkpoint was made with other settings ({'; '.join(changed)})")
        self.validation.restore(self.model.episodes_done)
        if self.test.path.is_file():
            self.test.restore(self.model.episodes_done)

    def train(self, progress: bool = True, resume: bool = False, stop_at: int | None = None) -> dict[str, Any]:
        """Train to hp.n_episodes (or until SIGINT / SIGTERM, after a checkpoint; or to `stop_at`
        episodes, after a checkpoint); the result has "interrupted" set to the signal's number
        when a signal stopped it, and "finished" False when it stopped before hp.n_episodes."""
        # Handlers first: a stop that arrives during the first evaluation or test is not lost.
        handlers = self._install_signal_handlers()
        try:
            with RunLock(self.run_dir):
                remove_stale_temp_files(self.run_dir)
                return self._train_locked(progress, resume, stop_at)
        finally:
            for signum, previous in handlers.items():
                signal.signal(signum, previous)

    def _train_locked(self, progress: bool, resume: bool, stop_at: int | None = None) -> dict[str, Any]:
        with one_core():
            session = self.begin(progress, resume, stop_at)
            try:
                self.model.learn(self.hp.n_episodes, callback=session.callback, logger=session.logger)
            except NonFiniteTrainingError as err:
                raise self.diverged(err) from err
            finally:
                session.close()
            return self.finish(session)

    def begin(self, progress: bool, resume: bool, stop_at: int | None = None) -> RunSession:
        """Resume (or evaluate and test the untrained model), open the run's logs and progress
        bar, and return the session whose callback runs after each batch: evaluations, tests,
        checkpoints, and the stop after a signal or at `stop_at`."""
        hp = self.hp
        if resume:
            self.resume()
        formats: list[KVWriter] = [
            AppendingCSVOutputFormat(
                str(self.run_dir / "progress.csv"), keep_until=self.model.episodes_done if resume else None
            )
        ]
        if self.tensorboard_log is not None:
            formats.append(TensorBoardOutputFormat(str(self.tensorboard_folder())))
        logger = Logger(str(self.run_dir), formats)
        bar = progress_bar(
            total=hp.n_episodes,
            initial=self.model.episodes_done,
            desc=f"selector seed {self.seed}",
            unit="ep",
            disable=not progress,
        )
        self.segment_start = start = time.perf_counter()
        if not resume:
            self.evaluate_now()
            self.test_now()
        per_batch = self.model.runner.n_envs

        def callback(model: OptionSelectors) -> bool:
            bar.update(per_batch)
            if model.episodes_done % hp.eval_every < per_batch:
                self.evaluate_now()
                bar.set_postfix(greedy=f"{self.validation.last_mean:.3f}")
            if model.episodes_done % hp.test_every < per_batch:
                self.test_now()
            staged = stop_at is not None and model.episodes_done >= stop_at and model.episodes_done < hp.n_episodes
            if model.episodes_done % hp.checkpoint_every < per_batch or self.stop_requested or staged:
                self.checkpoint()
                bar.set_postfix(
                    greedy=f"{self.validation.last_mean:.3f}", checkpoint=bytes_text(self.last_checkpoint_bytes)
                )
            return not (self.stop_requested or staged)

        return RunSession(callback, logger, bar, start)

    def diverged(self, err: NonFiniteTrainingError) -> NonFiniteTrainingError:
        """The error to raise when training diverged, after saving the last finite networks."""
        last = self.model.save(self.run_dir / "model_last_finite.zip") if self._finite() else None
        return NonFiniteTrainingError(
            f"seed {self.seed}: training diverged at {self.model.episodes_done} episodes: {err}. "
            + (f"The last finite networks are in {last}; " if last else "")
            + f"the newest checkpoint in {self.run_dir} is from before; lower selector.learning_rate"
        )

    def finish(self, session: RunSession) -> dict[str, Any]:
        """After training: a finished run's last evaluation and test, model, checkpoint and
        summary; returns the run's result."""
        hp = self.hp
        seconds = self.time_share * (time.perf_counter() - session.start)
        per_batch = self.model.runner.n_envs
        # A run that played all its episodes finishes (a few seconds) even if a stop came meanwhile.
        finished = self.model.episodes_done >= hp.n_episodes
        if finished:
            if self.validation.last_episodes != self.model.episodes_done:
                self.evaluate_now()
            if self.test.last_episodes != self.model.episodes_done:
                self.test_now()
            self.model.save(self.run_dir / "model.zip")
            self.checkpoint()
            write_summary(self.run_dir, self.seconds_before + seconds, per_batch, self.model.episodes_done)
        return {
            "seed": self.seed,
            "episodes": self.model.episodes_done,
            "seconds": seconds,
            "final_greedy": self.validation.last_mean,
            "interrupted": self.stop_signal,
            "run_dir": str(self.run_dir),
            "rewards": np.asarray(self.model.episode_rewards),
            "episodes_per_batch": per_batch,
            "checkpoint_bytes": self.last_checkpoint_bytes,
            "evaluations": self.validation.means(),
            "tests": self.test.means(),
            "test_mean": self.test.last_mean if finished else None,
            "finished": finished,
        }

    def _finite(self) -> bool:
        """Whether every trained parameter (Q-networks and mixer) is finite: the learner's own check."""
        try:
            self.model.learner.check_parameters()
        except NonFiniteTrainingError:
            return False
        return True

    def _install_signal_handlers(self) -> dict[int, Any]:
        """SIGINT and SIGTERM ask for a checkpoint and a stop at the end of the current batch
        (only the main thread may install handlers; elsewhere the caller's stay)."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {signum: signal.signal(signum, self._request_stop) for signum in (signal.SIGINT, signal.SIGTERM)}

    def _request_stop(self, signum: int, frame: Any) -> None:
        self.stop_signal = signum


@dataclass
class RunSession:
    """A run's open training segment: the per-batch callback, its logger and progress bar."""

    callback: Callable[[OptionSelectors], bool]
    logger: Logger
    bar: Any
    start: float

    def close(self) -> None:
        self.bar.close()
        self.logger.close()


def write_summary(run_dir: Path, seconds: float, episodes_per_batch: int, episodes: int) -> None:
    """summary.json of a finished run: its wall seconds (every segment of a resumed run, tests
    and evaluations included), episodes and episodes per batch, for the report."""
    atomic_write_text(
        Path(run_dir) / "summary.json",
        json.dumps({"seconds": seconds, "episodes": episodes, "episodes_per_batch": episodes_per_batch}),
    )


def make_test_runners(
    spec: EnvSpec, library: OptionLibrary, hp: SelectorRunHyperparams, chunk: int = 1000
) -> list[BatchedOptionRunner]:
    """Runners for the hp.n_test_episodes test episodes, in batches of `chunk` envs."""
    sizes = [min(chunk, hp.n_test_episodes - lo) for lo in range(0, hp.n_test_episodes, chunk)]
    return [make_runner(spec, library, hp.decision_mode, n, hp.decision_period, hp.selector.gamma) for n in sizes]


def test_returns(model: OptionSelectors, runners: list[BatchedOptionRunner]) -> np.ndarray:
    """Greedy team returns [sum of the runners' envs] on the test starts: batch c from seed
    TEST_STARTS_SEED + c."""
    return np.concatenate([model.evaluate(runner, seed=TEST_STARTS_SEED + c) for c, runner in enumerate(runners)])


def selector_job(
    run_dir: Path,
    skills: str,
    hp: SelectorRunHyperparams,
    seed: int,
    method: str = "selector",
    env_id: str = DEFAULT_ENV_ID,
    task: str | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> Job:
    """Write the run folder's config.yml (with the method's and the task's names, for the report)
    and command.txt, and return the (resumable) job that trains it."""
    meta = {"env_id": env_id, "seed": seed, "skills": skills, "method": method, "hyperparams": hp.to_dict()}
    write_run_metadata(run_dir, meta if task is None else {**meta, "task": task})
    return Job(
        "zoo.selector_training:train_selector_job",
        {
            "run_dir": str(run_dir),
            "library": skills,
            "hyperparams": hp.to_dict(),
            "seed": seed,
            "method": method,
            "env_id": env_id,
            "tensorboard_log": None if tensorboard_log is None else str(tensorboard_log),
            "device": device,
        },
        label=f"{method} seed {seed}",
        resumable=True,
    )


def train_selector_job(
    run_dir: str,
    library: str,
    hyperparams: dict[str, Any],
    seed: int,
    method: str = "selector",
    resume: bool = False,
    env_id: str = DEFAULT_ENV_ID,
    stop_at: int | None = None,
    tensorboard_log: str | None = None,
    device: str = "cpu",
) -> dict[str, Any]:
    """A job for zoo.jobs: one seed's run in `run_dir` (plain arguments, so it crosses processes).
    With `resume`, it continues from the folder's checkpoint where there is one (a retried or
    resumed job), else starts afresh; with `stop_at`, it checkpoints and stops there (a stage
    of a pruned search) and continues to hp.n_episodes on a later resume."""
    run = SelectorRun(
        Path(run_dir),
        Path(library),
        SelectorRunHyperparams.from_dict(hyperparams),
        seed,
        env_id,
        tensorboard_log,
        device,
    )
    result = run.train(progress=False, resume=resume and has_checkpoint(run_dir), stop_at=stop_at)
    return {**result, "method": method}
