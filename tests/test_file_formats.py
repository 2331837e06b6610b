"""The selector files' records (ModelHeader, TrainingState): what the model writes is what it
reads back, earlier files (without agent names or a state size) still load, and a bad key is
refused by name."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.files.formats import ModelHeader, TrainingState
from tests.tiny_parallel_envs import LineWorld, line_options


@pytest.fixture()
def trained():
    config = SelectorConfig(n_parallel_episodes=4, learning_starts=4, batch_size=8, buffer_size=500)
    model = OptionSelectors(LineWorld, line_options(), config, seed=3).learn(8)
    return model, LineWorld, line_options()


def test_header_and_state_round_trip_through_json(trained):
    model, _, _ = trained
    header = ModelHeader.of(model)
    again = ModelHeader.from_json(json.loads(json.dumps(header.to_json())), "memory")
    assert again == header and again.episodes_done == 8 and again.seed == 3
    state = model.training_state()
    assert TrainingState.from_json(json.loads(json.dumps(state.to_json())), "memory") == state
    assert state.batches_done == 2 and len(state.episode_rewards) == 8


def test_a_checkpoint_restores_the_training_state_it_wrote(trained, tmp_path):
    model, env, options = trained
    model.save_checkpoint(tmp_path)
    fresh = OptionSelectors(env, options, model.config, seed=3)
    fresh.load_checkpoint(tmp_path)
    assert fresh.training_state() == model.training_state() and fresh.episodes_done == model.episodes_done
    assert fresh.rng.random() == model.rng.random()


def test_a_model_file_from_before_agent_names_and_state_size_loads(trained, tmp_path):
    model, _, _ = trained
    path = model.save(tmp_path / "model.zip")
    old = tmp_path / "old.zip"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(old, "w") as dst:
        for item in src.infolist():
            payload = src.read(item.filename)
            if item.filename == "data":
                data = json.loads(payload)
                del data["agent_names"], data["state_dim"]
                payload = json.dumps(data).encode()
            dst.writestr(item, payload)
    acting = OptionSelectors.load(old)
    obs = np.array([[[0.0, 0.0], [0.6, 0.5]]], np.float32)
    np.testing.assert_array_equal(acting.q_values(obs), model.q_values(obs))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("n_agents"), "has no 'n_agents'"),
        (lambda d: d.update(seed="3"), "seed='3' is not of type"),
        (lambda d: d.update(n_options=True), "n_options=True is not of type"),
        (lambda d: d.update(agent_names="agent_0"), "agent_names='agent_0' is not a list"),
    ],
)
def test_a_bad_header_is_refused_naming_the_key(trained, change, message):
    data = ModelHeader.of(trained[0]).to_json()
    change(data)
    with pytest.raises(ValueError, match=message):
        ModelHeader.from_json(data, "model.zip")
