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
from options_rl.learners.algorithms.learner_base import GradientLearner, LearnerContext
from options_rl.learners.algorithms.losses import best_next_values, hysteretic_weights, mean_weighted_loss
from options_rl.learners.algorithms.seed_stack import SeedStack
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.joint_buffer import JointReplayBuffer
from options_rl.learners.data.ring import stacked_rows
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


def mixing_batch(
    storage: dict[str, np.ndarray], indices: np.ndarray, config: SelectorConfig, device: torch.device
) -> dict[str, torch.Tensor]:
    """The tensors of S seeds' joint decisions at their slots indices [S, M] from storage
    {name: [S, capacity, ...]}: observations [S, M, N, D], actions [S, M, N], states [S, M, S_dim],
    returns [S, M], alive [S, M, N]; with TD targets also the next point's fields and
    discounts [S, M] = gamma^k."""
    rows = stacked_rows(storage, indices)
    if "durations" in rows:
        rows["discounts"] = (config.gamma ** rows["durations"]).astype(np.float32)
    return {k: torch.as_tensor(v, device=device) for k, v in rows.items()}


def seed_agent_q(q_net: torch.nn.Module, obs: torch.Tensor, options: torch.Tensor) -> torch.Tensor:
    """Every seed's agents' Q-values of the given options: obs [S, M, N, D], options [S, M, N]
    -> [S, M, N], from the networks of S * N stacked agents (seed-major)."""
    n_seeds, m, n = options.shape
    if n_seeds == 1:  # a lone seed: views, no copies
        per_agent_obs, per_agent_options = obs[0].transpose(0, 1), options[0].T  # [N, M, D], [N, M]
    else:
        per_agent_obs = obs.transpose(1, 2).reshape(n_seeds * n, m, -1)  # [S * N, M, D]
        per_agent_options = options.transpose(1, 2).reshape(n_seeds * n, m)
    q = q_net(per_agent_obs).gather(-1, per_agent_options[..., None]).squeeze(-1)  # [S * N, M]
    return q.view(n_seeds, n, m).transpose(1, 2)


@torch.no_grad()
def team_targets(stack: SeedStack, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """The semi-MDP team targets [S, M]: y = r + (1 - terminal) gamma^k Q_tot'(next point), where
    Q_tot' is the target mixer (at the next state) of each next-alive agent's target value:
    max over its allowed options (double_q: the online network's pick) for an agent that
    decides there, the target Q-value of its running option for one that goes on with it.

    batch: rewards [S, M], discounts [S, M] (gamma^k), next_observations [S, M, N, D],
    next_options, next_deciding, next_alive [S, M, N], next_states [S, M, S_dim], terminal [S, M].
    """
    assert stack.target_mix is not None
    first = stack.learners[0]
    nxt = batch["next_observations"]
    n_seeds, m, n = batch["next_options"].shape
    running = seed_agent_q(stack.q_target, nxt, batch["next_options"])  # [S, M, N]
    per_agent_next = nxt.transpose(1, 2).reshape(n_seeds * n, m, -1)
    best = best_next_values(stack.q_net, stack.q_target, per_agent_next, first.mask_fn, first.config.double_q)
    best = best.view(n_seeds, n, m).transpose(1, 2)  # [S, M, N]
    agent_values = torch.where(batch["next_deciding"], best, running)
    alive = batch["next_alive"]
    next_value = stack.target_mix(
        torch.where(alive, agent_values, torch.zeros_like(agent_values)), batch["next_states"]
    )
    return batch["rewards"] + (~batch["terminal"]).float() * batch["discounts"] * next_value


def mixing_losses(
    stack: SeedStack, batch: dict[str, torch.Tensor], progress_remaining: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each seed's team loss [S] (the hysteretic mean loss of y - Q_tot, Q_tot the mixer of its
    agents' Q-values, y the team's MC return or its TD target) and the team errors [S, M]."""
    first = stack.learners[0]
    assert stack.mix is not None
    agent_qs = seed_agent_q(stack.q_net, batch["observations"], batch["actions"])  # [S, M, N]
    targets = batch["returns"] if stack.target_mix is None else team_targets(stack, batch)
    td = team_td(agent_qs, batch["alive"], batch["states"], targets, stack.mix)
    return team_losses(td, first.hysteresis_schedule(progress_remaining), first.config.loss), td.detach()


def train_mixing(stack: SeedStack, progress_remaining: float) -> list[float | None]:
    """One gradient step of the agents' Q-networks and the mixer of every seed whose buffer holds
    a batch, as EPyMARL's QLearner.train: sample (each seed with its own generator), targets and
    team loss, clip (one norm per seed over its Q-networks and its mixer), step, target copy.

    Args:
        stack: the seeds' learners and what they train (one learner: its own modules).
        progress_remaining: 1 at the start of training, 0 at its end (the schedules).

    Returns:
        Per seed, its team loss, or None while its buffer holds less than a batch.
    """
    learners, n_seeds = stack.learners, stack.n_seeds
    cfg = learners[0].config
    for learner in learners:
        learner.set_learning_rate(progress_remaining)
    drawn = [learner.sample_indices() for learner in learners]
    ready = [d is not None for d in drawn]
    if not any(ready):
        return [None] * n_seeds
    idle = np.zeros(cfg.batch_size, np.int64)  # an idle seed's rows go unused
    indices = np.stack([idle if d is None else d for d in drawn])  # [S, M]
    batch = mixing_batch(stack.storage, indices, cfg, learners[0].device)
    losses, _ = mixing_losses(stack, batch, progress_remaining)
    # finite check, backward, clip, Adam; each ready seed's update counted and its targets copied when due
    values = stack.gradient_step(losses, ready, cfg.max_grad_norm)
    return [value if is_ready else None for value, is_ready in zip(values, ready)]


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
        self.seed = context.seed
        self.stack = SeedStack([self], independent=False)  # what train() steps: this learner's own parts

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
    def train(self, progress_remaining: float) -> float | None:
        """One gradient step of the Q-networks and the mixer (train_mixing on this learner
        alone); the team loss, or None while the buffer holds less than a batch."""
        return train_mixing(self.stack, progress_remaining)[0]

    def loss(self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0) -> torch.Tensor:
        """The team loss `train` steps on for a batch of `batch_at` (observations [M, N, D],
        actions [M, N], states [M, S], returns [M], alive [M, N], ...): mixing_losses."""
        return mixing_losses(self.stack, {k: v[None] for k, v in batch.items()}, progress_remaining)[0][0]

    def team_targets(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The TD targets [M] of a batch of `batch_at` (see the module's team_targets)."""
        return team_targets(self.stack, {k: v[None] for k, v in batch.items()})[0]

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
        """The batch of tensors at the joint buffer's slots inds [M] (mixing_batch for one seed,
        without its seed axis): observations [M, N, D], actions [M, N], states [M, S], returns
        [M], alive [M, N]; with TD targets also the next point's fields and discounts [M]."""
        batch = mixing_batch(self.stack.storage, np.asarray(inds)[None], self.config, self.device)
        return {k: v[0] for k, v in batch.items()}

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
