"""keep_best: a run tests and delivers the Q-networks of its best validation so far (SB3's
EvalCallback best model), trains exactly as without it, and keeps them across a stop and resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from gymnasium import spaces

from options_rl.learners import OptionSelectors
from options_rl.learners.kept_networks import KeptNetworks, acting_with, keep_if_better
from options_rl.options import OptionLibrary
from options_rl.zoo import train
from options_rl.zoo.runs.loading import load_run
from options_rl.zoo.training import selector_settings
from tests.helpers import same_models
from tests.test_library_kinds import OBS
from tests.tiny_parallel_envs import line_options

ENV = "tests.tiny_parallel_envs:line_world"  # 2 agents on 0..5, +1 each on reaching 5, 8 steps


def read(folder, name):
    with np.load(folder / name) as data:
        return data["timesteps"], data["results"]


def test_keep_if_better_keeps_a_strictly_better_score_and_the_earlier_of_a_tie():
    net = torch.nn.Linear(2, 1)
    first = keep_if_better(None, net, 0.5, 10)
    with torch.no_grad():
        net.weight.add_(1.0)
    assert keep_if_better(first, net, 0.5, 20) is first  # a tie keeps the earlier networks
    assert keep_if_better(first, net, 0.4, 20) is first
    better = keep_if_better(first, net, 0.6, 20)
    assert (better.score, better.episodes) == (0.6, 20)
    torch.testing.assert_close(better.state["weight"], first.state["weight"] + 1.0)
    with pytest.raises(ValueError, match="validation score nan is not finite"):
        keep_if_better(first, net, float("nan"), 30)


def test_acting_with_kept_networks_restores_the_own_ones_exactly():
    net = torch.nn.Linear(3, 2)
    own = {k: v.clone() for k, v in net.state_dict().items()}
    kept = KeptNetworks(1.0, 0, {k: torch.zeros_like(v) for k, v in own.items()})
    with acting_with(net, kept):
        assert all(bool((v == 0).all()) for v in net.state_dict().values())
    for k, v in net.state_dict().items():
        assert torch.equal(v, own[k])


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ({"score": 1.0}, "is not a record of score and episodes"),
        ({"score": float("inf"), "episodes": 3}, "score inf is not a finite number"),
        ({"score": 1.0, "episodes": -1}, "episodes -1 is not a count"),
        ({"score": True, "episodes": 1}, "score True is not a finite number"),
    ],
)
def test_a_bad_kept_record_is_refused_naming_it(record, message):
    with pytest.raises(ValueError, match=message):
        KeptNetworks.from_json(record, {}, "ckpt.zip")


@pytest.fixture()
def line_run(tmp_path):
    """The line world (tests/tiny_parallel_envs.py) with a validation and a test every batch of 8
    episodes; seed 36's validation falls after the first (0.812, then 0.562 and 0.5)."""
    library = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3))
    lib = library.save(tmp_path / "line.npz")
    hp = {"decision_mode": "termination", "n_episodes": 48, "eval_every": 8, "n_eval_episodes": 8}
    hp.update(n_test_episodes=20, test_every=8, checkpoint_every=16)
    selector = {"n_parallel_episodes": 4, "learning_starts": 4, "batch_size": 8, "exploration_initial_eps": 0.5}
    path = tmp_path / "hp.yml"
    path.write_text(yaml.safe_dump({ENV: {**hp, "selector": selector}}))
    return ["selector", "--env", ENV, "--skills", str(lib), "--hyperparams", str(path), "--seed", "36", "--no-progress"]


def delivered_test_returns(run_dir: Path) -> np.ndarray:
    """The test returns of the run folder's model.zip on its test starts."""
    run = load_run(run_dir)
    runners = selector_settings.make_test_runners(run.spec, run.library, run.hyperparams)
    return selector_settings.test_returns(run.model(runners[0]), runners)


@pytest.mark.determinism
def test_keep_best_tests_the_best_validated_networks_and_trains_as_without(line_run, tmp_path):
    [latest] = train.main([*line_run, "-f", str(tmp_path / "latest")])
    [kept] = train.main([*line_run, "--set", "keep_best=true", "-f", str(tmp_path / "kept")])
    # Training never reads the kept networks: the same validations at every point.
    for a, b in zip(read(latest, "evaluations.npz"), read(kept, "evaluations.npz")):
        np.testing.assert_array_equal(a, b)
    steps, validations = read(latest, "evaluations.npz")
    test_steps, latest_tests = read(latest, "test.npz")
    _, kept_tests = read(kept, "test.npz")
    np.testing.assert_array_equal(test_steps, steps)  # a test at every validation
    means = validations.mean(axis=1)
    best_so_far = [int(np.argmax(means[: i + 1])) for i in range(len(means))]  # argmax: the first of a tie
    assert best_so_far == [0] * len(means)  # this seed's first validation is its best
    assert latest_tests[-1].mean() < latest_tests[0].mean()
    for i, j in enumerate(best_so_far):  # the kept test at i is the latest networks' test at j
        np.testing.assert_array_equal(kept_tests[i], latest_tests[j])
    np.testing.assert_array_equal(delivered_test_returns(kept), kept_tests[-1])  # model.zip: the kept team
    np.testing.assert_array_equal(delivered_test_returns(latest), latest_tests[-1])
    summary = json.loads((kept / "summary.json").read_text())
    assert summary["kept_networks"] == {"score": means[0], "episodes": 0}
    with pytest.raises(ValueError, match="model.zip: holds no kept networks"):
        OptionSelectors.load(latest / "model.zip", kept_networks=True)


@pytest.mark.determinism  # resume = straight run, bit for bit: CI runs it under several BLAS kernels
def test_a_keep_best_run_stopped_and_resumed_keeps_the_same_networks(line_run, tmp_path):
    keep = [*line_run, "--set", "keep_best=true"]
    [straight] = train.main([*keep, "-f", str(tmp_path / "straight")])
    [staged] = train.main([*keep, "-f", str(tmp_path / "staged"), "--stop-at", "16"])
    # A stopped run's checkpoint gives its kept networks: the team of its last test.
    np.testing.assert_array_equal(delivered_test_returns(staged), read(staged, "test.npz")[1][-1])
    train.main(["selector", "--resume", str(staged), "--no-progress"])
    same_models(straight, staged)
    for a, b in zip(read(straight, "test.npz"), read(staged, "test.npz")):
        np.testing.assert_array_equal(a, b)


@pytest.mark.determinism
def test_keep_best_runs_vectorized_as_they_run_alone(line_run, tmp_path):
    keep = [a if a != "36" else "35-36" for a in line_run]
    keep[keep.index("--seed")] = "--seeds"
    keep += ["--set", "keep_best=true", "--workers", "1"]
    alone = train.main([*keep, "-f", str(tmp_path / "alone")])
    batched = train.main([*keep, "-f", str(tmp_path / "batched"), "--vectorize"])
    for a, b in zip(alone, batched):
        same_models(a, b)
        for x, y in zip(read(a, "test.npz"), read(b, "test.npz")):
            np.testing.assert_array_equal(x, y)


def test_a_checkpoint_from_before_keep_best_existed_resumes(line_run, tmp_path, monkeypatch):
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

    as_before = SelectorRunHyperparams.to_dict

    def without_keep_best(self):
        return {k: v for k, v in as_before(self).items() if k != "keep_best"}

    [straight] = train.main([*line_run, "-f", str(tmp_path / "straight")])
    monkeypatch.setattr(SelectorRunHyperparams, "to_dict", without_keep_best)
    [staged] = train.main([*line_run, "-f", str(tmp_path / "staged"), "--stop-at", "16"])
    monkeypatch.setattr(SelectorRunHyperparams, "to_dict", as_before)
    train.main(["selector", "--resume", str(staged), "--no-progress"])
    same_models(straight, staged)
