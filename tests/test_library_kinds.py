"""Skill libraries of any kind: MLP, Stable-Baselines3 and scripted options (and predicates)
saved, loaded without unpickling, and acting identically."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from options_rl.common_io import META_KEY, save_npz_with_meta
from options_rl.options import Option, OptionLibrary, UntrustedCodeError
from tests.tiny_parallel_envs import go_left, line_options, not_at_start

OBS = spaces.Box(0.0, 1.0, (2,), np.float32)


def sb3_options() -> list[Option]:
    from stable_baselines3 import DQN, PPO

    env = gym.make("CartPole-v1")
    ppo = PPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, policy_kwargs={"net_arch": [16]})
    ppo.learn(128)
    dqn = DQN("MlpPolicy", env, seed=0, learning_starts=0, policy_kwargs={"net_arch": [8, 8]})
    dqn.learn(64)
    return [
        Option.from_sb3(ppo, name="ppo", max_steps=3),
        Option.from_sb3(dqn, name="dqn", max_steps=3, initiation=not_at_start),
    ]


def test_sb3_and_scripted_options_round_trip_and_act_identically(tmp_path):
    options = [*sb3_options(), Option(go_left, name="scripted_left", max_steps=2, termination=not_at_start)]
    box = spaces.Box(-np.inf, np.inf, (4,), np.float32)
    lib = OptionLibrary(options, observation_space=box, action_space=spaces.Discrete(2))
    path = lib.save(tmp_path / "mixed.npz")
    with open(path, "rb") as f:
        assert b"cloudpickle" not in f.read()
    loaded = OptionLibrary.load(
        path, observation_space=box, action_space=spaces.Discrete(2), trusted_modules=["tests.tiny_parallel_envs"]
    )
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    for a, b in zip(options, loaded):
        np.testing.assert_array_equal(a.act_batch(obs), b.act_batch(obs))
        assert a.name == b.name and a.max_steps == b.max_steps
    assert loaded[1].initiation is not_at_start and loaded[2].termination is not_at_start
    with pytest.raises(ValueError, match="made for actions in Discrete"):
        OptionLibrary.load(path, action_space=spaces.Box(-1, 1, (2,)), trusted_modules=["tests"])


def test_a_file_naming_a_missing_module_is_refused_clearly(tmp_path):
    lib = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3))
    path = lib.save(tmp_path / "lib.npz")
    with np.load(path) as npz:
        contents = {k: npz[k] for k in npz.files}
    meta = json.loads(str(contents.pop(META_KEY)))
    meta.pop("digests")
    meta.pop("meta_digest")
    meta["options"][0]["policy"]["path"] = "no_such_package.skills:go_right"
    save_npz_with_meta(tmp_path / "bad.npz", meta, contents)
    trusted = ["tests", "no_such_package"]
    with pytest.raises(
        ValueError,
        match=r"bad.npz: option 'right' policy: 'no_such_package.skills:go_right' is not a registered .*cannot be imported",
    ):
        OptionLibrary.load(tmp_path / "bad.npz", trusted_modules=trusted)
    meta["options"][0]["policy"] = {"type": "sb3", "policy_class": "os:system"}
    save_npz_with_meta(tmp_path / "hostile.npz", meta, contents)
    with pytest.raises(UntrustedCodeError, match="class 'os:system' is not one that SB3's registries list"):
        OptionLibrary.load(tmp_path / "hostile.npz", trusted_modules=trusted)


def test_closures_cannot_be_saved_by_name(tmp_path):
    lib = OptionLibrary([Option(lambda o: 0, name="anon")], observation_space=OBS, action_space=spaces.Discrete(3))
    with pytest.raises(ValueError, match="module-level function"):
        lib.save(tmp_path / "x.npz")
