"""Every Python block of the docs runs as written (in a fresh folder); the pages whose blocks
need more than that have their own tests, named here."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
# pages whose blocks run in their own tests (with a shorter budget, or checked line by line)
OWN_TESTS = {
    "index.md": "test_readme_example.py (the README's block, of which this page is a copy)",
    "quickstart.md": "test_readme_example.py (the README's block, verbatim: checked below)",
    "guides/your-env.md": "test_your_env_guide.py",
    "guides/single-agent.md": "test_single_agent_guide.py",
    "concepts/option-wrappers.md": "test_single_agent_guide.py",
}


def pages() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.md") if (DOCS / "results") not in p.parents)


def blocks(page: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


CASES = [
    pytest.param(page, k, code, id=f"{page.relative_to(DOCS)}#{k}")
    for page in pages()
    if str(page.relative_to(DOCS)) not in OWN_TESTS
    for k, code in enumerate(blocks(page))
]


def test_the_pages_with_their_own_tests_have_them():
    for page, test in OWN_TESTS.items():
        assert (DOCS / page).is_file() and blocks(DOCS / page), page
        assert (ROOT / "tests" / test.split()[0]).is_file(), test


def test_the_quickstart_shows_the_readme_example_verbatim():
    readme = (ROOT / "README.md").read_text()
    example = re.search(r"<!-- readme-example -->\n```python\n(.*?)```", readme, re.S).group(1)
    assert blocks(DOCS / "quickstart.md") == [example]


@pytest.mark.parametrize("page, index, code", CASES)
def test_a_docs_block_runs_as_written(page, index, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scope = {"__name__": f"docs_block_{page.stem.replace('-', '_')}_{index}"}
    with contextlib.redirect_stdout(io.StringIO()):
        exec(compile(code, f"{page}#{index}", "exec"), scope)
    assert os.getcwd() == str(tmp_path)


class _Parsed(Exception):
    """Raised in place of running a command, once its arguments have parsed."""


def documented_commands() -> list[tuple[str, list[str]]]:
    """(page, argv) of every `options-rl ...` line in the shell blocks of the README and docs/:
    continuations joined, comments, `[optional]` parts and `&&` chains split off, `<n>` read as 1
    and $VARIABLES as their names; lines with `...` (an elided command) left out."""
    import shlex

    out = []
    for page in [ROOT / "README.md", *pages()]:
        if page.name == "index.md":
            continue
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(), flags=re.S):
            for line in block.replace("\\\n", " ").split("\n"):
                line = re.sub(r"\s#.*$", "", line).strip()
                for part in line.split("&&"):
                    part = re.sub(r"\[[^\]]*\]", "", part).replace("<n>", "1").strip()
                    if part.startswith("options-rl ") and "..." not in part:
                        argv = [a.lstrip("$") for a in shlex.split(part)[1:]]
                        out.append((str(page.relative_to(ROOT)), argv))
    return out


COMMANDS = documented_commands()


def test_the_docs_show_the_commands():
    assert len(COMMANDS) > 50


@pytest.mark.parametrize("page, argv", COMMANDS, ids=[f"{p}: {' '.join(a)[:60]}" for p, a in COMMANDS])
def test_every_documented_command_parses(page, argv, monkeypatch):
    """Each command's own argument parser accepts the line as written (it is stopped before it runs)."""
    import argparse
    import runpy

    from options_rl.zoo.console import COMMANDS as CLI

    assert argv[0] in CLI, f"{page}: options-rl {argv[0]} is not a command"
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, args=None, namespace=None):
        original(self, args, namespace)
        raise _Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    module = f"options_rl.zoo.{CLI[argv[0]][0]}"
    monkeypatch.setattr("sys.argv", [module, *argv[1:]])
    with pytest.raises(_Parsed):
        runpy.run_module(module, run_name="__main__", alter_sys=True)
