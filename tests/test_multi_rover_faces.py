"""The PettingZoo face, config validation and bad-input errors of the multi-rover domain."""

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test

from options_rl.envs.multi_rover import ENV_ID, BatchedRoverCore, RoverConfig, parallel_env


def test_parallel_api_test_passes():
    parallel_api_test(parallel_env(), num_cycles=200)
    parallel_api_test(parallel_env(sensor_model="density", time_feature=True, max_cycles=20), num_cycles=50)


def test_registry_make_builds_the_env_with_config():
    env = pettingzoo.make("parallel", ENV_ID, max_cycles=25, coupling=2)
    assert env.config.max_cycles == 25 and env.config.coupling == 2
    assert env.possible_agents == [f"rover_{i}" for i in range(8)]


def test_pettingzoo_face_and_batched_core_give_identical_trajectories():
    cfg = RoverConfig(max_cycles=40)
    env = parallel_env(**cfg.to_dict())
    core = BatchedRoverCore(cfg, n_envs=1)
    obs_pz, _ = env.reset(seed=5)
    obs_core = core.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(cfg.max_cycles):
        np.testing.assert_array_equal(np.stack([obs_pz[a] for a in env.possible_agents]), obs_core[0])
        actions = rng.uniform(-1, 1, size=(1, 8, 2))
        obs_pz, rewards, terms, truncs, _ = env.step({a: actions[0, i] for i, a in enumerate(env.possible_agents)})
        obs_core, reward, terminated, _, _ = core.step(actions)
        assert all(r == reward[0] for r in rewards.values())
        assert all(t == terminated[0] for t in terms.values())
    assert env.agents == []


def test_render_rgb_array_draws_a_frame():
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 5  # a picture, not a blank canvas
    for _ in range(10):
        env.step({a: np.array([1.0, 0.3]) for a in env.agents})
    moved = env.render()
    assert moved.shape == frame.shape and (moved != frame).any()  # the frame follows the rovers
    assert parallel_env().render() is None


def test_state_is_in_state_space():
    env = parallel_env()
    env.reset(seed=0)
    assert env.state_space.contains(env.state())


# ---------------------------------------------------------------------- config
def test_config_yaml_round_trip(tmp_path):
    cfg = RoverConfig(coupling=2, sequence=(1, 0), sensor_model="density", time_feature=True)
    cfg.to_yaml(tmp_path / "rover.yml")
    assert RoverConfig.from_yaml(tmp_path / "rover.yml") == cfg
    assert RoverConfig.from_dict(RoverConfig().to_dict()) == RoverConfig()


@pytest.mark.parametrize(
    "overrides, named",
    [
        ({"coupling": 9}, "coupling=9"),
        ({"obs_radius": 0.0}, "obs_radius=0.0"),
        ({"obs_radius": float("nan")}, "obs_radius=nan"),
        ({"sequence": (0, 7)}, "sequence[1]=7"),
        ({"sequence": ()}, "sequence=()"),
        ({"max_cycles": 0}, "max_cycles=0"),
        ({"max_cycles": 2.5}, "max_cycles=2.5"),
        ({"poi_positions": ((30.0, 0.0),) + RoverConfig().poi_positions[1:]}, "poi_positions[0]=(30.0, 0.0)"),
        ({"poi_types": (0, 1)}, "poi_types=(0, 1)"),
        ({"sensor_model": "lidar"}, "sensor_model='lidar'"),
        ({"start_half_extent": -1.0}, "start_half_extent=-1.0"),
        ({"max_speed": -0.5}, "max_speed=-0.5"),
    ],
)
def test_invalid_config_names_field_and_value(overrides, named):
    with pytest.raises(ValueError) as err:
        RoverConfig(**overrides)
    assert named in str(err.value)


def test_unknown_config_field_is_named():
    with pytest.raises(ValueError, match="n_robots"):
        parallel_env(n_robots=3)


# ---------------------------------------------------------------------- bad actions
@pytest.mark.parametrize("bad", [np.nan, np.inf, 1.5, -1.01])
def test_bad_action_value_names_the_rover(bad):
    core = BatchedRoverCore(RoverConfig(), n_envs=2)
    core.reset(seed=0)
    actions = np.zeros((2, 8, 2))
    actions[1, 5, 1] = bad
    with pytest.raises(ValueError, match=r"rover_5 \(env 1\)"):
        core.step(actions)
    assert core.t == 0  # nothing moved


def test_wrong_action_shape_is_named():
    core = BatchedRoverCore(RoverConfig(), n_envs=2)
    core.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2, 8, 2\).*got \(2, 8\)"):
        core.step(np.zeros((2, 8)))
    env = parallel_env()
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    actions["rover_3"] = np.zeros(3)
    with pytest.raises(ValueError, match=r"rover_3.*\(3,\)"):
        env.step(actions)
    del actions["rover_3"]
    with pytest.raises(ValueError, match="no action for rover_3"):
        env.step(actions)
    actions["rover_3"] = np.array([0.0, 2.0])
    with pytest.raises(ValueError, match="rover_3"):
        env.step(actions)


def test_bad_reset_state_is_rejected():
    core = BatchedRoverCore(RoverConfig())
    with pytest.raises(ValueError, match="positions"):
        core.reset(positions=np.zeros((1, 7, 2)))
    with pytest.raises(ValueError, match="outside the world"):
        core.reset(positions=np.full((1, 8, 2), 30.0))
    with pytest.raises(ValueError, match="n_envs=0"):
        BatchedRoverCore(RoverConfig(), n_envs=0)
