"""Training callbacks in the spirit of SB3's BaseCallback, for option selectors."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from options_rl.learners.selectors import OptionSelectors


class SelectorCallback:
    """Hooks around `OptionSelectors.learn`; `self.model` is set before training starts.
    `on_batch_end` runs after each batch of episodes and its updates; returning False stops
    training there (a consistent point: the batch is stored and learned from)."""

    model: OptionSelectors

    def init_callback(self, model: OptionSelectors) -> None:
        self.model = model

    def on_training_start(self) -> None:
        """Before the first batch."""

    def on_batch_end(self) -> bool:
        return True

    def on_training_end(self) -> None:
        """After the last batch, or after a stop."""


class FunctionCallback(SelectorCallback):
    """A plain `fn(model) -> bool | None` as a callback (False stops training)."""

    def __init__(self, fn: Callable[[OptionSelectors], Any]) -> None:
        self.fn = fn

    def on_batch_end(self) -> bool:
        return self.fn(self.model) is not False


def as_callback(callback: SelectorCallback | Callable[[OptionSelectors], Any] | None) -> SelectorCallback | None:
    if callback is None or isinstance(callback, SelectorCallback):
        return callback
    if callable(callback):
        return FunctionCallback(callback)
    raise TypeError(f"callback must be a SelectorCallback or a callable, got {type(callback).__name__}")
