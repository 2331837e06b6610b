"""OptionSelectors' file methods, SB3-style (`save`, `load`, checkpoints): thin entries to
selector_files, which says what each file holds (persistence.py: the formats)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from options_rl.learners.files import selector_files
from options_rl.learners.files.persistence import read_model
from options_rl.options import Option

if TYPE_CHECKING:
    from options_rl.learners.selectors import OptionSelectors


class ModelFiles:
    """The model zip and the checkpoint of an OptionSelectors (mixed into it)."""

    def save(self, path: str | Path) -> Path:
        """The model zip (SB3 save_util layout): JSON data + one SB3-QNetwork state dict per agent
        (and, for a shared network, its own state dict, which loading uses)."""
        return selector_files.save_model(cast("OptionSelectors", self), path)

    @staticmethod
    def read_model(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
        """(data, params) of a saved model or checkpoint zip, loading tensors with weights_only."""
        return read_model(path)

    @classmethod
    def load(
        cls,
        path: str | Path,
        env: Any = None,
        options: Sequence[Option] | None = None,
        kept_networks: bool = False,
        **kwargs: Any,
    ) -> OptionSelectors:
        """A model saved by `save`, or the networks of a checkpoint (`save_checkpoint`).

        Args:
            path: the model zip, or a checkpoint's (`checkpoint_model_path(folder)`).
            env: what to act and train on (anything the constructor takes: a runner, or an env
                with `options`); None: the model acts on observations alone (`predict`,
                `q_values`), with the options' initiation sets where `options` are given.
            options: the options, as for the constructor (their names must be the model's).
            kept_networks: from a checkpoint, its kept networks (`keep_if_best`) instead of
                the last ones.
            kwargs: the constructor's keyword arguments (device, decision_mode, ...).
        """
        model_class = cast("type[OptionSelectors]", cls)
        return selector_files.load_model(model_class, path, env, options, kept_networks, **kwargs)

    def save_checkpoint(self, folder: str | Path, metadata: dict[str, Any] | None = None) -> dict[str, Any]:
        """Everything needed to resume, as one consistent unit (files/persistence.py): networks,
        optimiser, buffers (or the replay log that rebuilds them), counters, RNG state and the
        kept networks.

        Args:
            folder: the run folder; older checkpoints there go once the new one is complete.
            metadata: the caller's JSON data, returned by `load_checkpoint`.

        Returns:
            The checkpoint pointer (file names, sha256 and sizes in bytes).
        """
        return selector_files.save_checkpoint(cast("OptionSelectors", self), folder, metadata)

    def load_checkpoint(self, folder: str | Path) -> dict[str, Any]:
        """Restore the folder's newest complete checkpoint; refuses one of another config or seed.
        Returns the metadata saved with it."""
        return selector_files.load_checkpoint(cast("OptionSelectors", self), folder)
