"""Mixing learners (VDN, QMIX): centralised training of the agents' Q-networks through a team
value regressed on the team's Monte Carlo return; execution stays per agent."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from options_rl.learners.acting.exploration import masked_max
from options_rl.learners.algorithms.learner_base import GradientLearner
from options_rl.learners.algorithms.losses import hysteretic_weights, mean_weighted_loss
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.joint_buffer import JointReplayBuffer
from options_rl.learners.data.transitions import AgentTransitions, TeamTransitions
from options_rl.learners.networks.mixers import QMixer, VDNMixer
from options_rl.learners.networks.q_networks import StackedQNetwork

# agent Q-values [..., M, N], states [..., M, S] -> team values [..., M]
Mix = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def team_td(
    agent_qs: torch.Tensor, alive: torch.Tensor, states: torch.Tensor, returns: torch.Tensor, mix: Mix
) -> torch.Tensor:
    """The team TD errors G - Q_tot [..., M], Q_tot = mix(Q_i masked by alive, s).

    Args:
        agent_qs: [..., M, N] each agent's Q-value of the option it was running.
        alive: [..., M, N] bool, which agents were still in the episode: a departed agent's
            Q-value enters the mixer as 0, so no reward earned after it left is credited to it.
        states: [..., M, S] the global states.
        returns: [..., M] the team's return from each decision point on.
        mix: the mixer (VDN's sum or QMIX's monotonic network).
    """
    return returns - mix(torch.where(alive, agent_qs, torch.zeros_like(agent_qs)), states)


def team_losses(td: torch.Tensor, hysteresis: float, loss: str) -> torch.Tensor:
    """The mean hysteretic loss over the last axis of td [..., M] -> [...] (one per batch)."""
    weight = hysteretic_weights(td.detach(), hysteresis)
    return mean_weighted_loss(td, weight, loss)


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
        self.joint_buffer.extend(team.observations, team.options, team.states, team.returns, team.alive)

    @torch.no_grad()
    def team_values(
        self, obs: np.ndarray, alive: np.ndarray, states: np.ndarray, mask: np.ndarray | None = None
    ) -> np.ndarray:
        """The team's value where its episodes were truncated: the mixer of each staying agent's
        best allowed option's Q-value (the others count as 0, as in the loss).

        Args:
            obs: [E, N, D] the agents' final observations.
            alive: [E, N] bool, the agents still in the episode until the truncation.
            states: [E, S] the global states there.
            mask: [E, N, K] bool, the options that may start there (None: all); an agent
                that may start none adds 0.
        Returns:
            [E] float64.
        """
        x = torch.as_tensor(np.ascontiguousarray(np.swapaxes(obs, 0, 1)), dtype=torch.float32, device=self.device)
        q = self.q_net(x).transpose(0, 1).cpu().numpy()  # [E, N, K]
        best = torch.as_tensor(masked_max(q, mask), dtype=torch.float32, device=self.device)  # [E, N]
        alive_t = torch.as_tensor(alive, device=self.device)
        state_t = torch.as_tensor(np.asarray(states, dtype=np.float32), device=self.device)
        zero = torch.zeros(len(obs), device=self.device)
        return -team_td(best, alive_t, state_t, zero, self.mixer).cpu().numpy().astype(float)

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> torch.Tensor:
        """batch: observations [M, N, D], actions [M, N], states [M, S], returns [M], alive
        [M, N] -> scalar loss."""
        obs = batch["observations"].transpose(0, 1)  # [N, M, D]
        q = self.q_net(obs).gather(-1, batch["actions"].T[..., None]).squeeze(-1).T  # [M, N]
        td = team_td(q, batch["alive"], batch["states"], batch["returns"], self.mixer)
        return team_losses(td, self.hysteresis_schedule(progress_remaining), self.config.loss)

    def sample(self, progress_remaining: float = 1.0) -> dict[str, torch.Tensor] | None:
        """A batch of joint decisions (observations [M, N, D], actions [M, N], states [M, S],
        returns [M], alive [M, N]), or None while the buffer holds fewer than batch_size."""
        inds = self.sample_indices()
        return None if inds is None else self.batch_at(inds)

    def batch_at(self, inds: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of tensors at the joint buffer's slots inds [M] (see `sample`)."""
        return {k: torch.as_tensor(v, device=self.device) for k, v in self.joint_buffer.arrays(inds).items()}

    def sample_indices(self) -> np.ndarray | None:
        """The slots [M] of the next batch, or None while the buffer holds fewer than batch_size:
        uniform, but for round(above_median_replay * M) of them drawn uniformly among the
        decisions whose return beats the buffer's median (where there is one), placed last."""
        size, batch = self.joint_buffer.size(), self.config.batch_size
        if size < batch:
            return None
        if self.config.above_median_replay == 0:
            return self.rng.integers(0, size, batch)
        better = self.joint_buffer.above_median_slots()
        n_better = round(self.config.above_median_replay * batch) if len(better) else 0
        uniform = self.rng.integers(0, size, batch - n_better)
        return np.concatenate([uniform, better[self.rng.integers(0, len(better), n_better)]]) if n_better else uniform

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
