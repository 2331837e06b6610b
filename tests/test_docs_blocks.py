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
