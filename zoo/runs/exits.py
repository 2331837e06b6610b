"""How the zoo's commands end: errors by kind, and shells' exit codes for signals.

- A refused input (the project's validation: ValueError, FileNotFoundError, a diverged
  training) prints one line `prog: error: ...` and exits 2.
- An OS error (a full disk, a read-only folder, a name too long) prints one line naming the
  path and exits 1; a full disk also says how to continue once there is space.
- An error raised inside the user's own code (an env factory, a scripted option: UserCodeError)
  and any other exception (a bug) keep their traceback.
- `--debug` anywhere on the command line shows the traceback of every error.
"""

from __future__ import annotations

import errno
import sys
from collections.abc import Callable
from typing import Any

from options_rl.learners import NonFiniteTrainingError
from options_rl.validation import UserCodeError

EXIT_USAGE = 2
EXIT_OS = 1
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class RunInterrupted(Exception):
    """A run stopped on a signal after writing its checkpoint; `exit_code` as shells report it."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def os_error_line(err: OSError) -> str:
    """One line for an OS error: what failed, on which path, and for a full disk how to go on."""
    where = f" ({err.filename})" if err.filename else ""
    line = f"{err.strerror or err}{where}"
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        line += (
            "; the last complete checkpoint is kept: free some space, then continue the run with "
            "`--resume RUN_FOLDER` (a sweep: `--resume SWEEP_FOLDER`)"
        )
    return line


def run_cli(prog: str, main: Callable[[list[str] | None], Any], argv: list[str] | None = None) -> Any:
    """Run `main(argv)`, ending as the module docstring says."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    try:
        return main(argv)
    except RunInterrupted as err:
        print(f"{prog}: {err}", file=sys.stderr)
        raise SystemExit(err.exit_code) from None
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        raise SystemExit(EXIT_SIGINT) from None
    except UserCodeError:
        raise
    except (ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError, NonFiniteTrainingError) as err:
        if debug:
            raise
        text = os_error_line(err) if isinstance(err, OSError) and err.errno is not None else str(err)
        print(f"{prog}: error: {text}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE) from None
    except OSError as err:
        if debug:
            raise
        print(f"{prog}: error: {os_error_line(err)}", file=sys.stderr)
        raise SystemExit(EXIT_OS) from None
