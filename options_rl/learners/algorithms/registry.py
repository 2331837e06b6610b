"""The learner registry (EPyMARL's learners REGISTRY): `SelectorConfig.learner` names the
class that OptionSelectors builds from a LearnerContext. A new learner is one module with a
class that has the members of `Learner`, and one `register_learner` call."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from options_rl.learners.algorithms.independent import IndependentLearner
from options_rl.learners.algorithms.learner_base import LearnerContext
from options_rl.learners.algorithms.mixing import MixingLearner
from options_rl.learners.config import SelectorConfig
from options_rl.learners.data.transitions import AgentTransitions, TeamTransitions


@runtime_checkable
class Learner(Protocol):
    """What OptionSelectors asks of a learner (IndependentLearner and MixingLearner are two)."""

    config: SelectorConfig
    parameters: list[torch.nn.Parameter]  # what the optimiser steps (checked finite after each batch)
    optimizer: torch.optim.Optimizer
    updates_done: int  # gradient steps so far (kept by checkpoints)

    def store(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> None:
        """Put one collected batch's transitions into the replay buffers.

        Args:
            agents: the batch's per-agent option decisions.
            team: its team decision points (collected where a mixer is configured), or None.
        """

    def train(self, progress_remaining: float) -> float | None:
        """One gradient step (1 -> 0 over training); its loss, or None while the buffers are too small."""

    def check_parameters(self) -> None:
        """Raise NonFiniteTrainingError where a parameter is NaN or infinite."""

    def rows_stored(self, agents: AgentTransitions, team: TeamTransitions | None = None) -> np.ndarray:
        """How many rows `store` adds to each of ring_buffers() [R].

        Args:
            agents: the batch's per-agent option decisions.
            team: its team decision points, or None.
        """

    def ring_buffers(self) -> list[Any]:
        """The replay buffers (pos, buffer_size, size()) that compact checkpoints replay into."""

    def buffer_arrays(self, rebuilt: bool = False) -> dict[str, np.ndarray]:
        """The buffers' checkpoint arrays (with `rebuilt`, not what a replay log rebuilds)."""

    def restore_buffers(self, arrays: dict[str, np.ndarray], rebuilt: bool = False) -> None:
        """Inverse of buffer_arrays.

        Args:
            arrays: what buffer_arrays gave.
            rebuilt: the arrays leave out what a replay log rebuilds (compact checkpoints).
        """

    def modules(self) -> dict[str, torch.nn.Module]:
        """Modules beside the Q-networks that the model files keep (a mixer), by name."""


LEARNERS: dict[str, type] = {"independent": IndependentLearner, "mixing": MixingLearner}


def register_learner(name: str, cls: type, replace: bool = False) -> None:
    """Make `SelectorConfig(learner=name)` build `cls(context)` (a LearnerContext).

    Args:
        name: the config's value ("auto" is taken: independent without a mixer, else mixing).
        cls: a class whose instances have the members of `Learner`.
        replace: allow replacing a registered learner (else a repeated name is refused).
    """
    if not isinstance(name, str) or not name or name == "auto":
        raise ValueError(f"register_learner: name={name!r} must be a non-empty string other than 'auto'")
    if name in LEARNERS and not replace:
        raise ValueError(f"register_learner: {name!r} is already registered (replace=True replaces it)")
    methods = ("store", "train", "check_parameters", "rows_stored", "ring_buffers", "buffer_arrays", "restore_buffers")
    missing = [m for m in (*methods, "modules") if not callable(getattr(cls, m, None))]
    if missing:
        raise TypeError(f"register_learner({name!r}): {cls!r} lacks the Learner methods {missing}")
    LEARNERS[name] = cls


def learner_name(config: SelectorConfig) -> str:
    """The registry name the config asks for ("auto": "independent" without a mixer, else "mixing")."""
    if config.learner != "auto":
        return config.learner
    return "independent" if config.mixer == "none" else "mixing"


def make_learner(context: LearnerContext) -> Learner:
    """The registered learner of context.config built from the context."""
    name = learner_name(context.config)
    if name not in LEARNERS:
        raise ValueError(f"learner={name!r} is not registered: one of {sorted(LEARNERS)} (register_learner adds one)")
    return LEARNERS[name](context)
