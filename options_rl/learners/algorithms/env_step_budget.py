"""EnvStepBudget: any SB3 algorithm on an option wrapper, stopped and logged in primitive env steps.

SB3 counts one timestep per `env.step`; on an OptionWrapper that is one option choice, which
may run many primitive steps. This callback sums the options' durations
(`info["option_duration"]`, 1 where an env reports none) and stops `learn` once the budget is
spent. OptionDQN counts env steps itself (`timestep_unit="env_step"`); this is for the others
(SB3's DQN and PPO, sb3-contrib's QR-DQN and MaskablePPO).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.callbacks import BaseCallback


class EnvStepBudget(BaseCallback):
    """Stop training once `max_env_steps` primitive env steps are spent; log `time/env_steps`.

    The run stops at the first decision at or past the budget: its last option may run up to
    its `max_steps` beyond it (`env_steps` says how far).

    Args:
        max_env_steps: the budget in primitive env steps (an integer >= 1).
        verbose: SB3's verbosity.
    """

    def __init__(self, max_env_steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(max_env_steps, bool) or not isinstance(max_env_steps, int) or max_env_steps < 1:
            raise ValueError(f"EnvStepBudget: max_env_steps={max_env_steps!r} must be an integer >= 1")
        self.max_env_steps = max_env_steps
        self.env_steps = 0

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals.get("infos", [])
        self.env_steps += sum(int(info.get("option_duration", 1)) for info in infos)
        self.logger.record("time/env_steps", self.env_steps)
        return self.env_steps < self.max_env_steps
