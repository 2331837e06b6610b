"""Compact checkpoints: a replayable env's checkpoint stores the batches' choices instead of the
replay observations, and loading rebuilds the buffers by replaying the episodes, exactly."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.data.replay_log import ReplayLog
from options_rl.learners.files.persistence import read_pointer
from options_rl.learners.seed_batch import SeedBatch
from options_rl.options import OptionLibrary
from options_rl.zoo.domains.registry import EnvSpec
from options_rl.zoo.training.selector_settings import make_runner
from tests.helpers import QMIX_ABOVE_MEDIAN, assert_same_training

# Bit-identity across batching, replay and resume: CI runs these under several BLAS kernels too.
pytestmark = pytest.mark.determinism

# A buffer of 400 rows wraps several times in 120 episodes of 10 envs (about 7 decisions per
# agent and episode), so the log must drop old batches and the replay start mid-ring.
BASE = dict(n_parallel_episodes=10, learning_starts=10, batch_size=16, buffer_size=400)
VARIANTS = {
    "thesis": ("fixed", {}),
    "coordinated": (
        "termination",
        {"mixer": "qmix", "hysteretic_weight": 0.2, "committed_exploration": 0.6, "team_exploration": 0.3},
    ),
    "qmix_above_median": ("termination", QMIX_ABOVE_MEDIAN),
    "smdp_per_double": ("fixed", {"target": "smdp", "replay": "prioritized", "double_q": True}),
    "lambda_lenient": ("termination", {"target": "lambda", "td_lambda": 0.8, "lenient": True}),
}


def model_for(library: Path, variant: str, seed: int = 5, spec: EnvSpec | None = None) -> OptionSelectors:
    mode, overrides = VARIANTS[variant]
    runner = make_runner(spec or EnvSpec("MultiRover-v0"), OptionLibrary.load(library), mode, 10)
    return OptionSelectors(runner, config=SelectorConfig(**{**BASE, **overrides}), seed=seed)


def stored_arrays(folder: Path) -> list[str]:
    with zipfile.ZipFile(folder / read_pointer(folder)["buffers"]) as archive:
        return [name.removesuffix(".npy") for name in archive.namelist()]


@pytest.mark.parametrize(
    "variant",
    [
        pytest.param(v, marks=pytest.mark.slow) if v in ("lambda_lenient", "smdp_per_double") else v
        for v in sorted(VARIANTS)
    ],
)
def test_a_compact_checkpoint_resumes_bit_identically(library, tmp_path, variant):
    trained = model_for(library, variant).learn(120)
    assert all(b.full for b in trained.learner.ring_buffers())  # the rings have wrapped
    pointer = trained.save_checkpoint(tmp_path)
    names = stored_arrays(tmp_path)
    assert not [n for n in names if n.endswith(("/observations", "/next_observations", "/states"))]
    assert "replay_log/choices" in names

    resumed = model_for(library, variant)
    resumed.load_checkpoint(tmp_path)
    assert_same_training(trained, resumed)  # every buffer field, observations included
    trained.learn(40, reset_num_episodes=False)
    resumed.learn(40, reset_num_episodes=False)
    assert_same_training(trained, resumed)
    assert pointer["episodes_done"] == 120


@pytest.mark.slow
def test_a_log_written_with_blake2b_digests_still_resumes(library, tmp_path, monkeypatch):
    # Logs from before the digest kind was stored hold blake2b digests and no "digest_kind".
    trained = model_for(library, "coordinated")
    trained.replay_log = ReplayLog([b.buffer_size for b in trained.learner.ring_buffers()], "blake2b")
    trained.learn(60)
    new_arrays = ReplayLog.arrays

    def as_before(log: ReplayLog) -> dict[str, np.ndarray]:
        return {k: v for k, v in new_arrays(log).items() if k != "replay_log/digest_kind"}

    monkeypatch.setattr(ReplayLog, "arrays", as_before)
    trained.save_checkpoint(tmp_path)
    assert "replay_log/digest_kind" not in stored_arrays(tmp_path)
    monkeypatch.undo()
    resumed = model_for(library, "coordinated")
    resumed.load_checkpoint(tmp_path)
    assert resumed.replay_log.digest_kind == "blake2b"
    assert_same_training(trained, resumed)
    trained.learn(20, reset_num_episodes=False)
    resumed.learn(20, reset_num_episodes=False)
    assert_same_training(trained, resumed)
    assert model_for(library, "coordinated").replay_log.digest_kind == "sha256"  # new runs
    with pytest.raises(ValueError, match="digest_kind='md5'"):
        ReplayLog([10], "md5")


def test_the_log_keeps_only_the_batches_the_buffers_still_hold(library):
    model = model_for(library, "thesis").learn(200)
    log = model.replay_log
    assert (log.total_rows >= 400).all()
    assert ((log.total_rows - log.batches[0].rows) < 400).any()  # the oldest batch still has rows
    assert len(log.batches) < model.batches_done
    assert [b.index for b in log.batches] == list(range(model.batches_done - len(log.batches), model.batches_done))


@pytest.mark.slow
def test_a_buffer_that_has_not_wrapped_is_replayed_from_the_first_batch(library, tmp_path):
    model = model_for(library, "coordinated").learn(20)  # 400 rows are not full after 20 episodes
    assert not model.joint_buffer.full and [b.index for b in model.replay_log.batches] == [0, 1]
    model.save_checkpoint(tmp_path)
    resumed = model_for(library, "coordinated")
    resumed.load_checkpoint(tmp_path)
    assert_same_training(model, resumed)


@pytest.mark.slow
def test_after_a_full_checkpoint_the_next_ones_store_arrays_until_the_log_covers_the_buffers(library, tmp_path):
    model = model_for(library, "thesis").learn(120)
    model.replay_log = None  # as a model whose env was not replayable wrote it
    model.save_checkpoint(tmp_path / "full")
    assert "agent0/observations" in stored_arrays(tmp_path / "full")

    resumed = model_for(library, "thesis")
    resumed.load_checkpoint(tmp_path / "full")
    resumed.learn(10, reset_num_episodes=False)  # one batch: the log does not cover the buffers yet
    resumed.save_checkpoint(tmp_path / "early")
    assert "agent0/observations" in stored_arrays(tmp_path / "early")
    resumed.learn(270, reset_num_episodes=False)
    resumed.save_checkpoint(tmp_path / "later")
    assert "agent0/observations" not in stored_arrays(tmp_path / "later")
    again = model_for(library, "thesis")
    again.load_checkpoint(tmp_path / "later")
    assert_same_training(resumed, again)


def test_an_env_that_does_not_replay_its_episodes_is_refused_by_name(library, tmp_path):
    model_for(library, "thesis").learn(40).save_checkpoint(tmp_path)
    other_starts = EnvSpec("MultiRover-v0", {"start_half_extent": 3.0})
    resumed = model_for(library, "thesis", spec=other_starts)
    with pytest.raises(ValueError, match="batch 0 replays to other episodes than it was trained on"):
        resumed.load_checkpoint(tmp_path)


def test_a_non_replayable_env_checkpoints_its_observations(library, tmp_path, monkeypatch):
    model = model_for(library, "thesis")
    monkeypatch.setattr(type(model.runner.env), "replayable", False)
    model = model_for(library, "thesis").learn(40)
    assert model.replay_log is None
    model.save_checkpoint(tmp_path)
    assert "agent0/observations" in stored_arrays(tmp_path)
    resumed = model_for(library, "thesis")
    resumed.load_checkpoint(tmp_path)
    assert_same_training(model, resumed)


@pytest.mark.slow
def test_a_seed_trained_in_a_batch_logs_the_same_replay_as_alone(library, tmp_path):
    seeds = [3, 4]
    alone = [model_for(library, "coordinated", seed=s).learn(60) for s in seeds]
    batched = [model_for(library, "coordinated", seed=s) for s in seeds]
    mode, _ = VARIANTS["coordinated"]
    fused = make_runner(EnvSpec("MultiRover-v0"), OptionLibrary.load(library), mode, 10 * len(seeds))
    SeedBatch(batched, fused).learn(60)
    for a, b in zip(alone, batched):
        assert ReplayLog.arrays(a.replay_log).keys() == ReplayLog.arrays(b.replay_log).keys()
        for key, value in a.replay_log.arrays().items():
            np.testing.assert_array_equal(value, b.replay_log.arrays()[key])
    batched[1].save_checkpoint(tmp_path)
    resumed = model_for(library, "coordinated", seed=4)
    resumed.load_checkpoint(tmp_path)
    assert_same_training(alone[1], resumed)


def test_a_replay_log_with_inconsistent_arrays_is_refused():
    log = ReplayLog([100])
    log.append(0, np.array([1, 2, 3]), np.array([3]), np.zeros(8, np.uint8))
    arrays = log.arrays()
    arrays["replay_log/choice_counts"] = np.array([4])
    with pytest.raises(ValueError, match="add up to 4, there are 3 choices"):
        ReplayLog.from_arrays([100], arrays)
    del arrays["replay_log/digests"]
    with pytest.raises(ValueError, match="digests"):
        ReplayLog.from_arrays([100], arrays)


def test_a_log_that_does_not_replay_when_written_falls_back_to_a_full_checkpoint_that_resumes(library, tmp_path):
    trained = model_for(library, "coordinated").learn(60)
    # As on a machine whose arithmetic made the episodes depend on what was computed beside them:
    # the logged digest of the newest batch is not what a replay gives.
    newest = trained.replay_log.batches[-1]
    trained.replay_log.batches[-1] = type(newest)(newest.index, newest.choices, newest.rows, newest.digest ^ 1)
    with pytest.warns(RuntimeWarning, match="do not replay to what was trained on"):
        trained.save_checkpoint(tmp_path)
    names = stored_arrays(tmp_path)
    assert "joint/observations" in names or any(n.endswith("/observations") for n in names)
    assert "replay_log/choices" not in names
    resumed = model_for(library, "coordinated")
    resumed.load_checkpoint(tmp_path)
    assert_same_training(trained, resumed)
    trained.learn(40, reset_num_episodes=False)
    resumed.learn(40, reset_num_episodes=False)
    assert_same_training(trained, resumed)
    assert trained.replay_refused  # and later checkpoints stay full without checking again
