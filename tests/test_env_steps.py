"""The runner never steps a copy whose episode has ended, counts the env steps it takes, and
gives the same episodes as stepping every copy did."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.wrappers import AsyncVectorParallelEnv, BatchedOptionRunner, VectorParallelEnv
from tests.tiny_parallel_envs import LineWorld, line_options


def uneven_world() -> LineWorld:
    """Episodes of 3 to 12 steps, by how the agents choose."""
    return LineWorld(n_agents=2, length=3, max_cycles=12)


class EveryCopyStepped(VectorParallelEnv):
    """VectorParallelEnv as it was: every copy stepped, ended ones auto-reset."""

    steps_active_only = False


def play(runner: BatchedOptionRunner, n_batches: int, seed: int = 0) -> list[np.ndarray]:
    """Episode returns of random option choices over n_batches batches."""
    rng = np.random.default_rng(seed)
    returns = []
    for batch in range(n_batches):
        point = runner.reset(seed=100 * batch)
        while not point.done.all():
            scores = np.where(
                runner.action_mask(point.obs), rng.random((*point.needs_decision.shape, runner.n_options)), -1
            )
            point = runner.step(scores.argmax(axis=-1))
        returns.append(point.episode_return)
    return returns


def test_a_copy_left_out_keeps_its_observation_and_is_not_reset():
    env = VectorParallelEnv([uneven_world] * 3)
    first = env.reset(seed=0)
    actions = np.full((3, 2), 2)  # right
    obs, reward, terminated, truncated, _ = env.step(actions, active=np.array([True, False, True]))
    np.testing.assert_array_equal(obs[1], first[1])
    assert reward[1].tolist() == [0.0, 0.0] and not terminated[1] and not truncated[1]
    assert env.copies_stepped == 2
    terminated = np.zeros(3, bool)
    while not terminated[0]:  # copy 0 reaches the end: not reset with a mask
        obs, reward, terminated, *_ = env.step(actions, active=np.array([True, False, False]))
    assert not env.alive[0].any()
    with pytest.raises(RuntimeError, match="env 0's episode is over"):
        env.step(actions, active=np.array([True, False, False]))
    with pytest.raises(ValueError, match=r"active: expected shape \(3,\)"):
        env.step(actions, active=np.ones(2, bool))


@pytest.mark.parametrize("workers", [0, 2])
def test_every_step_is_inside_an_episode_and_the_episodes_are_the_same(workers):
    fns = [uneven_world] * 8
    batched = VectorParallelEnv(fns) if workers == 0 else AsyncVectorParallelEnv(fns, n_workers=workers)
    try:
        runner = BatchedOptionRunner(batched, line_options(max_steps=1))
        returns = play(runner, 5)
        assert batched.copies_stepped == runner.env_steps  # no step outside an episode
    finally:
        if workers:
            batched.close()
    reference_env = EveryCopyStepped(fns)
    reference = BatchedOptionRunner(reference_env, line_options(max_steps=1))
    expected = play(reference, 5)
    for got, want in zip(returns, expected):
        np.testing.assert_array_equal(got, want)
    assert reference.env_steps == runner.env_steps
    assert reference_env.copies_stepped > reference.env_steps  # stepping every copy wasted some


def test_a_run_records_its_env_steps(library, tmp_path):
    import json

    from options_rl.envs.multi_rover import RoverConfig
    from options_rl.learners import OptionSelectors, SelectorConfig
    from options_rl.zoo import train
    from tests.helpers import TINY
    from tests.tiny_parallel_envs import line_world

    [run] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_steps"] == 100 * RoverConfig().max_cycles  # 100 episodes of 60 steps
    rows = (run / "progress.csv").read_text().splitlines()
    column = rows[0].split(",").index("env_steps")
    assert int(float(rows[-1].split(",")[column])) == summary["env_steps"]
    config = SelectorConfig(n_parallel_episodes=4, learning_starts=4, batch_size=2)
    model = OptionSelectors(line_world, line_options(), config, seed=0).learn(12)
    assert model.env_steps_done == model.runner.env_steps > 0  # uneven episodes: their steps, not 12 x 8
