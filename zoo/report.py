"""Tables and figures from finished runs: every number on the held-out test starts.

    python -m zoo.report RUN_FOLDERS... [--out FOLDER] [--budgets 5000,15000] [--reference selector] [--markdown FILE]

reads every run below the folders (selector and CCEA runs of experiments, ablations, sweeps
or single `zoo.train selector` runs: a folder with config.yml and test.npz) and writes into
--out (default: the first folder's report/):

  report.md, <task>.md      per task: seeds, IQM [95% CI] at each budget, mean, median, seeds
                            solved, P(method > reference) [95% CI], wall seconds per seed;
                            and the aggregate over tasks (stratified bootstrap)
  report.csv, runs.csv      the same rows; one row per run with its test score per budget
  <task>_sample_efficiency.png   IQM test return against episodes, 95% CIs
  <task>_performance_profile.png  fraction of runs above each score, 95% CIs
  <task>_probability_of_improvement.png
  <task>_training_curves.png      Figure 3: training reward per episode, mean and 95% CI
  marl_eval.json            the test returns in marl-eval's raw-data layout

A run whose tests stop before a table's budget is not given an earlier score: its row counts
only the runs that reached the budget and is marked with the number left out.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from options_rl.common_io import atomic_write_text, save_figure
from zoo.cli import run_cli
from zoo.evaluation_log import read_evaluations
from zoo.statistics import Estimate, aggregate, iqm_curve, performance_profile, probability_of_improvement
from zoo.tables import SOLVED, evaluation_at_budget, write_csv_rows

REFERENCE = "selector"  # the thesis' learner: P(method > it) is reported for every other method
LABELS = {
    "selector": "Q-network selection (the thesis' settings)",
    "selector_coordinated": "coordinated selection (QMIX, termination, team exploration)",
    "thesis": "thesis (the thesis' settings)",
    "qmix_term_team": "qmix_term_team (= selector_coordinated.yml)",
    "hysteretic_committed_term": "best independent (hysteretic, committed, termination)",
    "vdn_term_team": "VDN (termination, team exploration)",
    "ccea": "CCEA (G)",
    "ccea_d": "CCEA (D), difference rewards",
}
MARL_EVAL_ENV = "MultiRover"


@dataclass
class RunRecord:
    """One finished (or stopped) training run, as read from its folder."""

    folder: Path
    method: str
    task: str
    seed: int
    tests: dict[int, np.ndarray]  # episodes done -> greedy test returns [n_test]
    batch: int = 1  # episodes per batch: a budget is met by the first test in [budget, budget + batch)
    seconds: float | None = None
    training: tuple[np.ndarray, np.ndarray] | None = None  # (episodes [K], batch mean training reward [K])
    env_id: str = "MultiRover-v0"

    def score_at(self, budget: int) -> float | None:
        """The mean test return at `budget` episodes, None if the run stopped before it."""
        at = evaluation_at_budget(self.tests, budget, self.batch)
        return None if at is None else float(self.tests[at].mean())

    @property
    def last_episodes(self) -> int:
        return max(self.tests)


@dataclass
class TaskTable:
    task: str
    budgets: list[int]
    rows: list[dict[str, Any]] = field(default_factory=list)
    markdown: str = ""


def task_name(env_kwargs: dict[str, Any], env_id: str) -> str:
    """The suite's name of a rover layout (exact env kwargs match), else 'custom' or the env's name."""
    if env_id != "MultiRover-v0":
        return env_id.split(":")[0].split(".")[-1]
    from zoo.task_suite import load_tasks

    for name, task in load_tasks().items():
        if task.env_kwargs == env_kwargs:
            return name
    return "custom"


def read_training(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("train/reward_mean") not in (None, "")]
    if not rows:
        return None
    episodes = np.array([float(r["episode"]) for r in rows])
    return episodes, np.array([float(r["train/reward_mean"]) for r in rows])


def read_run(folder: Path) -> RunRecord:
    """A run folder's record; errors name the folder and the file."""
    config_path = folder / "config.yml"
    if not config_path.is_file():
        raise FileNotFoundError(f"{folder}: a run folder needs config.yml beside test.npz")
    meta = yaml.safe_load(config_path.read_text()) or {}
    if not isinstance(meta, dict) or "seed" not in meta:
        raise ValueError(f"{config_path}: expected a mapping with the run's seed")
    hyper = meta.get("hyperparams") or {}
    env_id = meta.get("env_id", "MultiRover-v0")
    env_kwargs = meta.get("env_kwargs", hyper.get("env_kwargs", {})) or {}
    method = meta.get("method") or (folder.parent.name if folder.name.startswith("seed_") else "selector")
    with np.load(folder / "test.npz", allow_pickle=False) as test:
        if "timesteps" in test:
            timesteps, results = read_evaluations(folder / "test.npz")
            tests = {int(e): r for e, r in zip(timesteps, results)}
        else:  # a run made before tests were repeated during training: its final test only
            tests = {int(test["episodes_done"]): np.asarray(test["returns"])}
    summary_path = folder / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return RunRecord(
        folder=folder,
        method=str(method),
        task=str(meta.get("task") or task_name(env_kwargs, env_id)),
        seed=int(meta["seed"]),
        tests=tests,
        batch=int(summary.get("episodes_per_batch", (hyper.get("selector") or {}).get("n_parallel_episodes", 1))),
        seconds=summary.get("seconds"),
        training=read_training(folder / "progress.csv"),
        env_id=env_id,
    )


def collect(folders: list[Path]) -> list[RunRecord]:
    """Every run below the folders (a folder holding test.npz and config.yml), each once."""
    seen, runs = set(), []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder} is not a folder")
        found = sorted({p.parent.resolve() for p in folder.rglob("test.npz")})
        if not found:
            raise FileNotFoundError(f"{folder}: no run folders (with test.npz) below it")
        for run_folder in found:
            if run_folder not in seen:
                seen.add(run_folder)
                runs.append(read_run(run_folder))
    return runs


def _ordered(names: list[str]) -> list[str]:
    known = [m for m in LABELS if m in names]
    return known + sorted(n for n in names if n not in LABELS)


def default_budgets(runs: list[RunRecord]) -> list[int]:
    """5,000 episodes (when the runs go further) and the longest budget most runs reached."""
    last = int(np.median([r.last_episodes for r in runs]))
    return [5000, last] if last > 5000 else [last]


def task_table(task: str, runs: list[RunRecord], budgets: list[int], reference: str) -> TaskTable:
    table = TaskTable(task, budgets)
    by_method: dict[str, list[RunRecord]] = defaultdict(list)
    for r in runs:
        by_method[r.method].append(r)
    final = budgets[-1]
    ref_scores = None
    if reference in by_method:
        ref_scores = np.array([s for r in by_method[reference] if (s := r.score_at(final)) is not None])
    for method in _ordered(list(by_method)):
        method_runs = sorted(by_method[method], key=lambda r: r.seed)
        row: dict[str, Any] = {"task": task, "method": method, "seeds": len(method_runs)}
        for budget in budgets:
            scores = np.array([s for r in method_runs if (s := r.score_at(budget)) is not None])
            short = len(method_runs) - len(scores)
            row[f"short_at_{budget}"] = short
            if len(scores) == 0:
                continue
            est = aggregate(scores)
            row.update(
                {
                    f"iqm_{budget}": est["iqm"].value,
                    f"iqm_{budget}_low": est["iqm"].low,
                    f"iqm_{budget}_high": est["iqm"].high,
                    f"mean_{budget}": est["mean"].value,
                    f"median_{budget}": est["median"].value,
                    f"std_{budget}": float(scores.std(ddof=1)) if len(scores) > 1 else 0.0,
                    f"solved_{budget}": int((scores >= SOLVED).sum()),
                    f"n_{budget}": len(scores),
                }
            )
            if budget == final and ref_scores is not None and len(ref_scores) and method != reference:
                poi = probability_of_improvement(scores, ref_scores)
                row.update(poi=poi.value, poi_low=poi.low, poi_high=poi.high)
        seconds = [r.seconds for r in method_runs if r.seconds is not None]
        row["seconds_per_seed"] = float(np.mean(seconds)) if seconds else None
        table.rows.append(row)
    table.markdown = task_markdown(table, reference)
    return table


def _cell(row: dict[str, Any], budget: int) -> str:
    if f"iqm_{budget}" not in row:
        return "not reached"
    est = Estimate(row[f"iqm_{budget}"], row[f"iqm_{budget}_low"], row[f"iqm_{budget}_high"])
    short = row[f"short_at_{budget}"]
    return est.text() + (f" ({short} short)" if short else "")


def task_markdown(table: TaskTable, reference: str) -> str:
    final = table.budgets[-1]
    head = (
        "| method | seeds | "
        + " | ".join(f"IQM at {b:,} [95% CI]" for b in table.budgets)
        + f" | mean at {final:,} | median | solved at {final:,} | P(> {reference}) [95% CI] | wall s / seed |"
    )
    lines = [head, "|---|---:|" + "---:|" * (len(table.budgets) + 5)]
    for row in table.rows:
        poi = Estimate(row["poi"], row["poi_low"], row["poi_high"]).text(2) if "poi" in row else "-"
        mean = f"{row[f'mean_{final}']:.3f}" if f"mean_{final}" in row else "-"
        median = f"{row[f'median_{final}']:.3f}" if f"median_{final}" in row else "-"
        solved = f"{row[f'solved_{final}']}/{row[f'n_{final}']}" if f"solved_{final}" in row else "-"
        secs = f"{row['seconds_per_seed']:.1f}" if row["seconds_per_seed"] is not None else "-"
        lines.append(
            f"| {LABELS.get(row['method'], row['method'])} | {row['seeds']} | "
            + " | ".join(_cell(row, b) for b in table.budgets)
            + f" | {mean} | {median} | {solved} | {poi} | {secs} |"
        )
    return "\n".join(lines) + "\n"


def aggregate_over_tasks(tables: dict[str, list[RunRecord]], budgets: dict[str, int]) -> tuple[str, list[dict]]:
    """IQM over tasks (stratified bootstrap) for the methods run on every task, on the first n
    seeds of each, n the fewest any task has; each task's score at its final budget."""
    tasks = sorted(tables)
    methods = [m for m in _ordered(sorted({r.method for rs in tables.values() for r in rs}))]
    rows, lines = [], []
    for method in methods:
        columns = []
        for task in tasks:
            runs = sorted((r for r in tables[task] if r.method == method), key=lambda r: r.seed)
            scores = [s for r in runs if (s := r.score_at(budgets[task])) is not None]
            columns.append(scores)
        if any(not c for c in columns):
            continue
        n = min(len(c) for c in columns)
        matrix = np.array([c[:n] for c in columns]).T  # [runs, tasks]
        est = aggregate(matrix)
        rows.append({"method": method, "tasks": len(tasks), "seeds_per_task": n, **_flat(est)})
        lines.append(
            f"| {LABELS.get(method, method)} | {len(tasks)} | {n} | {est['iqm'].text()} | {est['mean'].text()} | "
            f"{est['median'].text()} |"
        )
    if not lines:
        return "", rows
    text = (
        f"Aggregate over the tasks {', '.join(tasks)}: test return at each task's final budget, the first n seeds of "
        "each task (n = the fewest any task has), 95% stratified-bootstrap CIs.\n\n"
        "| method | tasks | seeds per task | IQM [95% CI] | mean [95% CI] | median [95% CI] |\n"
        "|---|---:|---:|---:|---:|---:|\n" + "\n".join(lines) + "\n"
    )
    return text, rows


def _flat(est: dict[str, Estimate]) -> dict[str, float]:
    return {
        f"{k}{suffix}": getattr(v, attr)
        for k, v in est.items()
        for suffix, attr in (("", "value"), ("_low", "low"), ("_high", "high"))
    }


# ---------------------------------------------------------------------- figures
def _figure(width: float = 7, height: float = 4.5):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _finish(fig, ax, path: Path, title: str, xlabel: str, ylabel: str, legend: str = "upper left") -> Path:
    """The report's shared look: labels, a [0, 1] return axis, grid, legend; saved atomically."""
    ax.set(xlabel=xlabel, ylabel=ylabel, ylim=(-0.02, 1.02))
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc=legend)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_sample_efficiency(task: str, runs: list[RunRecord], path: Path) -> Path | None:
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    drawn = False
    for method in _ordered(sorted({r.method for r in runs})):
        method_runs = [r for r in runs if r.method == method]
        points = sorted(set.intersection(*(set(r.tests) for r in method_runs)))
        if len(points) < 2:
            continue
        scores = np.array([[r.tests[p].mean() for p in points] for r in method_runs])  # [runs, points]
        curve = iqm_curve(scores)
        x = np.array(points)
        ax.plot(x, [e.value for e in curve], marker=".", label=f"{LABELS.get(method, method)} ({len(method_runs)})")
        ax.fill_between(x, [e.low for e in curve], [e.high for e in curve], alpha=0.2, linewidth=0)
        drawn = True
    if not drawn:
        return None
    title = f"{task}: IQM of the greedy test return over seeds, 95% stratified-bootstrap CI"
    return _finish(fig, ax, path, title, "training episodes", "IQM test return")


def plot_profiles(task: str, runs: list[RunRecord], budget: int, path: Path) -> Path | None:
    scores = {}
    for method in _ordered(sorted({r.method for r in runs})):
        s = [x for r in runs if r.method == method and (x := r.score_at(budget)) is not None]
        if s:
            scores[method] = np.array(s)[:, None]
    if not scores:
        return None
    taus = np.linspace(0.0, 1.0, 41)
    profiles, cis = performance_profile(scores, taus)
    fig = _figure()
    ax = fig.add_subplot(1, 1, 1)
    for method, profile in profiles.items():
        ax.plot(taus, profile, label=LABELS.get(method, method))
        ax.fill_between(taus, cis[method][0], cis[method][1], alpha=0.2, linewidth=0)
    title = f"{task}: performance profile at {budget:,} episodes, 95% CIs"
    return _finish(
        fig, ax, path, title, r"test return $\tau$", r"fraction of seeds with return > $\tau$", legend="lower left"
    )


def plot_improvement(task: str, table: TaskTable, reference: str, path: Path) -> Path | None:
    rows = [r for r in table.rows if "poi" in r]
    if not rows:
        return None
    fig = _figure(7, 0.5 + 0.45 * len(rows))
    ax = fig.add_subplot(1, 1, 1)
    y = np.arange(len(rows))
    values = np.array([r["poi"] for r in rows])
    err = np.array([[r["poi"] - r["poi_low"] for r in rows], [r["poi_high"] - r["poi"] for r in rows]])
    ax.barh(y, values, xerr=err, color="tab:blue", alpha=0.7, capsize=3)
    ax.axvline(0.5, color="grey", linestyle="--", linewidth=1)
    ax.set_yticks(y, [LABELS.get(r["method"], r["method"]) for r in rows], fontsize=7)
    ax.set(xlim=(0, 1), xlabel=f"P(method > {reference}) at {table.budgets[-1]:,} episodes, 95% CI")
    ax.set_title(f"{task}: probability of improvement over {reference}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_training(task: str, runs: list[RunRecord], path: Path, window: int = 200) -> Path | None:
    fig = _figure(8, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    drawn = False
    for method in _ordered(sorted({r.method for r in runs})):
        curves = [r.training for r in runs if r.method == method and r.training is not None]
        if not curves:
            continue
        shortest = int(min(c[0][-1] for c in curves))
        window = min(window, max(1, shortest // 4))  # short runs get a shorter window
        grid = np.arange(window, shortest + 1, max(1, window // 4))
        # per run: the mean batch reward over the last `window` episodes at each grid point
        smooth = np.array(
            [[c[1][(c[0] > g - window) & (c[0] <= g)].mean() for g in grid] for c in curves]
        )  # [runs, points]
        mean = smooth.mean(axis=0)
        half = 1.96 * smooth.std(axis=0, ddof=1) / np.sqrt(len(curves)) if len(curves) > 1 else 0 * mean
        ax.plot(grid, mean, label=f"{LABELS.get(method, method)} ({len(curves)} seeds)", linewidth=1.4)
        ax.fill_between(grid, mean - half, mean + half, alpha=0.2, linewidth=0)
        drawn = True
    if not drawn:
        return None
    title = f"{task}: training reward (exploration included), mean over seeds with 95% CI"
    return _finish(fig, ax, path, title, "episode", "training reward (moving mean over episodes)")


# ---------------------------------------------------------------------- marl-eval
def marl_eval_data(runs: list[RunRecord]) -> dict[str, Any]:
    """marl-eval's raw-data layout: env -> task -> algorithm -> run_<seed> -> step_<k>
    {step_count, return [episodes]} and absolute_metrics {return [episodes]} (the final test)."""
    out: dict[str, Any] = {}
    for r in runs:
        env = MARL_EVAL_ENV if r.env_id == "MultiRover-v0" else r.env_id.split(":")[0].split(".")[-1]
        node = out.setdefault(env, {}).setdefault(r.task, {}).setdefault(r.method, {})
        entry: dict[str, Any] = {}
        for k, episodes in enumerate(sorted(r.tests)):
            entry[f"step_{k}"] = {"step_count": int(episodes), "return": [float(v) for v in r.tests[episodes]]}
        entry["absolute_metrics"] = {"return": [float(v) for v in r.tests[r.last_episodes]]}
        node[f"run_{r.seed}"] = entry
    return out


# ---------------------------------------------------------------------- the report
def build_report(
    runs: list[RunRecord], out: Path, budgets: list[int] | None = None, reference: str = REFERENCE
) -> tuple[str, list[Path]]:
    """Write every table and figure for `runs` into `out`; returns (report.md's text, files)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    by_task: dict[str, list[RunRecord]] = defaultdict(list)
    for r in runs:
        by_task[r.task].append(r)
    files: list[Path] = []
    sections, csv_rows, finals = [], [], {}
    for task in sorted(by_task, key=lambda t: (t != "default", t)):
        task_runs = by_task[task]
        task_budgets = budgets or default_budgets(task_runs)
        finals[task] = task_budgets[-1]
        table = task_table(task, task_runs, task_budgets, reference)
        csv_rows += table.rows
        text = (
            f"## {task}\n\nGreedy test return on the held-out test starts "
            f"({len(next(iter(task_runs[0].tests.values()))):,} episodes per test); IQM over training seeds with "
            f"95% stratified-bootstrap CIs (rliable); solved = seeds >= {SOLVED}; a run that stopped before a budget "
            "is left out of that column and counted as short.\n\n" + table.markdown
        )
        files.append(atomic_write_text(out / f"{task}.md", text))
        sections.append(text)
        drawn = (
            plot_sample_efficiency(task, task_runs, out / f"{task}_sample_efficiency.png"),
            plot_profiles(task, task_runs, task_budgets[-1], out / f"{task}_performance_profile.png"),
            plot_improvement(task, table, reference, out / f"{task}_probability_of_improvement.png"),
            plot_training(task, task_runs, out / f"{task}_training_curves.png"),
        )
        files += [path for path in drawn if path is not None]
    if len(by_task) > 1:
        agg_text, agg_rows = aggregate_over_tasks(by_task, finals)
        if agg_text:
            sections.append("## All tasks\n\n" + agg_text)
            write_csv_rows(out / "aggregate.csv", agg_rows)
            files.append(out / "aggregate.csv")
    report = "\n".join(sections)
    atomic_write_text(out / "report.md", report)
    write_csv_rows(out / "report.csv", csv_rows)
    write_csv_rows(
        out / "runs.csv",
        [
            {
                "task": r.task,
                "method": r.method,
                "seed": r.seed,
                "last_episodes": r.last_episodes,
                "seconds": r.seconds if r.seconds is not None else "",
                "folder": os.path.relpath(r.folder),
                **{f"test_{b}": (s if (s := r.score_at(b)) is not None else "") for b in (budgets or finals.values())},
            }
            for r in runs
        ],
    )
    atomic_write_text(out / "marl_eval.json", json.dumps(marl_eval_data(runs)))
    files += [out / "report.md", out / "report.csv", out / "runs.csv", out / "marl_eval.json"]
    return report, files


def parse_budgets(text: str) -> list[int]:
    try:
        budgets = [int(b) for b in text.split(",")]
    except ValueError:
        raise ValueError(f"--budgets {text!r}: expected comma-separated episode counts, e.g. 5000,15000") from None
    if not budgets or any(b < 0 for b in budgets) or budgets != sorted(budgets):
        raise ValueError(f"--budgets {text!r}: expected increasing episode counts >= 0")
    return budgets


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m zoo.report", description=__doc__.split("\n")[0])
    parser.add_argument("folders", type=Path, nargs="+", help="run, ablation, experiment or sweep folders")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: FOLDER/report)")
    parser.add_argument(
        "--budgets", default=None, help="episode budgets of the tables (default: 5000 and the runs' own)"
    )
    parser.add_argument("--reference", default=REFERENCE, help="the method others are compared with")
    parser.add_argument(
        "--markdown", type=Path, default=None, help="also write report.md's text to this file (e.g. docs/results/X.md)"
    )
    args = parser.parse_args(argv)
    budgets = parse_budgets(args.budgets) if args.budgets else None
    runs = collect(args.folders)
    out = args.out or args.folders[0] / "report"
    report, files = build_report(runs, out, budgets, args.reference)
    if args.markdown is not None:
        files.append(atomic_write_text(args.markdown, report))
    print(report)
    print(f"wrote {len(files)} files into {out}")
    return out


if __name__ == "__main__":
    run_cli("python -m zoo.report", main, sys.argv[1:])
