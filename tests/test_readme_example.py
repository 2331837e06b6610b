"""The README's "in code" example runs as written (the block after its readme-example marker)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example() -> str:
    text = README.read_text()
    found = re.search(r"<!-- readme-example -->\n```python\n(.*?)```", text, re.S)
    assert found, "README.md lost its readme-example block"
    return found.group(1)


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> tuple[dict, Path]:
    """(the names the README's example defines, the folder it ran in)."""
    folder = tmp_path_factory.mktemp("readme")
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        namespace: dict = {}
        exec(compile(readme_example(), "README.md example", "exec"), namespace)  # noqa: S102 - the project's own README
    return namespace, folder


def test_the_readme_example_runs(example):
    namespace, tmp_path = example
    model, acting = namespace["model"], namespace["acting"]
    assert model.episodes_done == 320 and np.isfinite(namespace["mean"])
    assert (tmp_path / "selectors.zip").is_file()
    assert set(namespace["choice"]) == {"agent_0"} and 0 <= namespace["choice"]["agent_0"] < 3
    obs = np.random.default_rng(0).normal(size=(4, 3, 18)).astype(np.float32)
    np.testing.assert_array_equal(acting.predict(obs), model.predict(obs))


def test_the_readme_example_learns_beyond_random_option_choice(example):
    # on the same 64 evaluation episodes, greedy after 320 episodes against uniform option choice
    # (measured over seeds 0-3: -18.1 to -17.1 against -19.4; the best fixed assignment -14.8)
    from options_rl.learners import evaluate_selectors
    from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
    from options_rl.zoo.training.baselines import play, random_chooser

    namespace, _ = example
    learned = evaluate_selectors(namespace["model"], n_eval_episodes=64)[0]
    runners = [
        BatchedOptionRunner(VectorParallelEnv([namespace["make_env"]] * 16), namespace["options"]) for _ in range(4)
    ]
    random_choice = float(play(runners, random_chooser(0), 10_000).mean())  # evaluate_selectors' starts
    assert learned > random_choice + 0.5, (learned, random_choice)
