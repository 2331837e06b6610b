"""Mixing learners (VDN, QMIX or a registered mixer): centralised training of the agents'
Q-networks through a team value, regressed on the team's Monte Carlo return or on a semi-MDP
TD target (EPyMARL's QLearner over options: the target networks and target mixer at the next
team decision point, discounted by gamma^k); execution stays per agent."""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import torch

from options_rl.learners.acting.exploration import masked_max
from options_rl.learners.algorithms.learner_base import (
    GradientLearner,
    LearnerContext,
    check_finite_loss,
    clip_grad_norms_,
)
from options_rl.learners.algorithms.losses import (
    best_next_values,
    hysteretic_weights,
    mean_weighted_loss,
    target_copy_due,
)
from options_rl.learners.data.joint_buffer import JointReplayBuffer
from options_rl.learners.data.transitions import AgentTransitions, TeamTransitions
from options_rl.learners.networks.mixers import MixerSpec, make_mixer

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
    """Team loss (y - Q_tot)^2, Q_tot = mixer(Q_i(o_i, a_i) for all i, s), hysteretic on the team
    error; y is the team's Monte Carlo return ("mc") or its reward to the next team point plus
    gamma^k times the target mixer of the agents' target values there ("smdp")."""

    def __init__(self, context: LearnerContext) -> None:
        config, q_net = context.config, context.q_net
        self.device = torch.device(context.device)
        spec = MixerSpec(q_net.n_agents, context.state_dim, config.mixer_embed, context.generator)
        self.mixer: torch.nn.Module = make_mixer(config.mixer, spec).to(self.device)
        super().__init__(config, list(q_net.parameters()) + list(self.mixer.parameters()))
        self.q_net, self.q_target, self.rng = q_net, context.q_target, context.rng
        self.mask_fn = context.mask_fn
        td = config.target == "smdp"
        self.target_mixer: torch.nn.Module | None = copy.deepcopy(self.mixer) if td else None
        self.joint_buffer = JointReplayBuffer(config.buffer_size, q_net.n_agents, q_net.obs_dim, context.state_dim, td)

    def store(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> None:
        if team is None:
            raise ValueError("a mixing learner stores team transitions: collect with team=True")
        td_fields = None
        if self.joint_buffer.td:
            td_fields = {key: getattr(team, key) for key in JointReplayBuffer.TD_ARRAYS}
            if any(v is None for v in td_fields.values()):
                raise ValueError("smdp mixer targets need the team's steps to its next decision point")
        self.joint_buffer.extend(team.observations, team.options, team.states, team.returns, team.alive, td_fields)

    # ------------------------------------------------------------------ the update
    def train(self, progress_remaining: float, drawn: np.ndarray | None = None) -> float | None:
        """One gradient step of the agents' Q-networks and the mixer on the team loss, as
        EPyMARL's QLearner.train: sample, targets, loss, clip (one norm over every parameter),
        step, target copy.

        Args:
            progress_remaining: 1 at the start of training, 0 at its end (the schedules).
            drawn: the joint buffer's slots [M] already sampled (a SeedBatch draws every
                seed's first); None: sampled here.

        Returns:
            The team loss, or None while the buffer holds less than a batch.
        """
        cfg = self.config
        self.set_learning_rate(progress_remaining)
        drawn = self.sample_indices() if drawn is None else drawn
        if drawn is None:
            return None
        loss = self.loss(self.batch_at(drawn), progress_remaining)
        value = loss.item()
        check_finite_loss(value, self.updates_done + 1)
        self.optimizer.zero_grad()
        loss.backward()
        clip_grad_norms_(self.parameters, 1, cfg.max_grad_norm)
        self.optimizer.step()
        self.updates_done += 1
        if self.target_mixer is not None and target_copy_due(cfg.target, self.updates_done, cfg.target_update_interval):
            self.q_target.load_state_dict(self.q_net.state_dict())
            self.target_mixer.load_state_dict(self.mixer.state_dict())
        return value

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> torch.Tensor:
        """batch: observations [M, N, D], actions [M, N], states [M, S], returns [M], alive
        [M, N] (and for "smdp" the next point's fields, see team_targets) -> scalar loss."""
        obs = batch["observations"].transpose(0, 1)  # [N, M, D]
        q = self.q_net(obs).gather(-1, batch["actions"].T[..., None]).squeeze(-1).T  # [M, N]
        targets = batch["returns"] if self.target_mixer is None else self.team_targets(batch)
        td = team_td(q, batch["alive"], batch["states"], targets, self.mixer)
        return team_losses(td, self.hysteresis_schedule(progress_remaining), self.config.loss)

    @torch.no_grad()
    def team_targets(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The semi-MDP team targets [M]: y = r + (1 - terminal) gamma^k Q_tot'(next point), where
        Q_tot' is the target mixer (at the next state) of each next-alive agent's target value:
        max over its allowed options (double_q: the online network's pick) for an agent that
        decides there, the target Q-value of its running option for one that goes on with it.

        batch: rewards [M], discounts [M] (gamma^k), next_observations [M, N, D], next_options
        [M, N], next_deciding [M, N], next_alive [M, N], next_states [M, S], terminal [M].
        """
        assert self.target_mixer is not None
        nxt = batch["next_observations"].transpose(0, 1)  # [N, M, D]
        running = self.q_target(nxt).gather(-1, batch["next_options"].T[..., None]).squeeze(-1)  # [N, M]
        best = best_next_values(self.q_net, self.q_target, nxt, self.mask_fn, self.config.double_q)  # [N, M]
        agent_values = torch.where(batch["next_deciding"].T, best, running).T  # [M, N]
        alive = batch["next_alive"]
        next_value = self.target_mixer(
            torch.where(alive, agent_values, torch.zeros_like(agent_values)), batch["next_states"]
        )
        return batch["rewards"] + (~batch["terminal"]).float() * batch["discounts"] * next_value

    @torch.no_grad()
    def team_values(
        self, obs: np.ndarray, alive: np.ndarray, states: np.ndarray, mask: np.ndarray | None = None
    ) -> np.ndarray:
        """The team's value where its episodes were truncated (for the Monte Carlo returns): the
        mixer of each staying agent's best allowed option's Q-value (the others count as 0, as
        in the loss).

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

    # ------------------------------------------------------------------ data
    def batch_at(self, inds: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of tensors at the joint buffer's slots inds [M]: observations [M, N, D],
        actions [M, N], states [M, S], returns [M], alive [M, N]; for "smdp" also the next
        point's fields and discounts [M] = gamma^k."""
        arrays = self.joint_buffer.arrays(inds)
        if self.joint_buffer.td:
            arrays["discounts"] = (self.config.gamma ** arrays["durations"]).astype(np.float32)
        return {k: torch.as_tensor(v, device=self.device) for k, v in arrays.items()}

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
        """The modules beside the Q-networks that the model files keep."""
        out = {"mixer": self.mixer}
        if self.target_mixer is not None:
            out["target_mixer"] = self.target_mixer
        return out
