"""Progress bars for the zoo's commands (tqdm), safe beside process pools."""

from __future__ import annotations

import threading
from typing import Any

from tqdm import tqdm

# tqdm's default lock is a multiprocessing semaphore; the bars live in the parent process only,
# so a thread lock is enough and leaves no semaphore behind for the resource tracker to report.
tqdm.set_lock(threading.RLock())


def progress_bar(**kwargs: Any) -> tqdm:
    return tqdm(**kwargs)
