"""The API reference is built from docstrings: every public name of the library's packages
(their `__all__`, and the public methods and properties of its classes) has one, and every
function of two or more arguments documents them in an Args: section."""

from __future__ import annotations

import importlib
import inspect

import pytest

PACKAGES = [
    "options_rl.options",
    "options_rl.wrappers",
    "options_rl.learners",
    "options_rl.evolution",
    "options_rl.explain",
]


def own_and_inherited(cls: type) -> dict[str, object]:
    """The class's attributes and those it inherits from the library's own classes (mixins such
    as TrainingSchedule); the nearest definition wins, as in attribute lookup."""
    found: dict[str, object] = {}
    for base in cls.__mro__:
        if base is cls or base.__module__.startswith("options_rl."):
            for attr, value in vars(base).items():
                found.setdefault(attr, value)
    return found


def public_items() -> list[tuple[str, object]]:
    items: list[tuple[str, object]] = []
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            items.append((f"{package}.{name}", obj))
            if not inspect.isclass(obj):
                continue
            for attr, value in own_and_inherited(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(value, (classmethod, staticmethod)):
                    value = value.__func__
                elif isinstance(value, property):
                    value = value.fget
                if inspect.isfunction(value):
                    items.append((f"{package}.{name}.{attr}", value))
    return items


def test_the_packages_export_only_documented_public_names():
    items = public_items()
    assert len(items) > 100
    undocumented = [name for name, obj in items if not (obj.__doc__ or "").strip()]
    assert not undocumented, undocumented


@pytest.mark.parametrize("name, function", [(n, f) for n, f in public_items() if inspect.isfunction(f)])
def test_functions_of_several_arguments_document_them(name, function):
    params = [p for p in inspect.signature(function).parameters if p not in ("self", "cls")]
    if len(params) >= 2:
        doc = inspect.getdoc(function) or ""
        assert "Args:" in doc, f"{name}({', '.join(params)}) has no Args: section"
        missing = [p for p in params if not any(line.strip().lstrip("*").startswith(p) for line in doc.splitlines())]
        assert not missing, f"{name}: Args: does not name {missing}"


def constructor_parameters(cls: type) -> list[str]:
    """The named parameters of a class's constructor (not self, *args or **kwargs)."""
    params = inspect.signature(cls.__init__).parameters.values()
    return [p.name for p in params if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def documents(doc: str, name: str) -> bool:
    return any(line.strip().lstrip("*").startswith(f"{name}:") for line in doc.splitlines())


CONSTRUCTOR_PACKAGES = ["options_rl.options", "options_rl.wrappers"]
CONSTRUCTORS = [
    (f"{package}.{name}", obj)
    for package in CONSTRUCTOR_PACKAGES
    for name, obj in vars(importlib.import_module(package)).items()
    if name in importlib.import_module(package).__all__ and inspect.isclass(obj) and "__init__" in vars(obj)
]
CONSTRUCTORS += [
    (f"options_rl.learners.{name}", getattr(importlib.import_module("options_rl.learners"), name))
    for name in ("OptionDQN", "OptionReplayBuffer", "EnvStepBudget", "SelectorConfig")
]


@pytest.mark.parametrize("name, cls", CONSTRUCTORS)
def test_every_constructor_parameter_has_its_line_on_the_api_page(name, cls):
    """The API page renders the class docstring and its __init__'s: together they name each parameter."""
    doc = (inspect.getdoc(cls) or "") + "\n" + (inspect.getdoc(cls.__init__) or "")
    missing = [p for p in constructor_parameters(cls) if not documents(doc, p)]
    assert not missing, f"{name}: the docstring does not document {missing}"
