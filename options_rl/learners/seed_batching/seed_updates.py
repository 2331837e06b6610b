"""SeedUpdates: one update of every seed of a SeedBatch, each on its own sampled batch.

Each seed samples its own slots with its own generator (as its learner's train_step would),
the rows of every seed are gathered from the joint storage at once, each seed's loss is
computed as its learner computes it (independent: the sum of its agents' mean losses; mixing:
its team loss), and one seed-sliced Adam step on the sum of the losses moves every seed by its
own gradient. Until every seed's buffer holds a batch, the ready seeds update one by one on
their own modules.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from options_rl.learners.algorithms.independent import IndependentLearner, gather_rows, weighted_td
from options_rl.learners.algorithms.learner_base import check_finite_loss
from options_rl.learners.algorithms.losses import mean_weighted_loss, target_copy_due
from options_rl.learners.algorithms.mixing import MixingLearner, team_losses, team_td
from options_rl.learners.data.ring import stacked_rows
from options_rl.learners.networks.mixers import VDNMixer
from options_rl.learners.seed_batching.seed_stacks import SeedStacks, builtin_learner
from options_rl.learners.selectors import OptionSelectors

__all__ = ["SeedUpdates"]


class SeedUpdates:
    """The update half of a SeedBatch over `stacks` (the seeds' stacked networks, mixer,
    optimiser and storage) for `models` (S seeds of one config)."""

    def __init__(self, models: Sequence[OptionSelectors], stacks: SeedStacks, independent: bool) -> None:
        self.models, self.stacks, self.independent = list(models), stacks, independent
        self.config, self.device = self.models[0].config, self.models[0].device
        self.n_seeds, self.n_agents = len(self.models), self.models[0].n_agents

    def train_step(self, progress_remaining: float) -> list[float | None]:
        """One update of every seed; each seed's loss, None for a seed whose buffer is still too
        small."""
        for m in self.models:
            builtin_learner(m).set_learning_rate(progress_remaining)
        drawn = [self._draw(m, progress_remaining) for m in self.models]
        if any(d is None for d in drawn):  # the first batches: the ready seeds one by one
            return self._seed_by_seed(drawn, progress_remaining)
        if self.independent:
            return self._independent_step(drawn, progress_remaining)
        return self._fused_step(self._mixing_losses(self._team_batch(drawn), progress_remaining))

    @staticmethod
    def _draw(model: OptionSelectors, progress_remaining: float) -> Any:
        """The seed's sampled slots and weights (independent) or slots (mixing); None: not ready."""
        learner = builtin_learner(model)
        if isinstance(learner, IndependentLearner):
            return learner.sample_indices(progress_remaining)
        assert isinstance(learner, MixingLearner)
        return learner.sample_indices()

    def _seed_by_seed(self, drawn: list[Any], progress_remaining: float) -> list[float | None]:
        """Each ready seed's update on its own modules and optimiser (exactly its own train)."""
        self.stacks.store_into_seeds()
        out = [
            None if d is None else builtin_learner(m).train(progress_remaining, d) for m, d in zip(self.models, drawn)
        ]
        self.stacks.load_from_seeds()
        return out

    def _independent_step(
        self, drawn: list[tuple[np.ndarray, np.ndarray]], progress_remaining: float
    ) -> list[float | None]:
        indices = [d[0] for d in drawn]
        rows = gather_rows(self.stacks.storage, np.concatenate(indices), self.config.target, self.config.gamma)
        batch = {k: torch.as_tensor(v, device=self.device) for k, v in rows.items()}
        batch["weights"] = torch.as_tensor(np.concatenate([d[1] for d in drawn]), device=self.device)
        return self._fused_step(self._independent_losses(batch, progress_remaining), indices)

    def _fused_step(
        self, losses_td: tuple[torch.Tensor, torch.Tensor], slots: list[np.ndarray] | None = None
    ) -> list[float | None]:
        """One Adam step on the sum of the seeds' losses [S]; then each seed's bookkeeping
        (independent learners: PER priorities at each seed's sampled `slots`)."""
        losses, td = losses_td
        values = losses.detach().cpu().tolist()
        for m, value in zip(self.models, values):
            check_finite_loss(value, m.learner.updates_done + 1, f"seed {m.seed}: ")
        stacks = self.stacks
        stacks.optimizer.zero_grad()
        losses.sum().backward()
        stacks.clip_grad_norms(self.config.max_grad_norm)
        stacks.optimizer.step(self.models[0].learner.optimizer.param_groups[0]["lr"])
        out: list[float | None] = []
        n = self.n_agents
        for s, (m, value) in enumerate(zip(self.models, values)):
            learner = m.learner
            learner.updates_done += 1
            if isinstance(learner, IndependentLearner) and slots is not None:
                learner.update_priorities(slots[s], td[s * n : (s + 1) * n])
                out.append(value / n)
            else:
                out.append(value)
        self._copy_due_targets()
        return out

    def _copy_due_targets(self) -> None:
        """Copy the target networks of the seeds whose own update count calls for it (seeds
        become ready at different batches, so their counts differ): their rows of the stacks."""
        cfg, n = self.config, self.n_agents
        due = [
            s
            for s, m in enumerate(self.models)
            if target_copy_due(cfg.target, m.learner.updates_done, cfg.target_update_interval)
        ]
        if not due:
            return
        with torch.no_grad():
            for target, online in zip(self.stacks.q_target.parameters(), self.stacks.q_net.parameters()):
                for s in due:
                    target[s * n : (s + 1) * n] = online[s * n : (s + 1) * n]

    def _independent_losses(
        self, batch: dict[str, torch.Tensor], progress_remaining: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each seed's loss [S] (the sum of its agents' mean losses, as IndependentLearner.loss)
        and the TD errors [S * N, M], from the seeds' batches stacked over seeds x agents."""
        first = self.models[0].learner
        assert isinstance(first, IndependentLearner)
        hysteresis = first.hysteresis_schedule(progress_remaining)
        td, weight = weighted_td(self.stacks.q_net, self.stacks.q_target, batch, self.config, hysteresis, first.mask_fn)
        per_agent = mean_weighted_loss(td, weight, self.config.loss)
        return per_agent.view(self.n_seeds, -1).sum(dim=1), td.detach()

    def _team_batch(self, indices: list[np.ndarray]) -> dict[str, torch.Tensor]:
        """Every seed's joint decisions at its slots indices[s] [M], stacked over seeds:
        observations [S, M, N, D], actions [S, M, N], states [S, M, S_dim], returns [S, M],
        alive [S, M, N]."""
        rows = stacked_rows(self.stacks.storage, np.stack(indices))
        return {k: torch.as_tensor(v, device=self.device) for k, v in rows.items()}

    def _mixing_losses(
        self, batch: dict[str, torch.Tensor], progress_remaining: float
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each seed's team loss [S] (as MixingLearner.loss) and the team TD errors [S, M], from
        the seeds' batches stacked over seeds (see _team_batch)."""
        hysteresis = builtin_learner(self.models[0]).hysteresis_schedule(progress_remaining)
        n_seeds, n = self.n_seeds, self.n_agents
        obs = batch["observations"]  # [S, M, N, D]
        m = obs.shape[1]
        per_agent_obs = obs.transpose(1, 2).reshape(n_seeds * n, m, -1)  # [S * N, M, D]
        actions = batch["actions"].transpose(1, 2).reshape(n_seeds * n, m)
        q = self.stacks.q_net(per_agent_obs).gather(-1, actions[..., None]).squeeze(-1)  # [S * N, M]
        agent_qs = q.view(n_seeds, n, m).transpose(1, 2)  # [S, M, N]
        mix = self.stacks.mixer if self.stacks.mixer is not None else VDNMixer()
        td = team_td(agent_qs, batch["alive"], batch["states"], batch["returns"], mix)
        return team_losses(td, hysteresis, self.config.loss), td.detach()
