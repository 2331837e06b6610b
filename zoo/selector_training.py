"""Wiring of option selectors to the multi-rover domain: runners, runs on disk, many seeds."""

from __future__ import annotations

import dataclasses
import io
import multiprocessing as mp
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.logger import CSVOutputFormat, Logger

from envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.common_io import atomic_write_bytes
from options_rl.config_utils import dataclass_from_dict
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.options import OptionLibrary
from options_rl.wrappers import BatchedOptionRunner, ObservationChanged
from zoo.progress import progress_bar

DECISION_MODES = ("fixed", "termination")


@dataclass(frozen=True)
class SelectorRunHyperparams:
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    n_episodes: int = 15000
    decision_mode: str = "fixed"
    decision_period: int | None = None  # fixed mode: steps between decisions (None: the options' max_steps)
    eval_every: int = 500
    n_eval_episodes: int = 200
    checkpoint_every: int = 2500
    selector: SelectorConfig = SelectorConfig()

    def __post_init__(self) -> None:
        if self.decision_period is not None and (not isinstance(self.decision_period, int) or self.decision_period < 1):
            raise ValueError(f"selector hyperparameter decision_period={self.decision_period!r}: must be an integer >= 1")
        if self.decision_mode not in DECISION_MODES:
            raise ValueError(f"selector hyperparameter decision_mode={self.decision_mode!r}: must be one of {DECISION_MODES}")
        for name in ("n_episodes", "eval_every", "n_eval_episodes", "checkpoint_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"selector hyperparameter {name}={value!r}: must be an integer >= 1")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SelectorRunHyperparams":
        data = dict(data)
        data["selector"] = SelectorConfig.from_dict(data.get("selector", {}))
        return dataclass_from_dict(cls, data, "selector hyperparameters")

    def to_dict(self) -> dict[str, Any]:
        return {**{f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "selector"},
                "selector": self.selector.to_dict()}


# Env settings the skills never see (they read the quadrant sensors only): a library trained
# without them still fits an env that has them.
SKILL_BLIND_FIELDS = ("time_feature", "sequence")


def load_skills(path: str | Path, config: RoverConfig) -> OptionLibrary:
    wanted = {k: v for k, v in config.to_dict().items() if k not in SKILL_BLIND_FIELDS}
    library = OptionLibrary.load(path)
    library.check_compatible(env_config={**{k: library.env_config.get(k) for k in SKILL_BLIND_FIELDS}, **wanted},
                             source=str(path))
    return library


def make_runner(config: RoverConfig, library: OptionLibrary, decision_mode: str, n_envs: int,
                period: int | None = None) -> BatchedOptionRunner:
    """Rovers run the library's skills; in termination mode they also all choose again when the
    sequence advances (the next-type one-hot in their observation changes)."""
    onehot = range(config.n_sensors, config.n_sensors + config.n_poi_types)
    return BatchedOptionRunner(BatchedRoverCore(config, n_envs=n_envs), list(library), decision_mode=decision_mode,
                               period=period, sync_event=ObservationChanged(onehot))


class AppendingCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV writer, appending to an existing progress.csv (for --resume) after keeping
    only its rows up to `keep_until` episodes."""

    def __init__(self, filename: str, keep_until: int | None = None) -> None:
        path = Path(filename)
        lines = path.read_text().splitlines() if keep_until is not None and path.exists() else []
        super().__init__(filename)  # opens with "w+": the file is empty now
        if lines:
            header = lines[0].split(",")
            col = header.index("episode")
            kept = [lines[0]] + [ln for ln in lines[1:] if float(ln.split(",")[col]) <= keep_until]
            self.file.write("\n".join(kept) + "\n")
            self.file.flush()
            self.keys = header


class SelectorRun:
    """One seed's training run in a folder: progress.csv, evaluations.npz, model.zip, checkpoints."""

    def __init__(self, run_dir: Path, library_path: Path, hp: SelectorRunHyperparams, seed: int) -> None:
        self.run_dir, self.hp, self.seed = Path(run_dir), hp, seed
        self.config = RoverConfig.from_dict(hp.env_kwargs)
        self.library = load_skills(library_path, self.config)
        runner = make_runner(self.config, self.library, hp.decision_mode, hp.selector.n_parallel_episodes,
                             hp.decision_period)
        self.eval_runner = make_runner(self.config, self.library, hp.decision_mode, hp.n_eval_episodes,
                                       hp.decision_period)
        self.model = OptionSelectors(runner, hp.selector, seed=seed)
        self.eval_episodes: list[int] = []
        self.eval_results: list[np.ndarray] = []
        self.stop_requested = False

    def evaluate_now(self) -> float:
        rewards = self.model.evaluate(self.eval_runner, seed=10_000 + self.seed)
        self.eval_episodes.append(self.model.episodes_done)
        self.eval_results.append(rewards)
        self._write_evaluations()
        return float(rewards.mean())

    def _write_evaluations(self) -> None:
        buffer = io.BytesIO()
        np.savez(buffer, timesteps=np.asarray(self.eval_episodes), results=np.stack(self.eval_results))
        atomic_write_bytes(self.run_dir / "evaluations.npz", buffer.getvalue())

    def resume(self) -> None:
        self.model.load_checkpoint(self.run_dir)
        with np.load(self.run_dir / "evaluations.npz", allow_pickle=False) as ev:
            keep = ev["timesteps"] <= self.model.episodes_done
            self.eval_episodes = ev["timesteps"][keep].tolist()
            self.eval_results = list(ev["results"][keep])

    def train(self, progress: bool = True, resume: bool = False) -> dict[str, Any]:
        torch.set_num_threads(1)
        hp = self.hp
        if resume:
            self.resume()
        logger = Logger(str(self.run_dir), [AppendingCSVOutputFormat(str(self.run_dir / "progress.csv"),
                                                                     keep_until=self.model.episodes_done if resume else None)])
        bar = progress_bar(total=hp.n_episodes, initial=self.model.episodes_done, desc=f"selector seed {self.seed}",
                           unit="ep", disable=not progress)
        start = time.perf_counter()
        if not resume:
            self.evaluate_now()

        def callback(model: OptionSelectors) -> bool:
            bar.update(model.runner.env.n_envs)
            if model.episodes_done % hp.eval_every < model.runner.env.n_envs:
                self.evaluate_now()
                bar.set_postfix(greedy=f"{self.eval_results[-1].mean():.3f}")
            if model.episodes_done % hp.checkpoint_every < model.runner.env.n_envs or self.stop_requested:
                model.save_checkpoint(self.run_dir)
            return not self.stop_requested

        previous = signal.signal(signal.SIGINT, self._request_stop) if mp.current_process().name == "MainProcess" else None
        try:
            self.model.learn(hp.n_episodes, callback=callback, logger=logger)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
            bar.close()
            logger.close()
        seconds = time.perf_counter() - start
        if self.stop_requested:
            print(f"interrupted at {self.model.episodes_done} episodes; checkpoint saved in {self.run_dir} "
                  "(continue with --resume)")
        else:
            if not self.eval_episodes or self.eval_episodes[-1] != self.model.episodes_done:
                self.evaluate_now()
            self.model.save(self.run_dir / "model.zip")
            self.model.save_checkpoint(self.run_dir)
        return {"seed": self.seed, "episodes": self.model.episodes_done, "seconds": seconds,
                "final_greedy": float(self.eval_results[-1].mean()), "interrupted": self.stop_requested,
                "run_dir": str(self.run_dir), "rewards": np.asarray(self.model.episode_rewards),
                "evaluations": {int(e): float(r.mean()) for e, r in zip(self.eval_episodes, self.eval_results)}}

    def _request_stop(self, signum, frame) -> None:
        self.stop_requested = True


def _train_worker(args: tuple) -> dict[str, Any]:
    run_dir, library_path, hp_dict, seed = args
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    run = SelectorRun(Path(run_dir), Path(library_path), SelectorRunHyperparams.from_dict(hp_dict), seed)
    return run.train(progress=False)


def train_many(run_dirs: list[Path], library_path: Path, hp: SelectorRunHyperparams, seeds: list[int],
               workers: int = 2, progress: bool = True) -> list[dict[str, Any]]:
    """Train one run per seed in parallel processes; a bar counts finished seeds."""
    jobs = [(str(d), str(library_path), hp.to_dict(), s) for d, s in zip(run_dirs, seeds)]
    results = []
    with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool, \
            progress_bar(total=len(jobs), desc="selector seeds", unit="seed", disable=not progress) as bar:
        for result in pool.imap_unordered(_train_worker, jobs):
            results.append(result)
            bar.update(1)
            bar.set_postfix(last=f"seed {result['seed']}: {result['final_greedy']:.3f}")
    return sorted(results, key=lambda r: r["seed"])
