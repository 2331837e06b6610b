"""Training callbacks in the spirit of SB3's BaseCallback, for option selectors."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

# The model a callback watches (an OptionSelectors; typed loosely here so that this module,
# which the model imports, does not import it back).
Model = Any


class SelectorCallback:
    """Hooks around `OptionSelectors.learn`; `self.model` is set before training starts.
    `on_batch_end` runs after each batch of episodes and its updates; returning False stops
    training there (a consistent point: the batch is stored and learned from)."""

    model: Model  # the OptionSelectors it watches

    def init_callback(self, model: Model) -> None:
        """Bind the callback to the model it watches (called by `learn`)."""
        self.model = model

    def on_training_start(self) -> None:
        """Before the first batch."""

    def on_batch_end(self) -> bool:
        """After each batch of episodes; return False to stop training."""
        return True

    def on_training_end(self) -> None:
        """After the last batch, or after a stop."""


class FunctionCallback(SelectorCallback):
    """A plain `fn(model) -> bool | None` as a callback (False stops training)."""

    def __init__(self, fn: Callable[[Model], Any]) -> None:
        self.fn = fn

    def on_batch_end(self) -> bool:
        return self.fn(self.model) is not False


def as_callback(callback: SelectorCallback | Callable[[Model], Any] | None) -> SelectorCallback | None:
    if callback is None or isinstance(callback, SelectorCallback):
        return callback
    if callable(callback):
        return FunctionCallback(callback)
    raise TypeError(f"callback must be a SelectorCallback or a callable, got {type(callback).__name__}")


class CallbackList(SelectorCallback):
    """Several callbacks run in order; training stops where any returns False (all still run)."""

    def __init__(self, callbacks: list[SelectorCallback]) -> None:
        self.callbacks = callbacks

    def init_callback(self, model: Model) -> None:
        super().init_callback(model)
        for c in self.callbacks:
            c.init_callback(model)

    def on_training_start(self) -> None:
        for c in self.callbacks:
            c.on_training_start()

    def on_batch_end(self) -> bool:
        results = [c.on_batch_end() for c in self.callbacks]
        return all(r is not False for r in results)

    def on_training_end(self) -> None:
        for c in self.callbacks:
            c.on_training_end()


class ProgressBarCallback(SelectorCallback):
    """A tqdm bar over the episodes of one `learn` (SB3's ProgressBarCallback, without rich)."""

    def on_training_start(self) -> None:
        """Open the bar over the episodes this `learn` will run."""
        try:
            from tqdm.auto import tqdm
        except ImportError as err:  # tqdm comes with the zoo extra and with SB3's
            raise ImportError("progress_bar=True needs tqdm: pip install tqdm") from err
        model = self.model
        self._start = model.episodes_done
        self.bar = tqdm(total=model.total_episodes - model.episodes_done, unit="episode")

    def on_batch_end(self) -> bool:
        """Advance the bar to the episodes done; never stops training."""
        self.bar.update(self.model.episodes_done - self._start - self.bar.n)
        return True

    def on_training_end(self) -> None:
        """Close the bar."""
        self.bar.close()


def with_progress_bar(
    callback: SelectorCallback | Callable[[Model], Any] | None, progress_bar: bool
) -> SelectorCallback | Callable[[Model], Any] | None:
    """The callback, followed by a progress bar where asked."""
    if not progress_bar:
        return callback
    first = as_callback(callback)
    return ProgressBarCallback() if first is None else CallbackList([first, ProgressBarCallback()])
