"""Explaining learned option selectors: decision boundaries and rerun rollout logs."""

from options_rl.explain.decision_boundaries import decision_grid, plot_grid, plot_panel
from options_rl.explain.rerun_log import RerunRolloutLogger, Scene2D, default_blueprint

__all__ = ["RerunRolloutLogger", "Scene2D", "decision_grid", "default_blueprint", "plot_grid", "plot_panel"]
