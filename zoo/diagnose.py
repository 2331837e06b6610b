"""Where a trained rover team stops in the sequence, from greedy episodes on the run's test starts.

    options-rl diagnose --run logs/selector/MultiRover-v0_<n> [--markdown FILE]
    options-rl diagnose --run logs/selector/MultiRover-v0_<n> --training [--window 1000]
    options-rl diagnose --run logs/selector/<any env>_<n> --traces K

With --traces, on a run of any env: how many greedy test episodes reach a decision point in
the state of the one before (a deterministic team then loops to the time limit: a team that
locks in), and the decisions of the K lowest-return episodes.

For the episodes that end with step j of the sequence unobserved (its POI type k), over the
time from when step j - 1 became the step needed (a split team sends a group ahead then) to
the end: how many rovers chose the skill of type k, in how many episodes at least `coupling`
of them did, at which step (1-based; means over the row's episodes) step j - 1 was observed
(0 for j = 0) and `coupling` rovers first ran that skill at once (over the episodes where they
did), how many rovers at most stood inside one POI of type k at once, and how many gave that
skill up before arriving, and for which skills. The episodes are the run's held-out test starts
(those of its test.npz). A run stopped early (`options-rl train selector --stop-at N`) is read
from its checkpoint: the team as it was after N episodes.

With --training it reads, instead, the training episodes' returns that the run's checkpoint
keeps: the first episode (1-based) that completed the sequence, and per window of episodes how
many did and their mean return (exploration included), so a team that finds the split late can
be told from one that finds it and does not keep it.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from options_rl.common_io import atomic_write_text
from options_rl.envs.multi_rover import RoverConfig
from options_rl.envs.multi_rover.skills import within_each_poi
from options_rl.learners.files.formats import TrainingState
from options_rl.learners.files.persistence import checkpoint_model_path, has_checkpoint, read_json_data
from options_rl.wrappers.recording import StepRecorder
from options_rl.zoo.console import command_summary
from options_rl.zoo.runs.exits import run_cli
from options_rl.zoo.runs.loading import LoadedRun, load_run
from options_rl.zoo.runs.trust import add_trust_argument
from options_rl.zoo.training.selector_settings import TEST_STARTS_SEED, make_test_runners


@dataclass(frozen=True)
class Trace:
    """Primitive steps of B greedy episodes: progress [T, B] (sequence steps observed after step
    t), positions [T, B, N, 2] (after step t) and options [T, B, N] (the skill each rover ran
    during step t)."""

    progress: np.ndarray
    positions: np.ndarray
    options: np.ndarray


def record_episodes(run: LoadedRun) -> tuple[Trace, np.ndarray]:
    """The run's team, greedy, on its hp.n_test_episodes test starts (batch c from seed
    TEST_STARTS_SEED + c, as the run's tests); returns the trace and the returns [B]."""
    traces, returns = [], []
    runners = make_test_runners(run.spec, run.library, run.hyperparams)
    model = run.model(runners[0])
    for c, runner in enumerate(runners):
        runner.env = StepRecorder(runner.env)
        point = runner.reset(seed=TEST_STARTS_SEED + c)
        progress, positions, options = [], [], []
        while not point.done.all():
            choices = model.predict(point.obs, runner.decision_mask(point.obs))
            running = np.where(point.needs_decision, choices, runner.current)
            point = runner.step(choices)
            for _, _, info in runner.env.drain():
                progress.append(np.array(info["progress"]))
                positions.append(np.array(info["positions"]))
                options.append(running)
        traces.append((np.stack(progress), np.stack(positions), np.stack(options)))
        returns.append(point.episode_return)
    return Trace(*(np.concatenate(parts, axis=1) for parts in zip(*traces))), np.concatenate(returns)


def gave_up_before_arriving(
    on_skill: np.ndarray, arrived: np.ndarray, options: np.ndarray, kind: int, n_options: int
) -> np.ndarray:
    """[B, K] int: how often, per episode, a rover that ran the skill of `kind` (on_skill
    [T, B, N], within the window) switched at the next step to skill j (options [T, B, N])
    without having been inside a radius of that type (arrived [T, B, N]) since it chose it."""
    count = np.zeros((on_skill.shape[1], n_options), dtype=np.int64)
    reached = np.zeros(on_skill.shape[1:], dtype=bool)
    for t in range(len(on_skill) - 1):
        reached = np.where(on_skill[t], reached | arrived[t], False)
        left = on_skill[t] & ~reached & (options[t + 1] != kind)  # [B, N]
        b, i = np.nonzero(left)
        np.add.at(count, (b, options[t + 1][b, i]), 1)
    return count


def switched_to(counts: np.ndarray, names: list[str]) -> str:
    """'name (mean per episode), ...' for the skills given up for, most often first."""
    means = counts.mean(axis=0)
    order = [j for j in np.argsort(-means, kind="stable") if means[j] > 0]
    return ", ".join(f"{names[j]} ({means[j]:.2f})" for j in order) or "-"


def stop_rows(config: RoverConfig, trace: Trace, names: list[str]) -> list[dict[str, float | int | str]]:
    """One row per sequence step at which some episode stopped (unobserved at the end), and
    one for the completed episodes: their count and the means described in the module doc;
    `names`: the skills' names (skill k goes to POI type k)."""
    sequence = np.asarray(config.sequence)
    final = trace.progress[-1]
    rows: list[dict[str, float | int | str]] = []
    for j, kind in enumerate(sequence):
        stopped = final == j
        if not stopped.any():
            continue
        window = (trace.progress[:, stopped] >= j - 1)[..., None]  # [T, b, 1]; step 0: the whole episode
        options = trace.options[:, stopped]
        on_skill = (options == kind) & window
        of_kind = np.asarray(config.poi_types) == kind
        inside = (
            within_each_poi(config, trace.positions[:, stopped])[..., of_kind] & window[..., None]
        )  # [T, b, N, P_k]
        chose = on_skill.any(axis=0).sum(axis=-1)  # [b]
        coupled = on_skill.sum(axis=-1) >= config.coupling  # [T, b]: enough rovers run its skill at once
        previous_observed = (trace.progress[:, stopped] >= j).argmax(axis=0) + 1 if j else np.zeros(1)  # 1-based
        gave_up = gave_up_before_arriving(on_skill, inside.any(-1), options, int(kind), len(names))
        rows.append(
            {
                "stopped at": f"step {j} (type {int(kind)})",
                "episodes": int(stopped.sum()),
                "rovers that chose its skill": float(chose.mean()),
                f"episodes where >= {config.coupling} chose it": int((chose >= config.coupling).sum()),
                "previous step observed at step": float(previous_observed.mean()),
                f"{config.coupling} on its skill at once from step": (
                    float(coupled.argmax(axis=0)[coupled.any(axis=0)].mean() + 1) if coupled.any() else "-"
                ),
                "most inside one of its POIs at once": float(inside.sum(axis=2).max(axis=(0, 2)).mean()),
                "gave its skill up before arriving": float(gave_up.sum(axis=-1).mean()),
                "for": switched_to(gave_up, names),
            }
        )
    completed = int((final >= len(sequence)).sum())
    if completed:
        rows.append({"stopped at": "completed", "episodes": completed})
    return rows


def rows_markdown(rows: list[dict[str, float | int | str]], title: str) -> str:
    """The rows as a markdown table (means per episode of the row; blank where a row has no value)."""
    columns = list(dict.fromkeys(key for row in rows for key in row))
    text = [any(isinstance(row.get(c), str) for row in rows) for c in columns]  # left-aligned, the rest right
    lines = [title, "", "| " + " | ".join(columns) + " |", "|" + "".join("---|" if t else "---:|" for t in text)]
    for row in rows:
        cells = [row.get(c, "") for c in columns]
        lines.append("| " + " | ".join(f"{c:.2f}" if isinstance(c, float) else str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def diagnose(run_dir: Path) -> tuple[str, np.ndarray]:
    """The run's stop table (markdown) and its returns [n_test_episodes] on the test starts."""
    run = load_run(run_dir)
    config = run.config  # refuses a run on another env, naming it
    trace, returns = record_episodes(run)
    episodes = int(trace.progress.shape[1])
    title = (
        f"{run_dir}: {episodes} greedy episodes on the test starts, mean return {returns.mean():.3f}; "
        f"the sequence {list(config.sequence)}, coupling {config.coupling}"
    )
    return rows_markdown(stop_rows(config, trace, run.library.names), title), returns


def training_rows(rewards: np.ndarray, window: int) -> tuple[int | None, list[dict[str, float | int | str]]]:
    """The first training episode (1-based) whose return completed the sequence (1), or None,
    and one row per `window` episodes of rewards [E] (the last may be shorter): the episodes,
    how many completed the sequence, and their mean return."""
    complete = rewards >= 1.0
    first = int(complete.argmax()) + 1 if complete.any() else None
    rows: list[dict[str, float | int | str]] = []
    for lo in range(0, len(rewards), window):
        part = slice(lo, min(lo + window, len(rewards)))
        rows.append(
            {
                "training episodes": f"{lo + 1}-{part.stop}",
                "completed the sequence": int(complete[part].sum()),
                "mean return": float(rewards[part].mean()),
            }
        )
    return first, rows


def diagnose_training(run_dir: Path, window: int) -> str:
    """The training-returns table (markdown) of the run's current checkpoint."""
    if window < 1:
        raise ValueError(f"--window {window}: must be at least 1 episode")
    _ = load_run(run_dir).config  # refuses a run on another env, naming it
    if not has_checkpoint(run_dir):
        raise ValueError(f"{run_dir} has no checkpoint: the training returns are kept in a run's checkpoints")
    path = checkpoint_model_path(run_dir)
    rewards = np.asarray(TrainingState.from_json(read_json_data(path), str(path)).episode_rewards, dtype=float)
    first, rows = training_rows(rewards, window)
    found = f"the first complete sequence at episode {first:,}" if first else "no complete sequence"
    return rows_markdown(rows, f"{run_dir}: {len(rewards):,} training episodes (exploration included); {found}")


def decision_traces(run_dir: Path, k: int) -> str:
    """For a run on any env: how many of its greedy test episodes reach a decision point in the
    very state of the one before (every agent's observation unchanged: a greedy team then
    repeats itself to the time limit), and the decisions of the `k` lowest-return episodes."""
    if k < 1:
        raise ValueError(f"--traces {k}: must be at least 1 episode")
    run = load_run(run_dir)
    runners = make_test_runners(run.spec, run.library, run.hyperparams)
    model = run.model(runners[0])
    agent_names, names = run.labels(runners[0])
    decisions: list[list[str]] = []
    repeated: list[bool] = []
    returns = []
    for c, runner in enumerate(runners):
        point = runner.reset(seed=TEST_STARTS_SEED + c)
        n_envs, n_agents = point.needs_decision.shape
        own = agent_names if len(agent_names) == n_agents else [f"agent_{i}" for i in range(n_agents)]
        agents = list(getattr(runner.env, "agents", None) or own)
        logs: list[list[str]] = [[] for _ in range(n_envs)]
        last: list[np.ndarray | None] = [None] * n_envs
        stuck = np.zeros(n_envs, dtype=bool)
        while not point.done.all():
            obs = np.asarray(point.obs)
            choices = model.predict(point.obs, runner.decision_mask(point.obs))
            for b in np.flatnonzero(point.needs_decision.any(axis=1) & ~point.done):
                before = last[b]
                if before is not None and np.array_equal(before, obs[b]):
                    stuck[b] = True
                last[b] = obs[b].copy()
                deciding = np.flatnonzero(point.needs_decision[b])
                logs[b].append(", ".join(f"{agents[i]} {names[choices[b, i]]}" for i in deciding))
            point = runner.step(choices)
        decisions += logs
        repeated += stuck.tolist()
        returns.append(point.episode_return)
    values = np.concatenate(returns)
    stuck_all = np.asarray(repeated)
    lines = [
        f"{run_dir}: {len(values)} greedy episodes on the test starts, mean return {values.mean():.3f}; "
        f"{int(stuck_all.sum())} reached a decision in the state of the one before (a greedy team then repeats "
        f"itself to the limit): mean return {values[stuck_all].mean() if stuck_all.any() else float('nan'):.3f} "
        f"against {values[~stuck_all].mean() if (~stuck_all).any() else float('nan'):.3f}",
        "",
    ]
    for b in np.argsort(values, kind="stable")[:k]:
        lines.append(f"episode {b} (return {values[b]:.3f}{', repeats a state' if stuck_all[b] else ''}):")
        lines += [f"  {d + 1}. {text}" for d, text in enumerate(decisions[b][:12])]
        if len(decisions[b]) > 12:
            lines.append(f"  ... {len(decisions[b]) - 12} more decisions")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(prog="options-rl diagnose", description=command_summary(__doc__))
    parser.add_argument("--run", type=Path, required=True, help="a rover selector run folder (logs/selector/...)")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table to this file")
    parser.add_argument(
        "--training", action="store_true", help="the training episodes' returns of the run's checkpoint instead"
    )
    parser.add_argument("--window", type=int, default=1000, help="--training: episodes per row (default 1000)")
    parser.add_argument(
        "--traces",
        type=int,
        default=None,
        metavar="K",
        help="any env: episodes that repeat a state at a decision, and the decisions of the K worst test episodes",
    )
    add_trust_argument(parser)
    args = parser.parse_args(argv)
    if args.traces is not None and args.training:
        raise ValueError("--traces and --training: give one of them")
    if args.traces is not None:
        table = decision_traces(args.run, args.traces)
    else:
        table = diagnose_training(args.run, args.window) if args.training else diagnose(args.run)[0]
    print(table, end="")
    if args.markdown is not None:
        atomic_write_text(args.markdown, table)
        print(f"wrote {args.markdown}")
    return table


if __name__ == "__main__":
    run_cli("options-rl diagnose", main, sys.argv[1:])
