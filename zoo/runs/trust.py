"""Which modules the zoo lets files name: the user's say, from the command line, never from a file.

Run folders (`config.yml`), sweep folders (`sweep.json`) and option libraries are files anyone
can write. Code they name is imported only from the project's own modules and from the modules
the user trusts in this invocation: `--trust-module M` (repeatable), and the module of a
`--env module:factory` given on the command line. The zoo keeps them in the environment
variable OPTIONS_RL_TRUST_MODULES (comma-separated), so the sweep's worker processes, which
build their envs and load their libraries themselves, trust the same modules; a user may also
set it.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from options_rl.options.trust import DEFAULT_TRUSTED_MODULES, is_trusted, trusted_modules

TRUST_VARIABLE = "OPTIONS_RL_TRUST_MODULES"
# The env factories of the project's own domains (the particle domains' env ids).
DEFAULT_TRUSTED_ENV_MODULES = ("mpe2.simple_spread_v3", "mpe2.simple_speaker_listener_v4")


class TrustModule(argparse.Action):
    """--trust-module M: trusted as soon as it is parsed."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: Any = None
    ) -> None:
        trust([str(values)])
        getattr(namespace, self.dest).append(str(values))


class TrustedEnv(argparse.Action):
    """--env ID: a 'module:factory' id given on the command line trusts its module."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: Any = None
    ) -> None:
        if isinstance(values, str) and ":" in values:
            trust([values.partition(":")[0]])
        setattr(namespace, self.dest, values)


def add_trust_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-module",
        action=TrustModule,
        default=[],
        metavar="MODULE",
        help="let files name code in this module and its submodules (scripted options in a skill library, "
        "a 'module:factory' env in a run's config.yml); repeatable. A --env module:factory is trusted by being given",
    )


def extra_trusted() -> tuple[str, ...]:
    """The modules trusted in this invocation beyond the project's own (the variable's entries)."""
    names = [n.strip() for n in os.environ.get(TRUST_VARIABLE, "").split(",") if n.strip()]
    trusted_modules(names)  # refuses a malformed name
    return tuple(names)


def trust(modules: list[str]) -> None:
    """Add `modules` to this process's (and its future workers') trusted modules."""
    known = list(extra_trusted())
    trusted_modules(modules)
    os.environ[TRUST_VARIABLE] = ",".join(dict.fromkeys(known + list(modules)))


def check_env_factory_trusted(env_id: str) -> None:
    """Refuse, before any import, a 'module:factory' env id whose module the user has not trusted."""
    module = env_id.partition(":")[0]
    if is_trusted(module, DEFAULT_TRUSTED_MODULES + DEFAULT_TRUSTED_ENV_MODULES + extra_trusted()):
        return
    raise ValueError(
        f"env {env_id!r} names code in module {module!r}, which this command was not told to trust "
        f"(a run's config.yml or a sweep file is not enough); repeat it with --env {env_id} or "
        f"add --trust-module {module}"
    )
