"""What the zoo lets files name: the user's say, from the command line, never from a file.

Run folders (`config.yml`), sweep folders (`sweep.json`) and option libraries are files anyone
can write. What they name must be registered (options_rl.registry): the library's own entries,
those of a module the user trusts in this invocation (`--trust-module M`, repeatable: M is
imported, so its `@register_*` decorators run), and the env factory of a `--env module:factory`
given on the command line (registered by being given; its module is trusted too). The zoo keeps both in environment
variables (OPTIONS_RL_TRUST_MODULES, OPTIONS_RL_ENV_FACTORIES; comma-separated), so the sweep's
worker processes, which build their envs and load their libraries themselves, allow the same;
a user may also set them.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from options_rl.registry import ENV_FACTORY, register_path, resolve, split_path, trusted_modules

TRUST_VARIABLE = "OPTIONS_RL_TRUST_MODULES"
ENV_FACTORY_VARIABLE = "OPTIONS_RL_ENV_FACTORIES"
TRUST_HINT = "pass --trust-module {module} (or give the env on the command line: --env MODULE:FACTORY)"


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
            allow_env_factory(values)
        setattr(namespace, self.dest, values)


def add_trust_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-module",
        action=TrustModule,
        default=[],
        metavar="MODULE",
        help="import this module so that the code it registers (@options_rl.registry.register_scripted, "
        "register_env_factory) may be named by files: scripted options in a skill library, a 'module:factory' env "
        "in a run's config.yml; repeatable. A --env module:factory is allowed by being given",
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


def allow_env_factory(env_id: str) -> None:
    """Register a 'module:factory' env id that the user gave on the command line, in this process
    and (through ENV_FACTORY_VARIABLE) in its future workers."""
    module, _ = split_path(env_id, f"--env {env_id!r}")
    register_path(ENV_FACTORY, env_id)
    trust([module])  # its module is the user's too: what it registers (scripted options) may be named
    known = [n for n in os.environ.get(ENV_FACTORY_VARIABLE, "").split(",") if n]
    os.environ[ENV_FACTORY_VARIABLE] = ",".join(dict.fromkeys([*known, env_id]))


def resolve_env_factory(env_id: str) -> Any:
    """The registered factory a 'module:factory' env id names; UntrustedCodeError, before anything
    it names is imported or called, where nobody registered it."""
    for given in os.environ.get(ENV_FACTORY_VARIABLE, "").split(","):
        if given:
            register_path(ENV_FACTORY, given)
    return resolve(ENV_FACTORY, env_id, f"env {env_id!r}", trusted_modules(extra_trusted()), TRUST_HINT)
