"""Options for agent groups (agent_groups.py): each group's options over the batched rows of
an env whose agents form groups of different spaces. An option of group g reads the first D_g
entries of a row, may start only where the row's group entry is set, and returns an action of
its group's space (padded to the groups' common width where a group acts in a Box).

    options = group_options({"speaker": speaker_lib, "listener": listener_lib}, env.groups)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from options_rl.options import Option, OptionLibrary
from options_rl.options.option import SensorThreshold
from options_rl.wrappers.agent_groups import AgentGroups, check_group_names

__all__ = ["check_group_options", "group_options"]


class GroupPolicy:
    """An option's policy on its group's part of a batched row; the action padded to the
    groups' common width where a group acts in a Box."""

    batched = True

    def __init__(self, option: Option, obs_dim: int, action_width: int | None) -> None:
        self.option, self.obs_dim, self.action_width = option, obs_dim, action_width

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        action = np.asarray(self.option.act_batch(obs[..., : self.obs_dim]))
        if self.action_width is None:
            return action
        lead: tuple[int, ...] = obs.shape[:-1]
        flat = action.reshape(lead + (-1,)).astype(np.float64)
        padded = np.zeros(lead + (self.action_width,))
        padded[..., : flat.shape[-1]] = flat
        return padded


class OnOwnObservation:
    """A termination predicate of a group's option, on the group's part of a batched row."""

    batched = True

    def __init__(self, option: Option, obs_dim: int) -> None:
        self.option, self.obs_dim = option, obs_dim

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.option.terminates_batch(np.asarray(obs)[..., : self.obs_dim])


class InGroup:
    """Initiation set: the row belongs to the group (its one-hot entry is set), and the option's
    own initiation set, if any, holds on the group's part of the row."""

    batched = True

    def __init__(self, option: Option, obs_dim: int, column: int) -> None:
        self.option, self.obs_dim, self.column = option, obs_dim, column

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        member = obs[..., self.column] > 0.5
        if self.option.initiation is None:
            return member
        return member & self.option.can_start_batch(obs[..., : self.obs_dim])


def group_options(libraries: Mapping[str, Sequence[Option]], groups: AgentGroups) -> OptionLibrary:
    """One option list for an env of several groups: each group's options, in the groups' order,
    named "group.option", each reading its group's part of the rows and starting only for its
    group's agents (see the module docstring).

    Args:
        libraries: group name -> that group's options (an OptionLibrary or a list of Option), one
            for every group.
        groups: the env's groups (`VectorParallelEnv.groups`, or AgentGroups.of_env).

    Returns:
        An OptionLibrary of K = sum of K_g options over the batched rows (it runs and trains; it is
        not saved: save each group's library).
    """
    check_group_names(libraries, groups, f"libraries for groups {sorted(libraries)}")
    if groups.homogeneous:
        return _as_library(libraries[groups.names[0]], groups)
    options = []
    for g, name in enumerate(groups.names):
        d = groups.obs_dims[g]
        for option in libraries[name]:
            # A SensorThreshold reads indices below D_g, which the padded row keeps in place:
            # kept as it is, the runner's one-gather threshold table still applies.
            termination: Any = option.termination
            if termination is not None and not isinstance(termination, SensorThreshold):
                termination = OnOwnObservation(option, d)
            grouped = Option(
                GroupPolicy(option, d, groups.action_width if groups.pads_actions else None),
                name=f"{name}.{option.name}",
                max_steps=option.max_steps,
                termination=termination,
                initiation=InGroup(option, d, groups.one_hot_start + g),
            )
            grouped.group = name  # type: ignore[attr-defined]
            options.append(grouped)
    return OptionLibrary(
        options,
        observation_space=groups.observation_space,
        action_space=groups.action_space,
        env_config={},
        training={"groups": {n: list(m) for n, m in zip(groups.names, groups.members)}},
    )


def _as_library(options: Sequence[Option], groups: AgentGroups) -> OptionLibrary:
    if isinstance(options, OptionLibrary):
        return options
    return OptionLibrary(list(options), observation_space=groups.observation_space, action_space=groups.action_space)


def check_group_options(options: Sequence[Any], groups: AgentGroups | None) -> None:
    """Refuse options that were not made for the env's groups (ValueError naming them): where
    agents form several groups, every option must come from `group_options` for those groups."""
    if groups is None or groups.homogeneous:
        return
    strangers = [o.name for o in options if getattr(o, "group", None) not in groups.names]
    if strangers:
        raise ValueError(
            f"options {strangers[:3]}{' ...' if len(strangers) > 3 else ''} belong to no group of this env, whose "
            f"agents form groups {groups.describe()} with different spaces: build the options with "
            "group_options({group: its library, ...}, env.groups)"
        )
