"""SB3's CSV writer, made safe to resume: existing rows are parsed first and rewritten to a
temporary file that replaces the original, so a bad line never empties progress.csv."""

from __future__ import annotations

import csv
import io
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.logger import CSVOutputFormat, filter_excluded_keys

from options_rl.common_io import atomic_write_text


def kept_rows(path: Path, keep_until: int) -> tuple[list[str], list[list[str]]]:
    """(header, rows with episode <= keep_until) of an existing progress.csv; a partial or
    unparseable line is dropped with a warning, and so is a gap: rows missing between the kept
    ones, or after the last kept one up to the checkpoint's `keep_until` episodes (a file cut
    by a kill or by hand), each warning naming the episodes lost."""
    try:
        text = path.read_text()
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not a readable progress.csv ({err})") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return [], []
    header = rows[0]
    if "episode" not in header:
        raise ValueError(f"{path}: no 'episode' column in its header {header}")
    col = header.index("episode")
    kept, episodes = [], []
    for number, row in enumerate(rows[1:], start=2):
        try:
            if len(row) != len(header):
                raise ValueError(f"{len(row)} fields for {len(header)} columns")
            episode = float(row[col])
        except ValueError as err:
            warnings.warn(f"{path}: line {number} is unreadable ({err}); dropped it", stacklevel=2)
            continue
        if episode <= keep_until:
            kept.append(row)
            episodes.append(episode)
    warn_about_gaps(path, episodes, keep_until)
    return header, kept


def warn_about_gaps(path: Path, episodes: list[float], keep_until: int) -> None:
    """Warn, naming the episodes, where rows are missing: a step between kept rows larger than
    the file's usual step, or no row at the checkpoint's episode count."""
    if not episodes:
        if keep_until > 0:
            warnings.warn(f"{path}: no rows for episodes 1-{keep_until}; the curve restarts here", stacklevel=3)
        return
    steps = np.diff([0.0, *episodes])
    usual = float(np.median(steps)) if len(steps) else 0.0
    for before, after, step in zip([0.0, *episodes[:-1]], episodes, steps):
        if usual > 0 and step > 1.5 * usual:
            warnings.warn(f"{path}: rows for episodes {before:g}-{after:g} are missing (lost)", stacklevel=3)
    if episodes[-1] < keep_until:
        warnings.warn(
            f"{path}: rows for episodes {episodes[-1]:g}-{keep_until} are missing (the file was cut); "
            "the curve continues from the checkpoint",
            stacklevel=3,
        )


class AppendingCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV writer; with `keep_until` it continues an existing file (for --resume) after
    keeping only its rows up to that many episodes. New columns are added in the order they
    were recorded (SB3 adds them in set order, which differs between processes)."""

    def __init__(self, filename: str, keep_until: int | None = None) -> None:
        path = Path(filename)
        header: list[str] = []
        if keep_until is not None and not path.exists() and keep_until > 0:
            warnings.warn(
                f"{path} is missing: the rows for episodes 1-{keep_until} are lost; the curve restarts here",
                stacklevel=2,
            )
        if keep_until is not None and path.exists():
            header, rows = kept_rows(path, keep_until)
            out = io.StringIO()
            csv.writer(out, lineterminator="\n").writerows([header, *rows] if header else [])
            atomic_write_text(path, out.getvalue())
            self.file = open(filename, "r+")
            self.file.seek(0, io.SEEK_END)
        else:
            self.file = open(filename, "w+")
        self.keys = list(header)
        self.separator = ","
        self.quotechar = '"'

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0) -> None:
        extra = [k for k in filter_excluded_keys(key_values, key_excluded, "csv") if k not in self.keys]
        if extra:
            self.keys.extend(extra)
            self.file.seek(0)
            lines = self.file.readlines()
            self.file.seek(0)
            self.file.write(self.separator.join(self.keys) + "\n")
            for line in lines[1:]:
                self.file.write(line[:-1] + self.separator * len(extra) + "\n")
        super().write(key_values, key_excluded, step)
