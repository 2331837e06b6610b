"""Greedy-evaluation tables over seeds, shared by the experiment and the ablation."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from options_rl.common_io import atomic_write_text

SOLVED = 0.9  # a seed "solves" the task when its greedy reward is at least this


def score_at(evaluations: dict[int, float], budget: int, label: str, batch: int = 1) -> float:
    """The greedy reward evaluated at `budget` episodes (runs advance in whole batches, so the
    first evaluation in [budget, budget + batch)); a run that did not reach the budget is
    refused, never given an earlier evaluation in its place."""
    hits = [e for e in evaluations if budget <= e < budget + max(1, batch)]
    if not hits:
        last = max(evaluations, default=0)
        raise ValueError(
            f"{label}: no evaluation at {budget} episodes (the run has evaluations up to {last}); "
            "a shorter run cannot stand in for that budget"
        )
    return evaluations[min(hits)]


def summary_rows(results: list[dict], methods: list[str], episodes: int, key: str = "method") -> list[dict]:
    """Per method: seeds, mean and std (ddof 0) at 5k (when the budget is longer) and at the budget,
    seeds solved at the budget, wall seconds per seed."""
    rows = []
    for method in methods:
        runs = [r for r in results if r["method"] == method]
        if not runs:
            continue

        def at(budget: int, runs: list[dict] = runs, method: str = method) -> np.ndarray:
            return np.array(
                [
                    score_at(r["evaluations"], budget, f"{method} seed {r['seed']}", r.get("episodes_per_batch", 1))
                    for r in runs
                ]
            )

        final = at(episodes)
        row = {
            key: method,
            "seeds": len(runs),
            "final_mean": float(final.mean()),
            "final_std": float(final.std()),
            "solved": int((final >= SOLVED).sum()),
            "seconds_per_seed": float(np.mean([r["seconds"] for r in runs])),
        }
        if episodes > 5000:
            early = at(5000)
            row.update(at5k_mean=float(early.mean()), at5k_std=float(early.std()))
        rows.append(row)
    return rows


def markdown_table(rows: list[dict], episodes: int, key: str = "method", labels: dict[str, str] | None = None) -> str:
    labels = labels or {}
    lines = [
        f"| {key} | seeds | at 5k | at {episodes:,} | solved at {episodes:,} | wall s / seed |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        early = f"{r['at5k_mean']:.3f} +- {r['at5k_std']:.3f}" if "at5k_mean" in r else "-"
        lines.append(
            f"| {labels.get(r[key], r[key])} | {r['seeds']} | {early} | {r['final_mean']:.3f} +- "
            f"{r['final_std']:.3f} | {r['solved']}/{r['seeds']} | {r['seconds_per_seed']:.1f} |"
        )
    return "\n".join(lines) + "\n\n(+- is the standard deviation over seeds, ddof 0.)\n"


def write_csv_rows(path: Path, rows: list[dict]) -> None:
    """Rows of dicts as a CSV (columns sorted), written atomically."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=sorted({k for r in rows for k in r}), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, out.getvalue())
