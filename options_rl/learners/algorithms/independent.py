"""Independent learners: one replay buffer, loss and Adam state per agent (thesis Algorithm 2),
with hysteretic and lenient variants and an optional SMDP bootstrapped target."""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.utils import LinearSchedule

from options_rl.learners.acting.exploration import masked_argmax, masked_max
from options_rl.learners.algorithms.learner_base import GradientLearner
from options_rl.learners.algorithms.leniency import LeniencyTable
from options_rl.learners.algorithms.losses import hysteretic_weights, mean_weighted_loss, target_copy_due
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer
from options_rl.learners.data.ring import stacked_rows
from options_rl.learners.data.transitions import AgentTransitions, TeamTransitions
from options_rl.learners.networks.q_networks import StackedQNetwork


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
    device: torch.device | str = "cpu",
) -> torch.Tensor:
    """[G, M] targets of G stacked agents: MC (or lambda) returns, or the SMDP target
    r + (1 - terminal) * gamma^k * Q_target(s', best allowed o')."""
    with torch.no_grad():
        if config.target in ("mc", "lambda"):  # lambda-returns were computed at collection
            return batch["rewards"]
        nxt = batch["next_observations"]
        next_q = q_target(nxt)
        mask = None if mask_fn is None else torch.as_tensor(mask_fn(nxt.cpu().numpy()), device=device)
        if config.double_q:
            online = q_net(nxt)
            mask_np = None if mask is None else mask.cpu().numpy()
            best = torch.as_tensor(masked_argmax(online.cpu().numpy(), mask_np), device=device)[..., None]
            next_value = next_q.gather(-1, best).squeeze(-1)
        elif mask is not None:
            next_value = next_q.masked_fill(~mask, -torch.inf).max(dim=-1).values
        else:
            next_value = next_q.max(dim=-1).values
        if mask is not None:
            # Where no option may start (as at a terminal state) there is nothing to bootstrap
            # from: the value is 0, not the -inf of an empty max (0 * -inf was NaN) nor the
            # value of a forbidden option (the masked argmax of an empty set).
            next_value = torch.where(mask.any(dim=-1), next_value, torch.zeros_like(next_value))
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
    td = td_targets(q_net, q_target, batch, config, mask_fn, q.device) - q
    return td, batch["weights"] * hysteretic_weights(td.detach(), hysteresis)


class IndependentLearner(GradientLearner):
    """Per agent: its decisions in its own buffer, the mean of its (weighted) errors as its loss.

    The stacked network's loss is the sum of the agents' losses and Adam is elementwise, so the
    agents learn exactly as N separate learners would.
    """

    def __init__(
        self,
        config: SelectorConfig,
        q_net: StackedQNetwork,
        q_target: StackedQNetwork,
        observation_space: spaces.Space,
        rng: np.random.Generator,
        seed: int,
        mask_fn=None,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__(config, q_net.parameters())
        self.device = torch.device(device)
        self.q_net, self.q_target, self.rng = q_net, q_target, rng
        self.n_agents = q_net.n_agents
        self.mask_fn = mask_fn  # obs [..., D] -> allowed options [..., K], for the max of SMDP targets
        self.beta_schedule = LinearSchedule(config.per_beta_initial, 1.0, 1.0)
        self.leniency = (
            LeniencyTable(
                self.n_agents, q_net.n_options, q_net.obs_dim, config.leniency_k, config.leniency_decay, seed=seed
            )
            if config.lenient
            else None
        )
        act_space = spaces.Discrete(q_net.n_options)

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

    def sample(self, progress_remaining: float) -> dict[str, torch.Tensor] | None:
        """A batch per agent, stacked: observations [N, M, D], actions [N, M], rewards [N, M], ...
        (None until every agent's buffer holds a batch)."""
        drawn = self.sample_indices(progress_remaining)
        if drawn is None:
            return None
        return self.batch_at(*drawn)

    def batch_at(self, indices: np.ndarray, weights: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch of tensors at the agents' slots indices [N, M], with importance weights [N, M]."""
        batch = {k: torch.as_tensor(v, device=self.device) for k, v in self.gather(indices).items()}
        batch["weights"] = torch.as_tensor(weights, device=self.device)
        batch["indices"] = torch.as_tensor(indices)  # stays on the CPU: it indexes the numpy buffers
        return batch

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

    def gather(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """Every agent's transitions at its slots indices [N, M] (see gather_rows)."""
        return gather_rows(self.storage, indices, self.config.target, self.config.gamma)

    def adopt_storage(self, storage: dict[str, np.ndarray]) -> None:
        """Hold the buffers in `storage` [N, capacity, ...] (views of a larger array, e.g. every
        seed's), which must already hold their contents."""
        self.storage = storage
        back_buffers(self.buffers, storage)

    # ------------------------------------------------------------------ loss
    def td_targets(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """[N, M] targets: MC returns, or r + (1 - terminal) * gamma^k * Q_target(s', best allowed o')."""
        return td_targets(self.q_net, self.q_target, batch, self.config, self.mask_fn, self.device)

    def loss(
        self, batch: dict[str, torch.Tensor], progress_remaining: float = 1.0
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Sum over agents of each agent's weighted mean loss; also the TD errors [N, M]."""
        td, weight = weighted_td(
            self.q_net, self.q_target, batch, self.config, self.hysteresis_schedule(progress_remaining), self.mask_fn
        )
        if self.leniency is not None:
            agents = np.repeat(np.arange(self.n_agents)[:, None], td.shape[1], axis=1)
            lenient = self.leniency.leniency(
                agents, batch["observations"].cpu().numpy(), batch["actions"].cpu().numpy()
            )
            forgiven = (td.detach().cpu().numpy() < 0) & (self.rng.random(td.shape) < lenient)
            weight = weight * torch.as_tensor(~forgiven, dtype=weight.dtype, device=self.device)
        return mean_weighted_loss(td, weight, self.config.loss).sum(), td.detach()

    def update(self, batch: dict[str, torch.Tensor], progress_remaining: float) -> float:
        """One gradient step on a sampled batch; the mean per-agent loss."""
        loss, td = self.loss(batch, progress_remaining)
        return self.after_update(self.apply(loss), batch, td)

    def after_update(
        self, loss_value: float, batch: dict[str, torch.Tensor], td: torch.Tensor, copy_target: bool = True
    ) -> float:
        """What follows a gradient step (counted in updates_done): PER priorities from the TD
        errors td [N, M], the target network's copy when due (unless the caller copies it);
        returns the mean per-agent loss."""
        for a, buffer in enumerate(self.buffers):
            if isinstance(buffer, PrioritizedOptionReplayBuffer):
                buffer.update_priorities(batch["indices"][a].numpy(), td[a].cpu().numpy())
        cfg = self.config
        if copy_target and target_copy_due(cfg.target, self.updates_done, cfg.target_update_interval):
            self.q_target.load_state_dict(self.q_net.state_dict())
        return loss_value / self.n_agents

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
