"""A run's `option_max_steps`: the options of its library end after at most that many steps in
termination mode (the library file keeps its own), and fixed mode refuses it."""

import pytest

from options_rl.options import OptionLibrary
from options_rl.zoo import train
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.training.selector_settings import SelectorRunHyperparams
from tests.helpers import TINY


def test_with_max_steps_keeps_the_policy_termination_and_names(library):
    lib = OptionLibrary.load(library)
    longer = lib.with_max_steps(25)
    assert [o.max_steps for o in longer] == [25] * len(lib) and [o.max_steps for o in lib] == [10] * len(lib)
    assert longer.names == lib.names and longer.env_config == lib.env_config
    for a, b in zip(lib, longer):
        assert a.policy is b.policy and a.termination is b.termination and a.initiation is b.initiation


def test_a_run_decides_after_at_most_option_max_steps(library, tmp_path):
    [run_dir] = train.main(
        ["selector", "--skills", str(library), "-f", str(tmp_path), *TINY, "--set", "decision_mode=termination"]
        + ["--set", "option_max_steps=3"]
    )
    run = load_run(run_dir)
    assert run.hyperparams.option_max_steps == 3 and [o.max_steps for o in run.library] == [3] * 4
    assert [o.max_steps for o in OptionLibrary.load(library)] == [10] * 4  # the file is not rewritten
    runner = run.runner(4)
    model = run.model(runner)
    point = runner.reset(seed=5)
    durations = []
    while not point.done.all():
        point = runner.step(model.predict(point.obs, runner.initiation_mask(point.obs)))
        durations += point.option_duration[point.ended].tolist()
    assert max(durations) == 3  # every option ended by 3 steps, and some ran all 3


def test_fixed_mode_refuses_option_max_steps():
    with pytest.raises(ValueError, match="option_max_steps=20: for decision_mode 'termination'"):
        SelectorRunHyperparams.from_dict({"decision_mode": "fixed", "option_max_steps": 20})
