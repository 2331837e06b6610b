"""The single-agent guide (docs/guides/single-agent.md) runs as written, and `options-rl classics`
writes its table."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

from options_rl.options import Option

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guides" / "single-agent.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)


def run(code: str) -> tuple[dict, str]:
    scope: dict = {"__name__": "guide"}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(GUIDE), "exec"), scope)
    return scope, out.getvalue()


def test_the_guide_has_its_three_blocks():
    assert len(python_blocks()) == 3


def test_the_option_block_builds_a_hallway_option():
    scope, _ = run(python_blocks()[0])
    assert isinstance(scope["north"], Option) and scope["north"].name == "to_north"


def test_the_training_block_runs_with_a_short_budget():
    block = python_blocks()[1]
    assert "ENV_STEPS = 100_000" in block
    scope, out = run(block.replace("ENV_STEPS = 100_000", "ENV_STEPS = 2_500"))
    assert 2_500 <= scope["model"].num_timesteps < 2_500 + 40 and scope["model"].decisions > 0
    assert re.search(r"(reached the goal|ran out of time) after \d+ env steps", out)


def test_the_trigger_block_prints_what_its_comment_says():
    _, out = run(python_blocks()[2])
    assert out.split() == ["enter", "6", "level", "1"]


@pytest.mark.parametrize("env", ["taxi", "four-rooms"])
def test_the_classics_study_writes_its_table(tmp_path, env):
    from options_rl.zoo.classics import study

    out = tmp_path / "table.md"
    assert (
        study.main(
            [
                "--env",
                env,
                "--seeds",
                "1",
                "--env-steps",
                "300",
                "--eval-episodes",
                "2",
                "--jobs",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = out.read_text()
    for method in ("OptionDQN over options", "flat DQN (primitive actions)", "random option choice"):
        assert f"| {method} |" in text
    assert "Provenance: commit" in text and "--env-steps 300" in text


def test_the_option_wrappers_page_block_runs_as_written():
    page = GUIDE.parents[1] / "concepts" / "option-wrappers.md"
    (block,) = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    scope, _ = run(block)
    assert scope["model"].num_timesteps >= 500 and int(scope["choice"]) in (0, 1)
