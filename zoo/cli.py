"""How the zoo's commands end: one clear line for a refused input, shells' exit codes for signals."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from options_rl.learners import NonFiniteTrainingError

EXIT_USAGE = 2
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class RunInterrupted(Exception):
    """A run stopped on a signal after writing its checkpoint; `exit_code` as shells report it."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def run_cli(prog: str, main: Callable[[list[str] | None], Any], argv: list[str] | None = None) -> Any:
    """Run `main(argv)`; a user's bad input (ValueError, TypeError, FileNotFoundError) or a
    diverged training prints one line `prog: error: ...` and exits 2; an interrupted run
    exits 130 (SIGINT) or 143 (SIGTERM) after saying how to resume."""
    try:
        return main(argv)
    except RunInterrupted as err:
        print(f"{prog}: {err}", file=sys.stderr)
        raise SystemExit(err.exit_code) from None
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        raise SystemExit(EXIT_SIGINT) from None
    except (ValueError, TypeError, FileNotFoundError, NonFiniteTrainingError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
