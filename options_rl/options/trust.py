"""Which code a file may name: the trust gate for "module:qualname" paths read from files.

An option library names its scripted policies and predicates by path, and loading one imports
that module and calls what it names. A file can be written by anyone, and its checksums by the
same hand, so a path read from a file is imported only from a module the caller trusts (as
`torch.load(weights_only=True)` and `trust_remote_code` decide for their formats): the
project's own domains by default, plus the modules the caller names. A trusted module trusts
its submodules. The name is checked before anything is imported, every step of the qualname is
an attribute of the module's own objects (no other module reached through it, no dunder), and
what it names must be defined in a trusted module.
"""

from __future__ import annotations

import importlib
import types
from collections.abc import Iterable
from typing import Any

# The project's own domains and the library itself: their scripted options load by default.
DEFAULT_TRUSTED_MODULES = ("options_rl",)

# Module names that files written before the domains moved under options_rl still carry: read
# as the module that now holds the same code.
RENAMED_MODULES = {
    "envs.multi_rover": "options_rl.envs.multi_rover",
    "envs.particle_spread": "options_rl.envs.particle_spread",
}


def current_module_name(module: str) -> str:
    """`module` under its present name (see RENAMED_MODULES); other names unchanged."""
    for old, new in RENAMED_MODULES.items():
        if module == old or module.startswith(old + "."):
            return new + module[len(old) :]
    return module


class UntrustedCodeError(ValueError):
    """A file names code in a module the caller has not trusted."""


def trusted_modules(extra: Iterable[str] = ()) -> tuple[str, ...]:
    """The default trusted modules plus `extra` (module names, such as 'my_pkg.skills')."""
    extra = tuple(extra)
    for name in extra:
        if not isinstance(name, str) or not name or not all(part.isidentifier() for part in name.split(".")):
            raise ValueError(f"trusted module {name!r} is not a module name such as 'my_pkg.skills'")
    return DEFAULT_TRUSTED_MODULES + extra


def is_trusted(module: str, trusted: Iterable[str]) -> bool:
    """Whether `module` is one of `trusted` or inside one of them."""
    return any(module == t or module.startswith(t + ".") for t in trusted)


def split_path(path: Any, what: str) -> tuple[str, list[str]]:
    """('module', ['qual', 'name']) of a 'module:qual.name' path; ValueError naming it otherwise."""
    if not isinstance(path, str) or path.count(":") != 1:
        raise ValueError(f"{what}: {path!r} is not a 'module:function' path")
    module, _, qualname = path.partition(":")
    parts = qualname.split(".")
    if not all(p.isidentifier() for p in module.split(".")) or not all(p.isidentifier() for p in parts):
        raise ValueError(f"{what}: {path!r} is not a 'module:function' path")
    return module, parts


def import_trusted(path: Any, what: str, trusted: Iterable[str], hint: str) -> Any:
    """The object that 'module:qualname' names, imported only from a trusted module.

    Args:
        path: the path as read from the file.
        what: what names it (for instance "option 'go_left' policy"), for the messages.
        trusted: the trusted module names (see trusted_modules).
        hint: how the user trusts another module (for instance "pass trusted_modules=[...]").

    Returns:
        The named object.

    Raises:
        UntrustedCodeError: before any import, where the module is not trusted; and where the
            qualname leads to an object defined outside the trusted modules.
        ValueError: where the path is malformed or names nothing.
    """
    trusted = tuple(trusted)
    module_name, parts = split_path(path, what)
    module_name = current_module_name(module_name)
    if not is_trusted(module_name, trusted):
        raise UntrustedCodeError(
            f"{what}: {path!r} names code in module {module_name!r}, which is not trusted; refusing to import it. "
            f"If you trust that module, {hint.format(module=module_name)}"
        )
    if any(p.startswith("__") for p in parts):
        raise UntrustedCodeError(f"{what}: {path!r} reaches a dunder attribute; refusing it")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{what}: module {module_name!r} of {path!r} cannot be imported ({err})") from None
    for part in parts:
        if not hasattr(obj, part):
            raise ValueError(f"{what}: {path!r} names nothing ({module_name!r} has no {'.'.join(parts)!r})")
        obj = getattr(obj, part)
        if isinstance(obj, types.ModuleType):
            raise UntrustedCodeError(f"{what}: {path!r} reaches module {obj.__name__!r} through {module_name!r}")
    defined_in = getattr(obj, "__module__", None)
    if not isinstance(defined_in, str) or not is_trusted(defined_in, trusted):
        raise UntrustedCodeError(
            f"{what}: {path!r} is defined in module {defined_in!r}, which is not trusted; refusing it. "
            f"If you trust that module, {hint.format(module=defined_in)}"
        )
    return obj
