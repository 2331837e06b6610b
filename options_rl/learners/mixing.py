"""Mixing learners (VDN, QMIX): centralised training of the agents' Q-networks through a team
value regressed on the team's Monte Carlo return; execution stays per agent."""

from __future__ import annotations

import numpy as np
import torch

from options_rl.learners.buffers import JointReplayBuffer
from options_rl.learners.config import SelectorConfig
from options_rl.learners.learner_base import GradientLearner
from options_rl.learners.losses import elementwise_loss, hysteretic_weights
from options_rl.learners.mixers import QMixer, VDNMixer
from options_rl.learners.networks import StackedQNetwork
from options_rl.learners.transitions import AgentTransitions, TeamTransitions


class MixingLearner(GradientLearner):
    """Team loss (G - Q_tot)^2, Q_tot = mixer(Q_i(o_i, a_i) for all i, s), hysteretic on the team error."""

    def __init__(
        self,
        config: SelectorConfig,
        q_net: StackedQNetwork,
        state_dim: int,
        rng: np.random.Generator,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ) -> None:
        self.device = torch.device(device)
        self.mixer: torch.nn.Module = (
            VDNMixer()
            if config.mixer == "vdn"
            else QMixer(q_net.n_agents, state_dim, config.mixer_embed, generator=generator)
        ).to(self.device)
        super().__init__(config, list(q_net.parameters()) + list(self.mixer.parameters()))
        self.q_net, self.rng = q_net, rng
        self.joint_buffer = JointReplayBuffer(config.buffer_size, q_net.n_agents, q_net.obs_dim, state_dim)

    def store(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> None:
        if team is None:
            raise ValueError("a mixing learner stores team transitions: collect with team=True")
        self.joint_buffer.extend(team.observations, team.options, team.states, team.returns)

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> torch.Tensor:
        """batch: observations [M, N, D], actions [M, N], states [M, S], returns [M] -> scalar loss."""
        obs = batch["observations"].transpose(0, 1)  # [N, M, D]
        q = self.q_net(obs).gather(-1, batch["actions"].T[..., None]).squeeze(-1).T  # [M, N]
        td = batch["returns"] - self.mixer(q, batch["states"])
        weight = hysteretic_weights(td.detach(), self.hysteresis_schedule(progress_remaining))
        return (weight * elementwise_loss(td, self.config.loss)).mean()

    def sample(self, progress_remaining: float = 1.0) -> dict[str, torch.Tensor] | None:
        """A batch of joint decisions (observations [M, N, D], actions [M, N], states [M, S],
        returns [M]), or None while the buffer holds fewer than batch_size."""
        inds = self.sample_indices()
        return None if inds is None else self.batch_at(inds)

    def batch_at(self, inds: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of tensors at the joint buffer's slots inds [M] (see `sample`)."""
        return {k: torch.as_tensor(v, device=self.device) for k, v in self.joint_buffer.arrays(inds).items()}

    def sample_indices(self) -> np.ndarray | None:
        """The slots [M] of the next batch (uniform), or None while the buffer holds fewer than batch_size."""
        if self.joint_buffer.size() < self.config.batch_size:
            return None
        return self.rng.integers(0, self.joint_buffer.size(), self.config.batch_size)

    def update(self, batch: dict[str, torch.Tensor], progress_remaining: float) -> float:
        """One gradient step on a sampled batch; the team loss."""
        return self.apply(self.loss(batch, progress_remaining))

    def rows_stored(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> np.ndarray:
        """How many rows `store` adds to each of `ring_buffers()` [1]."""
        return np.array([0 if team is None else len(team)])

    def ring_buffers(self) -> list[JointReplayBuffer]:
        return [self.joint_buffer]

    def buffer_arrays(self, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """The joint buffer's checkpoint arrays (with `rebuilt`, not what a replay log rebuilds)."""
        return {f"joint/{k}": v for k, v in self.joint_buffer.state(rebuilt).items()}

    def restore_buffers(self, arrays: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        self.joint_buffer.restore({k[6:]: v for k, v in arrays.items() if k.startswith("joint/")}, rebuilt)

    def modules(self) -> dict[str, torch.nn.Module]:
        return {"mixer": self.mixer}
