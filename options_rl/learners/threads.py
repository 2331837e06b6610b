"""How many torch threads a selector's training uses: one, unless the user says otherwise.

The Q-networks are tiny (tens of units, batches of tens to hundreds): a second intra-op thread
buys nothing and, on a machine whose other core steps the env or another run, contends with
it (measured on 2 cores: mpe2 simple_spread, VDN/QMIX, 320 episodes: 3.1-3.3 s with one thread,
3.4 s with two; a user's LBF run was 2.3x faster with OMP_NUM_THREADS=1). So `learn()` runs
with one torch thread and gives the previous count back when it returns.

The user's say always wins: OPTIONS_RL_TORCH_THREADS=K asks for K threads; OMP_NUM_THREADS or
MKL_NUM_THREADS in the environment, or a torch.set_num_threads call made after options_rl was
imported, leave torch's threads as they are.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import torch

VARIABLE = "OPTIONS_RL_TORCH_THREADS"
USER_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")
_AT_IMPORT = torch.get_num_threads()  # a different count later is the user's own choice


def training_threads() -> int | None:
    """The torch threads `learn()` uses: OPTIONS_RL_TORCH_THREADS, else 1; None where the user
    has chosen (OMP_NUM_THREADS / MKL_NUM_THREADS set, or torch.set_num_threads called)."""
    value = os.environ.get(VARIABLE, "").strip()
    if value:
        if not value.isdigit() or int(value) < 1:
            raise ValueError(f"{VARIABLE}={value!r}: must be a whole number of threads >= 1")
        return int(value)
    if any(os.environ.get(name) for name in USER_VARIABLES) or torch.get_num_threads() != _AT_IMPORT:
        return None
    return 1


@contextlib.contextmanager
def torch_threads_for_training() -> Iterator[None]:
    """torch.set_num_threads(training_threads()) inside the block (nothing where the user chose),
    the previous count restored after."""
    threads = training_threads()
    if threads is None or threads == torch.get_num_threads():
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)
