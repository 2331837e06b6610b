"""AsyncVectorParallelEnv: the same protocol and the same results as VectorParallelEnv for the
same factories and seeds (it runs VectorParallelEnv's code in each worker), through the option
runner and the selectors too; a worker that dies, or an env that raises, is reported by name."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.wrappers import AsyncVectorParallelEnv, BatchedOptionRunner, EnvWorkerError, VectorParallelEnv
from tests.tiny_parallel_envs import LineWorld, dies_on_step, line_options, raises_on_step

FACTORY = partial(LineWorld, n_agents=3, length=4, max_cycles=6)


@pytest.mark.parametrize("parent_block", [False, True])
def test_async_steps_equal_sync_steps_with_auto_resets_and_states(parent_block):
    sync = VectorParallelEnv([FACTORY] * 5)
    async_env = AsyncVectorParallelEnv([FACTORY] * 5, n_workers=2, parent_block=parent_block)
    try:
        assert len(async_env._processes) == (1 if parent_block else 2)  # block 0 in this process, or not
        assert async_env.blocks == [(0, 2), (2, 5)] and async_env.horizon == sync.horizon == 6
        np.testing.assert_array_equal(async_env.reset(seed=7), sync.reset(seed=7))
        np.testing.assert_array_equal(async_env.reset(seed=[1, 1, 1, 1, 1]), sync.reset(seed=[1, 1, 1, 1, 1]))
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(20):
            actions = rng.integers(0, 3, (5, 3))
            a, s = async_env.step(actions), sync.step(actions)
            for x, y in zip(a[:4], s[:4]):
                np.testing.assert_array_equal(x, y)
            for key in ("alive", "terminations", "truncations", "final_obs"):
                np.testing.assert_array_equal(a[4][key], s[4][key])
            assert a[4].get("final_state", {}).keys() == s[4].get("final_state", {}).keys()
            ended += int(s[2].sum() + s[3].sum())
            np.testing.assert_array_equal(async_env.state(), sync.state())
            np.testing.assert_array_equal(async_env.alive, sync.alive)
        assert ended > 0  # auto-resets happened
    finally:
        async_env.close()


def test_selectors_train_the_same_on_async_and_sync_envs():
    config = SelectorConfig(n_parallel_episodes=4, learning_starts=4, batch_size=8, buffer_size=500)
    models = []
    for make in (VectorParallelEnv, partial(AsyncVectorParallelEnv, n_workers=2)):
        env = make([FACTORY] * 4)
        runner = BatchedOptionRunner(env, line_options(), decision_mode="termination")
        models.append(OptionSelectors(runner, config=config, seed=1).learn(16))
        if hasattr(env, "close"):
            env.close()
    assert models[0].episode_rewards == models[1].episode_rewards
    for p, q in zip(models[0].q_net.parameters(), models[1].q_net.parameters()):
        assert bool((p == q).all())


def test_a_worker_that_dies_is_reported_by_name():
    env = AsyncVectorParallelEnv([LineWorld, LineWorld, dies_on_step, LineWorld], n_workers=2)
    try:
        env.reset(seed=0)
        env.step(np.zeros((4, 2), dtype=np.int64))
        with pytest.raises(EnvWorkerError, match=r"env worker 1 \(envs 2-3\) died with exit code 3"):
            env.step(np.zeros((4, 2), dtype=np.int64))
    finally:
        env.close()


def test_an_env_that_raises_names_its_worker_and_keeps_its_traceback():
    env = AsyncVectorParallelEnv([LineWorld, raises_on_step], n_workers=2)
    try:
        env.reset(seed=0)
        with pytest.raises(EnvWorkerError, match=r"env worker 1 \(envs 1-1\): RuntimeError: a bug in the env") as err:
            env.step(np.zeros((2, 2), dtype=np.int64))
        assert "Traceback" in str(err.value)
    finally:
        env.close()
    with pytest.raises(ValueError, match="n_workers=3: must be an integer in"):
        AsyncVectorParallelEnv([FACTORY, FACTORY], n_workers=3)
    with pytest.raises(ValueError, match=r"env worker 1's envs have agents \['agent_0', 'agent_1'\]"):
        AsyncVectorParallelEnv([FACTORY, LineWorld], n_workers=2)


@pytest.mark.parametrize("measured", ["blocks", "in this process"])
def test_zoo_training_with_env_workers_equals_training_without(tmp_path, monkeypatch, measured):
    # --env-workers measures which stepping is faster for the env (once per process); both
    # choices give the training without workers
    import yaml
    from gymnasium import spaces

    from options_rl.options import OptionLibrary
    from options_rl.zoo import train
    from options_rl.zoo.domains import registry
    from tests.test_library_kinds import OBS

    monkeypatch.setattr(registry, "_STEPPING_CHOICE", {})
    monkeypatch.setattr(registry.EnvSpec, "_measure_stepping", lambda self, n, k: measured)

    lib = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(tmp_path / "l.npz")
    env = "tests.tiny_parallel_envs:line_world"
    selector = {"n_parallel_episodes": 4, "learning_starts": 4, "batch_size": 8}
    hp = {"n_episodes": 16, "eval_every": 8, "n_eval_episodes": 4, "n_test_episodes": 8, "test_every": 8}
    (tmp_path / "hp.yml").write_text(yaml.safe_dump({env: {**hp, "selector": selector}}))
    common = [
        "selector",
        "--env",
        env,
        "--skills",
        str(lib),
        "--hyperparams",
        str(tmp_path / "hp.yml"),
        "--no-progress",
    ]
    (one,) = train.main([*common, "-f", str(tmp_path / "one")])
    (two,) = train.main([*common, "--env-workers", "2", "-f", str(tmp_path / "two")])
    assert (one / "progress.csv").read_text() == (two / "progress.csv").read_text()
    for name in ("test.npz", "evaluations.npz"):
        with np.load(one / name) as a, np.load(two / name) as b:
            np.testing.assert_array_equal(a["results"], b["results"])
    with pytest.raises(ValueError, match="env_workers=2: MultiRover-v0 steps its copies in one native batched core"):
        from options_rl.zoo.domains.registry import EnvSpec

        EnvSpec("MultiRover-v0").make_batched(4, 2)


def test_env_workers_measure_both_steppings_once_and_say_which(capsys, monkeypatch):
    from options_rl.zoo.domains import registry

    monkeypatch.setattr(registry, "_STEPPING_CHOICE", {})
    spec = registry.EnvSpec("tests.tiny_parallel_envs:line_world")
    first = spec.make_batched(4, 2)
    said = capsys.readouterr().out
    assert "env workers: tests.tiny_parallel_envs:line_world steps" in said and "in 2 blocks (one here, 1 in" in said
    second = spec.make_batched(4, 2)  # measured once: nothing said again
    assert capsys.readouterr().out == "" and type(first) is type(second)
    for env in (first, second):
        if isinstance(env, AsyncVectorParallelEnv):
            env.close()
