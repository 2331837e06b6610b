"""The experiment's pictures of one trained team: a rerun recording, a path plot, decision boundaries."""

from __future__ import annotations

from pathlib import Path

from options_rl.zoo.enjoy import enjoy
from options_rl.zoo.explain import explain


def showcase(selector_run: Path, out_dir: Path) -> list[Path]:
    rrd, plots, _ = enjoy(selector_run, n_episodes=1, rrd=out_dir / "rollout.rrd", out_dir=out_dir)
    panel, grid, *_ = explain(selector_run, out_dir=out_dir)
    return [p for p in (rrd, plots[0], panel, grid) if p is not None]
