"""What an OptionSelectors' files hold: the model zip (data + per-agent Q-networks and the
learner's modules) and the checkpoint (networks, optimiser, counters, RNG state and the
buffers, or the replay log that rebuilds them). The file formats are persistence.py's."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
import torch

from options_rl.learners.algorithms.registry import Learner
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.collector import SemiMDPCollector
from options_rl.learners.data.replay_log import ReplayLog, replay_into, replays_as_logged
from options_rl.learners.env_setup import DetachedRunner, is_batched
from options_rl.learners.files.formats import ModelHeader, TrainingState
from options_rl.learners.files.persistence import load_checkpoint_unit, read_model, save_checkpoint_unit, write_zip
from options_rl.learners.kept_networks import KeptNetworks
from options_rl.learners.networks.q_networks import StackedQNetwork
from options_rl.wrappers.batched_options import BatchedOptionRunner


class SelectorModel(Protocol):
    """What the files read from and restore into a model (OptionSelectors is one; typed here so
    that this module, which the model imports, does not import it back)."""

    config: SelectorConfig
    seed: int
    n_agents: int
    n_options: int
    obs_dim: int
    state_dim: int
    option_names: list[str]
    q_net: StackedQNetwork
    q_target: StackedQNetwork
    learner: Learner
    runner: Any
    collector: SemiMDPCollector
    replay_log: ReplayLog | None
    replay_refused: bool
    kept: KeptNetworks | None
    episodes_done: int

    @property
    def agent_names(self) -> list[str] | None: ...

    @property
    def total_episodes(self) -> int: ...

    @property
    def optimizer(self) -> torch.optim.Optimizer: ...

    def batch_seed(self, batch: int) -> int: ...

    def new_replay_log(self) -> ReplayLog | None: ...

    def training_state(self) -> TrainingState: ...

    def restore_training_state(self, state: TrainingState, episodes_done: int) -> None: ...


Model = TypeVar("Model", bound=SelectorModel)


def save_model(model: SelectorModel, path: str | Path) -> Path:
    """The model zip (SB3 save_util layout): JSON data + one SB3-QNetwork state dict per agent
    (and, for a shared network, its own state dict, which loading uses)."""
    params = {f"agent_{a}": model.q_net.agent_state_dict(a) for a in range(model.n_agents)}
    if model.config.parameter_sharing != "none":
        params["shared_q_net"] = model.q_net.state_dict()
    params.update({name: module.state_dict() for name, module in model.learner.modules().items()})
    return write_zip(path, ModelHeader.of(model).to_json(), params)


def load_model(
    cls: Callable[..., Model],
    path: str | Path,
    env: Any = None,
    options: Any = None,
    kept_networks: bool = False,
    **kwargs: Any,
) -> Model:
    """A model saved by `save` or the networks of a checkpoint (`save_checkpoint`'s zip; with
    `kept_networks`, its kept ones instead of the last), over `env` (anything OptionSelectors
    takes), or detached (env None: it acts on observations, with the initiation sets of
    `options` where given)."""
    data, params = read_model(path)
    if kept_networks and "kept_q_net" not in params:
        raise ValueError(f"{path}: holds no kept networks (a checkpoint of a run with keep_best has them)")
    header = ModelHeader.from_json(data, str(path))
    config = header.config
    if env is None:
        env = DetachedRunner(
            int(config.n_parallel_episodes or 1),
            header.n_agents,
            header.obs_dim,
            header.option_names,
            config.gamma,
            header.state_dim or 1,
            None if options is None else list(options),
            header.agent_names,
        )
        options = None
    elif is_batched(env) or isinstance(env, BatchedOptionRunner):  # the env's batch, whatever it was
        config = dataclasses.replace(config, n_parallel_episodes=None)
    model = cls(env, options, config, seed=header.seed, **kwargs)
    made, here = ((header.n_agents, header.n_options, header.obs_dim), (model.n_agents, model.n_options, model.obs_dim))
    if made != here:
        raise ValueError(
            f"{path}: made for {made[0]!r} agents x {made[1]!r} options with {made[2]!r} observation features, "
            f"the env has {here[0]} agents x {here[1]} options with {here[2]}"
        )
    names = [o.name for o in model.runner.options]
    if header.option_names != names:
        raise ValueError(f"{path}: trained with options {header.option_names}, the runner has {names}")
    if kept_networks:
        model.q_net.load_state_dict(params["kept_q_net"])
    elif "q_net" in params and "agent_0" not in params:  # a checkpoint's zip holds the stacked networks
        model.q_net.load_state_dict(params["q_net"])
    else:
        load_agent_networks(model, params, path)
    model.q_target.load_state_dict(model.q_net.state_dict())
    for name, module in model.learner.modules().items():
        if name not in params:
            raise ValueError(f"{path}: parameters of the {name} are missing")
        module.load_state_dict(params[name])
    model.episodes_done = header.episodes_done
    return model


def load_agent_networks(model: SelectorModel, params: dict[str, Any], path: str | Path) -> None:
    """The Q-networks of a model zip: one state dict per agent, or the shared network's."""
    if model.config.parameter_sharing != "none":
        if "shared_q_net" not in params:
            raise ValueError(f"{path}: the shared Q-network's parameters are missing")
        model.q_net.load_state_dict(params["shared_q_net"])
    for a in range(model.n_agents):
        if f"agent_{a}" not in params:
            raise ValueError(f"{path}: parameters of agent {a} are missing")
        if model.config.parameter_sharing == "none":
            model.q_net.load_agent_state_dict(a, params[f"agent_{a}"])


def save_checkpoint(model: SelectorModel, folder: str | Path, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
    """Everything needed to resume (networks, optimiser, buffers, counters, RNG state), as one
    consistent unit, with the caller's JSON `metadata`; returns the checkpoint pointer (file
    names, sha256 and sizes in bytes). Where the replay log covers the buffers, it stands in
    for their observations (replay_log.py), once its newest batch is seen to replay here; where
    it does not, the checkpoint stores the observations themselves (and says so once)."""
    log = model.replay_log
    compact = log is not None and log.covers(model.learner.ring_buffers()) and replay_verified(model)
    arrays = model.learner.buffer_arrays(rebuilt=compact)
    if log is not None and compact:
        arrays.update(log.arrays())
    data = {
        **ModelHeader.of(model).to_json(),
        "metadata": metadata or {},
        **model.training_state().to_json(),
        "replay_log": compact,
    }
    params = {
        "q_net": model.q_net.state_dict(),
        "q_target": model.q_target.state_dict(),
        "optimizer": model.optimizer.state_dict(),
    }
    if model.kept is not None:
        data["kept_networks"] = model.kept.to_json()
        params["kept_q_net"] = model.kept.state
    params.update({name: module.state_dict() for name, module in model.learner.modules().items()})
    return save_checkpoint_unit(folder, model.episodes_done, data, params, arrays)


def replay_verified(model: SelectorModel) -> bool:
    """Whether the replay log's newest batch replays to the observations it logged (a compact
    checkpoint restores only where it does). Checked by replaying it now, with the model's own
    runner; the answer is kept once it is False (the model then writes full checkpoints)."""
    log = model.replay_log
    if log is None or not log.batches or model.replay_refused:
        return False
    if (
        replays_as_logged(model.learner, model.collector, log.batches[-1], log.digest_kind, model.batch_seed)
        is not None
    ):
        return True
    model.replay_refused = True
    warnings.warn(
        f"seed {model.seed}: the episodes of batch {log.batches[-1].index} do not replay to what was trained on, "
        "so checkpoints store the replay buffers' observations instead of rebuilding them (larger files)",
        RuntimeWarning,
        stacklevel=3,
    )
    return False


def load_checkpoint(model: SelectorModel, folder: str | Path) -> dict[str, Any]:
    """Restore the folder's newest complete checkpoint; refuses one of another config or seed.
    Returns the metadata saved with it."""
    data, params, arrays = load_checkpoint_unit(folder)
    header = ModelHeader.from_json(data, str(folder))
    state = TrainingState.from_json(data, str(folder))
    if header.config.to_dict() != model.config.to_dict():
        saved, here = header.config.to_dict(), model.config.to_dict()
        changed = sorted(k for k in here if saved.get(k) != here[k])
        raise ValueError(f"{folder}: the checkpoint was made with another selector config (differs in {changed})")
    if header.seed != model.seed:
        raise ValueError(f"{folder}: the checkpoint is of seed {header.seed}, this run has seed {model.seed}")
    model.q_net.load_state_dict(params["q_net"])
    model.q_target.load_state_dict(params["q_target"])
    model.optimizer.load_state_dict(params["optimizer"])
    for name, module in model.learner.modules().items():
        module.load_state_dict(params[name])
    model.kept = (
        None
        if "kept_networks" not in data
        else KeptNetworks.from_json(data["kept_networks"], params.get("kept_q_net"), str(folder))
    )
    restore_buffers(model, arrays, compact=bool(data.get("replay_log", False)))
    model.restore_training_state(state, header.episodes_done)
    return dict(data.get("metadata", {}))


def restore_buffers(model: SelectorModel, arrays: dict[str, np.ndarray], compact: bool) -> None:
    """The checkpoint's buffers; a compact one's observations replayed from its log (the
    stored fields are put back over the replayed ones)."""
    model.learner.restore_buffers(arrays, rebuilt=compact)
    model.replay_log = model.new_replay_log()  # a log that starts here covers the buffers once they refill
    if not compact:
        return
    if model.replay_log is None:
        raise ValueError(
            "this checkpoint rebuilds its replay by replaying episodes, and this runner's env is not replayable"
        )
    capacities = [b.buffer_size for b in model.learner.ring_buffers()]
    model.replay_log = ReplayLog.from_arrays(capacities, arrays)
    replay_into(model.learner, model.collector, model.replay_log, model.batch_seed)
    model.learner.restore_buffers(arrays, rebuilt=True)
