"""Independent learners: one replay buffer, loss and Adam state per agent (thesis Algorithm 2),
with hysteretic and lenient variants and an optional SMDP bootstrapped target."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.acting.exploration import masked_max
from options_rl.learners.algorithms.learner_base import GradientLearner, LearnerContext
from options_rl.learners.algorithms.leniency import LeniencyTable
from options_rl.learners.algorithms.losses import best_next_values, hysteretic_weights, mean_weighted_loss
from options_rl.learners.algorithms.seed_stack import SeedStack
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer
from options_rl.learners.data.ring import stacked_rows
from options_rl.learners.data.transitions import AgentTransitions, TeamTransitions


def share_storage(buffers: list[OptionReplayBuffer]) -> dict[str, np.ndarray]:
    """Back the agents' (empty) buffers by one array per field, [N, capacity, ...]: each buffer
    keeps working on its own slice (a view), and a batch for every agent is one gather."""
    if any(b.size() for b in buffers):
        raise ValueError("share_storage: the buffers must be empty")
    storage = {}
    for key in OptionReplayBuffer.ARRAYS:
        first = getattr(buffers[0], key)
        storage[key] = np.zeros((len(buffers),) + first.shape, dtype=first.dtype)
    back_buffers(buffers, storage)
    return storage


def back_buffers(buffers: list[OptionReplayBuffer], storage: dict[str, np.ndarray]) -> None:
    """Point each buffer's arrays at its slice of storage [N, capacity, ...] (which must hold
    their contents already)."""
    for key in OptionReplayBuffer.ARRAYS:
        for a, buffer in enumerate(buffers):
            setattr(buffer, key, storage[key][a])


def gather_rows(
    storage: dict[str, np.ndarray], indices: np.ndarray, target: str, gamma: float
) -> dict[str, np.ndarray]:
    """G stacked agents' transitions at their slots indices [G, M] from storage [G, capacity, ...]
    (see stacked_rows): observations [G, M, D], actions [G, M], rewards [G, M] (and for SMDP
    targets next_observations, dones, discounts)."""
    keys = ["observations", "actions", "rewards"]
    if target == "smdp":
        keys += ["next_observations", "dones", "durations"]
    rows = stacked_rows({k: storage[k] for k in keys}, indices)  # each [G, M, 1, ...] (SB3's env axis)
    out = {
        "observations": rows["observations"][:, :, 0],
        "actions": rows["actions"][:, :, 0, 0].astype(np.int64),
        "rewards": rows["rewards"][:, :, 0],
    }
    if target == "smdp":
        out["next_observations"] = rows["next_observations"][:, :, 0]
        out["dones"] = rows["dones"][:, :, 0]
        out["discounts"] = (gamma ** rows["durations"][:, :, 0]).astype(np.float32)
    return out


def td_targets(
    q_net: torch.nn.Module,
    q_target: torch.nn.Module,
    batch: dict[str, torch.Tensor],
    config: SelectorConfig,
    mask_fn=None,
) -> torch.Tensor:
    """[G, M] targets of G stacked agents: MC (or lambda) returns, or the SMDP target
    r + (1 - terminal) * gamma^k * Q_target(s', best allowed o')."""
    if config.target in ("mc", "lambda"):  # lambda-returns were computed at collection
        return batch["rewards"]
    next_value = best_next_values(q_net, q_target, batch["next_observations"], mask_fn, config.double_q)
    return batch["rewards"] + (1 - batch["dones"]) * batch["discounts"] * next_value


def weighted_td(
    q_net: torch.nn.Module,
    q_target: torch.nn.Module,
    batch: dict[str, torch.Tensor],
    config: SelectorConfig,
    hysteresis: float,
    mask_fn=None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """TD errors td [G, M] of G stacked agents' Q(o, a) against their targets, and each error's
    weight [G, M] (importance weights x hysteresis)."""
    q = q_net(batch["observations"]).gather(-1, batch["actions"][..., None]).squeeze(-1)
    td = td_targets(q_net, q_target, batch, config, mask_fn) - q
    return td, batch["weights"] * hysteretic_weights(td.detach(), hysteresis)


def independent_batch(
    storage: dict[str, np.ndarray],
    indices: np.ndarray,
    weights: np.ndarray,
    config: SelectorConfig,
    device: torch.device,
) -> dict[str, torch.Tensor]:
    """The tensors of G stacked agents' transitions at their slots indices [G, M] (see
    gather_rows), with importance weights [G, M]."""
    rows = gather_rows(storage, indices, config.target, config.gamma)
    batch = {k: torch.as_tensor(v, device=device) for k, v in rows.items()}
    batch["weights"] = torch.as_tensor(weights, device=device)
    return batch


def independent_losses(
    stack: SeedStack, batch: dict[str, torch.Tensor], progress_remaining: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each seed's loss [S] (the sum over its agents of each agent's mean loss, weighted by
    importance weights, hysteresis and leniency, of its TD errors against MC / lambda returns or
    r + (1 - terminal) gamma^k max Q_target(s', o')), and the errors [S * N, M]."""
    first = stack.learners[0]
    cfg = first.config
    hysteresis = first.hysteresis_schedule(progress_remaining)
    td, weight = weighted_td(stack.q_net, stack.q_target, batch, cfg, hysteresis, first.mask_fn)
    if first.leniency is not None:  # (a lone seed: SeedBatch refuses lenient learners)
        weight = weight * first.not_forgiven(batch, td.detach())
    per_agent = mean_weighted_loss(td, weight, cfg.loss)  # [S * N]
    return per_agent.view(stack.n_seeds, -1).sum(dim=1), td.detach()


def train_independent(stack: SeedStack, progress_remaining: float) -> list[float | None]:
    """One gradient step of every seed whose buffers hold a batch, as SB3's DQN.train: sample
    (each seed with its own generator), targets and loss, clip, step, PER priorities, target copy.

    Args:
        stack: the seeds' learners and what they train (one learner: its own modules).
        progress_remaining: 1 at the start of training, 0 at its end (the schedules).

    Returns:
        Per seed, the mean of its agents' losses, or None while a buffer holds less than a batch.
    """
    learners, n_seeds = stack.learners, stack.n_seeds
    cfg, n_agents = learners[0].config, learners[0].n_agents
    for learner in learners:
        learner.set_learning_rate(progress_remaining)
    drawn = [learner.sample_indices(progress_remaining) for learner in learners]
    ready = [d is not None for d in drawn]
    if not any(ready):
        return [None] * n_seeds
    if n_seeds == 1:
        indices, weights = drawn[0]
    else:
        idle = (np.zeros((n_agents, cfg.batch_size), np.int64), np.ones((n_agents, cfg.batch_size), np.float32))
        indices = np.concatenate([(d or idle)[0] for d in drawn])  # [S * N, M]; an idle seed's rows go unused
        weights = np.concatenate([(d or idle)[1] for d in drawn])
    batch = independent_batch(stack.storage, indices, weights, cfg, learners[0].device)
    losses, td = independent_losses(stack, batch, progress_remaining)
    # finite check, backward, clip, Adam; each ready seed's update counted and its target copied when due
    values = stack.gradient_step(losses, ready, cfg.max_grad_norm)
    for s, learner in enumerate(learners):
        if ready[s]:
            learner.update_priorities(drawn[s][0], td[s * n_agents : (s + 1) * n_agents])
    return [value / n_agents if is_ready else None for value, is_ready in zip(values, ready)]


class IndependentLearner(GradientLearner):
    """Per agent: its decisions in its own buffer, the mean of its (weighted) errors as its loss.

    The stacked network's loss is the sum of the agents' losses, each agent's gradient is
    clipped on its own and Adam is elementwise, so the agents learn exactly as N separate
    learners would.
    """

    def __init__(self, context: LearnerContext) -> None:
        config, q_net = context.config, context.q_net
        super().__init__(config, q_net.parameters())
        self.device = torch.device(context.device)
        self.q_net, self.q_target, self.rng = q_net, context.q_target, context.rng
        self.n_agents = q_net.n_agents
        self.mask_fn = context.mask_fn  # obs [..., D] -> allowed options [..., K], for the max of SMDP targets
        # Per-agent networks clip per agent; a shared network is one learner's (SB3's one norm).
        self.clip_groups = self.n_agents if config.parameter_sharing == "none" else 1
        self.beta_schedule = LinearSchedule(config.per_beta_initial, 1.0, 1.0)
        self.leniency = (
            LeniencyTable(
                self.n_agents,
                q_net.n_options,
                q_net.obs_dim,
                config.leniency_k,
                config.leniency_decay,
                seed=context.seed,
            )
            if config.lenient
            else None
        )
        act_space = spaces.Discrete(q_net.n_options)
        observation_space = context.observation_space

        def make_buffer() -> OptionReplayBuffer:
            if config.replay == "prioritized":
                return PrioritizedOptionReplayBuffer(
                    config.buffer_size,
                    observation_space,
                    act_space,
                    gamma=config.gamma,
                    alpha=config.per_alpha,
                    eps=config.per_eps,
                )
            return OptionReplayBuffer(
                config.buffer_size, observation_space, act_space, gamma=config.gamma, handle_timeout_termination=False
            )

        self.buffers = [make_buffer() for _ in range(self.n_agents)]
        self.storage = share_storage(self.buffers)
        self.seed = context.seed
        self.stack = SeedStack([self], independent=True)  # what train() steps: this learner's own parts

    # ------------------------------------------------------------------ the update
    def train(self, progress_remaining: float) -> float | None:
        """One gradient step of every agent (train_independent on this learner alone); the mean
        of the agents' losses, or None while a buffer holds less than a batch."""
        return train_independent(self.stack, progress_remaining)[0]

    def loss(
        self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The loss `train` steps on for a batch of `batch_at` (independent_losses), and the TD
        errors [N, M]."""
        losses, td = independent_losses(self.stack, batch, progress_remaining)
        return losses.sum(), td

    def not_forgiven(self, batch: dict[str, torch.Tensor], td: torch.Tensor) -> torch.Tensor:
        """Lenient learners: 0 where a target below Q is forgiven (probability 1 - exp(-k T(s, o))), else 1 [N, M]."""
        assert self.leniency is not None
        agents = np.repeat(np.arange(self.n_agents)[:, None], td.shape[1], axis=1)
        lenient = self.leniency.leniency(agents, batch["observations"].cpu().numpy(), batch["actions"].cpu().numpy())
        forgiven = (td.cpu().numpy() < 0) & (self.rng.random(td.shape) < lenient)
        return torch.as_tensor(~forgiven, dtype=torch.float32, device=self.device)

    def update_priorities(self, indices: np.ndarray, td: torch.Tensor) -> None:
        """PER: each agent's sampled slots indices [N, M] get their new TD errors td [N, M]."""
        for a, buffer in enumerate(self.buffers):
            if isinstance(buffer, PrioritizedOptionReplayBuffer):
                buffer.update_priorities(np.asarray(indices[a]), td[a].cpu().numpy())

    # ------------------------------------------------------------------ data
    def store(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> None:
        if self.leniency is not None:
            self.leniency.visit(agents.agent, agents.observations, agents.options)
        for a, buffer in enumerate(self.buffers):
            mine = agents.of_agent(a)
            buffer.extend(
                mine.observations,
                mine.options,
                mine.returns,
                mine.next_observations,
                mine.terminal.astype(np.float32),
                mine.durations,
            )

    def batch_at(self, indices: np.ndarray, weights: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of tensors at the agents' slots indices [N, M], with importance weights [N, M]."""
        return independent_batch(self.storage, indices, weights, self.config, self.device)

    def sample_indices(self, progress_remaining: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Each agent's sampled slots [N, M] (uniform, or by priority) and importance weights
        [N, M], drawn agent by agent; None until every agent's buffer holds a batch."""
        cfg = self.config
        sizes = [b.size() for b in self.buffers]
        if min(sizes) < cfg.batch_size:
            return None
        if cfg.replay != "prioritized":  # one draw per agent, in agent order; weights all 1
            uniform = np.stack([self.rng.integers(0, size, cfg.batch_size) for size in sizes])
            return uniform, np.ones(uniform.shape, np.float32)
        indices, weights = [], []
        beta = self.beta_schedule(progress_remaining)
        for buffer in self.buffers:
            assert isinstance(buffer, PrioritizedOptionReplayBuffer)
            inds, w = buffer.sample_indices(cfg.batch_size, beta, self.rng)
            indices.append(inds)
            weights.append(w)
        return np.stack(indices), np.stack(weights)

    def adopt_storage(self, storage: dict[str, np.ndarray]) -> None:
        """Hold the buffers in `storage` [N, capacity, ...] (views of a larger array, e.g. every
        seed's), which must already hold their contents."""
        self.storage = storage
        back_buffers(self.buffers, storage)

    @torch.no_grad()
    def bootstrap_values(self, agent: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """max over allowed options of agent[m]'s target network at next_obs[m] [M, D] -> [M]
        (Monte Carlo targets keep no target network: the online one)."""
        if len(agent) == 0:
            return np.zeros(0)
        x = torch.as_tensor(np.ascontiguousarray(next_obs), dtype=torch.float32, device=self.device)
        net = self.q_net if self.config.target == "mc" else self.q_target
        q = net(x[None].expand(self.n_agents, -1, -1)).cpu().numpy()  # [N, M, K]
        q = q[agent, np.arange(len(agent))]  # [M, K]: each row from its own agent's network
        return masked_max(q, None if self.mask_fn is None else self.mask_fn(next_obs))

    # ------------------------------------------------------------------ checkpoints
    def rows_stored(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> np.ndarray:
        """How many rows `store` adds to each of `ring_buffers()` [N]."""
        return np.bincount(agents.agent, minlength=len(self.buffers))

    def ring_buffers(self) -> list[OptionReplayBuffer]:
        return list(self.buffers)

    def buffer_arrays(self, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """The buffers' checkpoint arrays (with `rebuilt`, not what a replay log rebuilds)."""
        bootstrap = self.config.target == "smdp"
        arrays = {
            f"agent{a}/{k}": v for a, b in enumerate(self.buffers) for k, v in b.state(bootstrap, rebuilt).items()
        }
        if self.leniency is not None:
            arrays["leniency/temperature"] = self.leniency.temperature
        return arrays

    def restore_buffers(self, arrays: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        for a, buffer in enumerate(self.buffers):
            prefix = f"agent{a}/"
            buffer.restore({k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}, rebuilt)
        if self.leniency is not None:
            self.leniency.temperature[...] = arrays["leniency/temperature"]

    def modules(self) -> dict[str, torch.nn.Module]:
        return {}
