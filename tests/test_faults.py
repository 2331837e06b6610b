"""Faults of the library: kills during checkpoint writes, damaged checkpoints, diverging
training, and files readable per the umask (run-level faults: test_run_faults.py)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from options_rl.common_io import atomic_write_bytes, remove_stale_temp_files
from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import NonFiniteTrainingError, OptionSelectors, SelectorConfig
from options_rl.learners.files import persistence
from options_rl.validation import EnvOutputError
from options_rl.wrappers import BatchedOptionRunner
from tests.test_wrappers import rover_skills
from tests.tiny_envs import MatrixGame, index_options

FAST = dict(n_parallel_episodes=8, learning_starts=8, batch_size=16, buffer_size=2000)


def rover_model(seed: int = 5, **overrides) -> OptionSelectors:
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills())
    return OptionSelectors(runner, config=SelectorConfig(**{**FAST, **overrides}), seed=seed)


def q_fingerprint(model: OptionSelectors) -> np.ndarray:
    return model.q_values(BatchedRoverCore(RoverConfig(), n_envs=4).reset(seed=2))


# ---------------------------------------------------------------------- checkpoint writes
@pytest.mark.parametrize("stage", ["model", "buffers", "pointer", "cleanup"])
def test_a_kill_at_any_stage_of_a_checkpoint_write_leaves_the_previous_one_resumable(tmp_path, monkeypatch, stage):
    straight = rover_model().learn(48)
    first = rover_model()
    first.learn(48, callback=lambda m: m.episodes_done < 16)
    first.save_checkpoint(tmp_path)  # the complete checkpoint at 16 episodes
    first.learn(32, callback=lambda m: m.episodes_done < 32, reset_num_episodes=False)

    class Killed(BaseException):
        pass

    def die(*args, **kwargs):
        raise Killed

    target = {"model": "write_zip", "buffers": "save_npz_with_meta", "pointer": "atomic_write_text"}.get(stage)
    if target is not None:
        monkeypatch.setattr(persistence, target, die)
    else:
        monkeypatch.setattr(Path, "unlink", lambda self, missing_ok=False: die())
    if stage == "cleanup":
        with pytest.raises(Killed):
            first.save_checkpoint(tmp_path)
        monkeypatch.undo()
        expected = 32  # the new pointer was in place: the newer checkpoint is the complete one
    else:
        with pytest.raises(Killed):
            first.save_checkpoint(tmp_path)
        monkeypatch.undo()
        expected = 16
    resumed = rover_model()
    resumed.load_checkpoint(tmp_path)
    assert resumed.episodes_done == expected
    resumed.learn(48 - resumed.episodes_done, reset_num_episodes=False)
    np.testing.assert_array_equal(q_fingerprint(straight), q_fingerprint(resumed))
    assert straight.episode_rewards == resumed.episode_rewards


def test_a_damaged_checkpoint_file_is_refused_by_its_checksum(tmp_path):
    model = rover_model().learn(16)
    pointer = model.save_checkpoint(tmp_path)
    with open(tmp_path / pointer["buffers"], "r+b") as f:
        f.seek(100)
        f.write(b"\x00\x01\x02")
    with pytest.raises(ValueError, match="does not match its checksum"):
        rover_model().load_checkpoint(tmp_path)


def test_checkpoints_of_mc_runs_hold_no_next_observations_and_load_back(tmp_path, monkeypatch):
    # The array form of the replay (an env that cannot replay its episodes; compact
    # checkpoints of replayable ones are tested in test_compact_checkpoints.py).
    monkeypatch.setattr(BatchedRoverCore, "replayable", False)
    model = rover_model().learn(24)
    pointer = model.save_checkpoint(tmp_path)
    _, _, arrays = persistence.load_checkpoint_unit(tmp_path)
    assert not [k for k in arrays if "next_observations" in k] and any("observations" in k for k in arrays)
    assert pointer["bytes"][pointer["buffers"]] == (tmp_path / pointer["buffers"]).stat().st_size
    smdp = rover_model(target="smdp").learn(16)
    smdp.save_checkpoint(tmp_path / "smdp")
    assert [k for k in persistence.load_checkpoint_unit(tmp_path / "smdp")[2] if "next_observations" in k]
    again = rover_model()
    again.load_checkpoint(tmp_path)
    np.testing.assert_array_equal(again.buffers[3].observations, model.buffers[3].observations)


def test_stale_temp_files_of_a_killed_write_are_cleaned(tmp_path):
    (tmp_path / ".model.zip.abc123.tmp").write_bytes(b"half")
    atomic_write_bytes(tmp_path / "keep.txt", b"x")
    assert [p.name for p in remove_stale_temp_files(tmp_path)] == [".model.zip.abc123.tmp"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_atomically_written_files_are_readable_per_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = atomic_write_bytes(tmp_path / "results.csv", b"a,b\n")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


# ---------------------------------------------------------------------- non-finite training
def test_non_finite_configs_are_refused_with_the_field_named():
    for bad in (
        {"learning_rate": float("nan")},
        {"learning_rate": float("inf")},
        {"learning_rate": 1e10},
        {"per_eps": -1.0},
        {"per_alpha": float("inf")},
        {"updates_per_episode": float("inf")},
    ):
        with pytest.raises(ValueError, match=f"SelectorConfig.{next(iter(bad))}="):
            SelectorConfig(**bad)


def test_a_loss_that_turns_nan_stops_training_before_the_update():
    # finite rewards (a NaN from the env is refused as the env's: test_a_nan_from_the_env_is_named_as_the_envs)
    # whose float32 targets overflow
    game = MatrixGame([[0.0, 1e300], [1e300, 1.0]])
    model = OptionSelectors(
        BatchedOptionRunner(game, index_options(2)),
        config=SelectorConfig(
            n_parallel_episodes=16,
            learning_starts=16,
            batch_size=16,
            exploration_initial_eps=1.0,
            exploration_final_eps=1.0,
        ),
        seed=0,
    )
    with pytest.raises(NonFiniteTrainingError, match="the loss is (nan|inf)"):
        model.learn(160)
    assert all(bool(torch.isfinite(p).all()) for p in model.q_net.parameters())  # the last finite state


@pytest.mark.parametrize("where", ["reward", "observation"])
def test_a_nan_from_the_env_is_named_as_the_envs(where):
    # M2: a NaN reward or observation from the env is the env's, named with the copy, the agent
    # and the step of the episode where it appeared (it read as "training diverged" before)
    from tests.tiny_parallel_envs import LineWorld, line_options

    class NanAtStep3(LineWorld):
        def step(self, actions):
            obs, rewards, terms, truncs, infos = super().step(actions)
            if self.t == 3:
                if where == "reward":
                    rewards["agent_1"] = float("nan")
                else:
                    obs["agent_1"] = np.array([np.inf, 0.0], np.float32)
            return obs, rewards, terms, truncs, infos

    model = OptionSelectors(
        lambda: NanAtStep3(n_agents=2, length=9, max_cycles=8),
        line_options(max_steps=1),
        SelectorConfig(n_parallel_episodes=2, learning_starts=2, batch_size=2),
        seed=0,
    )
    with pytest.raises(EnvOutputError, match=rf"non-finite {where} .* agent 1 of env copy 0 at step 3 of its episode"):
        model.learn(4)


def test_a_model_with_nan_weights_is_refused_on_load(tmp_path):
    model = rover_model()
    with torch.no_grad():
        model.q_net.weights[0][2, 0, 0] = float("nan")
    path = model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="non-finite"):
        OptionSelectors.load(path, model.runner)
