"""The README's "in code" example runs as written (the block after its readme-example marker)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example() -> str:
    text = README.read_text()
    found = re.search(r"<!-- readme-example -->\n```python\n(.*?)```", text, re.S)
    assert found, "README.md lost its readme-example block"
    return found.group(1)


def test_the_readme_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(readme_example(), "README.md example", "exec"), namespace)  # noqa: S102 - the project's own README
    model, acting = namespace["model"], namespace["acting"]
    assert model.episodes_done == 160 and np.isfinite(namespace["mean"])
    assert (tmp_path / "selectors.zip").is_file()
    assert set(namespace["choice"]) == {"agent_0"} and 0 <= namespace["choice"]["agent_0"] < 3
    obs = np.random.default_rng(0).normal(size=(4, 3, 18)).astype(np.float32)
    np.testing.assert_array_equal(acting.predict(obs), model.predict(obs))
