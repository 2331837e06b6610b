"""Behaviour of the batched multi-rover core: kinematics, sensors, coupling, sequence, reward."""

import dataclasses

import numpy as np
import pytest

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig, scripted
from tests.reference_rover import reference_move, reference_observations


def place(core: BatchedRoverCore, positions, headings=None) -> np.ndarray:
    positions = np.asarray(positions, dtype=float).reshape(core.n_envs, core.n_agents, 2)
    if headings is None:
        headings = np.zeros((core.n_envs, core.n_agents))
    return core.reset(
        seed=0, positions=positions, headings=np.asarray(headings, dtype=float).reshape(core.n_envs, core.n_agents)
    )


def still(core: BatchedRoverCore) -> np.ndarray:
    return np.zeros((core.n_envs, core.n_agents, 2))


def far_positions(n: int) -> np.ndarray:
    """Rovers parked along the bottom wall, far from every POI."""
    return np.stack([np.linspace(-2, 2, n), np.full(n, -9.5)], axis=-1)


# ---------------------------------------------------------------------- kinematics
def test_forward_at_heading_zero_moves_half_unit_in_x(config):
    core = BatchedRoverCore(config)
    place(core, far_positions(8))
    start = core.positions.copy()
    actions = still(core)
    actions[0, 0] = [1.0, 0.0]
    core.step(actions)
    np.testing.assert_allclose(core.positions[0, 0], start[0, 0] + [0.5, 0.0])
    np.testing.assert_allclose(core.positions[0, 1:], start[0, 1:])


def test_turn_then_move(config):
    core = BatchedRoverCore(config)
    place(core, np.zeros((8, 2)))
    actions = still(core)
    actions[0, 0] = [1.0, 1.0]  # turn +0.5 rad, then move 0.5 along the new heading
    actions[0, 1] = [-1.0, -1.0]  # turn -0.5 rad, then move backwards
    core.step(actions)
    assert core.headings[0, 0] == pytest.approx(0.5)
    np.testing.assert_allclose(core.positions[0, 0], 0.5 * np.array([np.cos(0.5), np.sin(0.5)]))
    np.testing.assert_allclose(core.positions[0, 1], -0.5 * np.array([np.cos(-0.5), np.sin(-0.5)]))


def test_heading_wraps_to_minus_pi_pi(config):
    core = BatchedRoverCore(config)
    place(core, np.zeros((8, 2)), np.full(8, 3.0))
    actions = still(core)
    actions[..., 1] = 1.0
    core.step(actions)
    assert core.headings[0, 0] == pytest.approx(3.5 - 2 * np.pi)


def test_positions_clip_at_the_wall(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[0] = [23.8, 0.0]
    place(core, positions)
    actions = still(core)
    actions[0, 0] = [1.0, 0.0]
    core.step(actions)
    np.testing.assert_allclose(core.positions[0, 0], [24.0, 0.0])


def test_kernels_match_numpy_reference_on_random_states():
    for sensor_model in ("closest", "density"):
        cfg = RoverConfig(sensor_model=sensor_model, time_feature=True)
        core = BatchedRoverCore(cfg, n_envs=32)
        rng = np.random.default_rng(1)
        pos = rng.uniform([-24, -10], [24, 10], size=(32, 8, 2))
        head = rng.uniform(-np.pi, np.pi, size=(32, 8))
        obs = core.reset(seed=3, positions=pos, headings=head)
        np.testing.assert_allclose(obs, reference_observations(cfg, pos, head, core.progress, 0), rtol=1e-6, atol=1e-7)
        actions = rng.uniform(-1, 1, size=(32, 8, 2))
        obs, *_ = core.step(actions)
        ref_pos, ref_head = reference_move(cfg, pos, head, actions)
        np.testing.assert_allclose(core.positions, ref_pos, atol=1e-12)
        np.testing.assert_allclose(core.headings, ref_head, atol=1e-12)
        np.testing.assert_allclose(
            obs, reference_observations(cfg, ref_pos, ref_head, core.progress, 1), rtol=1e-6, atol=1e-7
        )


def test_quadrant_layout_of_one_poi(config):
    cfg = dataclasses.replace(
        config, poi_positions=((5.0, 0.0),), poi_types=(0,), n_poi_types=1, sequence=(0,), n_rovers=1, coupling=1
    )
    core = BatchedRoverCore(cfg)
    # POI straight ahead and slightly right -> front-right; rotated by +pi/2 heading -> POI to the right-rear.
    obs = core.reset(positions=np.array([[[0.0, 0.1]]]), headings=np.array([[0.0]]))
    assert obs[0, 0, :4].tolist() == pytest.approx([1 / 5, 0, 0, 0], abs=1e-3)
    obs = core.reset(positions=np.array([[[0.0, -0.1]]]), headings=np.array([[np.pi / 2]]))
    assert np.argmax(obs[0, 0, :4]) == 0  # facing +y, the POI is at the right, a hair in front
    obs = core.reset(positions=np.array([[[0.0, 0.1]]]), headings=np.array([[np.pi / 2]]))
    assert np.argmax(obs[0, 0, :4]) == 3  # ... now a hair behind: rear-right
    obs = core.reset(positions=np.array([[[10.0, -0.1]]]), headings=np.array([[0.0]]))
    assert np.argmax(obs[0, 0, :4]) == 2  # behind and to the left
    obs = core.reset(positions=np.array([[[0.0, -0.1]]]), headings=np.array([[np.pi]]))
    assert np.argmax(obs[0, 0, :4]) == 3  # facing -x, +y is on the right: behind and to the right


def test_sensor_saturates_inside_unit_distance(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[0] = [-8.0 + 0.3, 4.0]
    obs = place(core, positions, np.full(8, np.pi))
    assert obs[0, 0, :4].max() == pytest.approx(1.0)


# ---------------------------------------------------------------------- coupling, sequence, reward
def test_two_rovers_observe_nothing_three_do(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[:2] = [[-8.0, 4.5], [-7.0, 4.0]]
    place(core, positions)
    _, _, _, _, info = core.step(still(core))
    assert not info["observed"].any() and info["progress"][0] == 0
    positions[2] = [-8.0, 2.0]  # exactly on the radius counts
    place(core, positions)
    _, _, _, _, info = core.step(still(core))
    assert info["observed"][0].tolist() == [True] + [False] * 7
    assert info["progress"][0] == 1 and info["advanced"][0]


def test_coupling_is_simultaneous_not_accumulated(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[0] = [-6.2, 4.0]  # inside the radius of the type-0 POI at (-8, 4), leaving (heading +x)
    positions[1] = [-8.0, 4.5]  # inside, staying
    positions[2] = [-8.0, 6.3]  # outside, arriving (heading -y)
    headings = np.zeros(8)
    headings[2] = -np.pi / 2
    place(core, positions, headings)
    actions = still(core)
    actions[0, 0] = [1.0, 0.0]
    actions[0, 2] = [1.0, 0.0]
    inside_ever = np.linalg.norm(positions - [-8.0, 4.0], axis=-1) <= 2.0
    for _ in range(3):
        _, _, _, _, info = core.step(actions)
        actions[0, 2] = [0.0, 0.0]
        inside_ever |= np.linalg.norm(info["positions"][0] - [-8.0, 4.0], axis=-1) <= 2.0
        assert not info["observed"].any()
    assert inside_ever.sum() == 3 and info["progress"][0] == 0
    # Over time three rovers have been inside; at no step were three inside together.


def test_out_of_order_types_give_nothing_and_one_advance_per_step(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[0:3] = [[8.0, 4.0], [8.5, 4.0], [7.5, 4.0]]  # type 1 crowded
    positions[3:6] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]  # type 0 crowded
    place(core, positions)
    _, _, _, _, info = core.step(still(core))
    assert info["progress"][0] == 1  # type 0 counted, type 1 not in the same step
    _, _, _, _, info = core.step(still(core))
    assert info["progress"][0] == 2

    positions = far_positions(8)
    positions[0:3] = [[8.0, -4.0], [8.5, -4.0], [7.5, -4.0]]  # only type 3: out of order
    place(core, positions)
    for _ in range(5):
        _, _, _, _, info = core.step(still(core))
    assert info["progress"][0] == 0


def test_reward_only_at_the_last_step(config):
    core = BatchedRoverCore(config, n_envs=2)
    positions = np.stack([far_positions(8)] * 2)
    positions[0, 0:3] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]
    place(core, positions)
    for t in range(1, config.max_cycles + 1):
        _, reward, terminated, truncated, info = core.step(still(core))
        if t < config.max_cycles:
            assert reward.tolist() == [0.0, 0.0] and not terminated.any()
    assert reward.tolist() == [0.25, 0.0]
    assert terminated.all() and not truncated.any()
    with pytest.raises(RuntimeError):
        core.step(still(core))


def test_next_type_one_hot_follows_progress(config):
    core = BatchedRoverCore(config)
    positions = far_positions(8)
    positions[0:3] = [[-8.0, 4.0], [-8.5, 4.0], [-7.5, 4.0]]
    obs = place(core, positions)
    assert obs[0, :, 20:].tolist() == [[1, 0, 0, 0]] * 8
    obs, *_ = core.step(still(core))
    assert obs[0, :, 20:].tolist() == [[0, 1, 0, 0]] * 8


def test_seeded_reset_is_reproducible(config):
    a, b = BatchedRoverCore(config, n_envs=4), BatchedRoverCore(config, n_envs=4)
    np.testing.assert_array_equal(a.reset(seed=7), b.reset(seed=7))
    assert not np.array_equal(a.reset(seed=8), b.reset(seed=7))
    assert np.all(np.abs(a.positions) <= config.start_half_extent)


# ---------------------------------------------------------------------- the team must split
def run_schedule(config: RoverConfig, schedule, n_episodes: int, seed: int) -> np.ndarray:
    core = BatchedRoverCore(config, n_envs=n_episodes)
    core.reset(seed=seed)
    for _ in range(config.max_cycles):
        targets = scripted.nearest_poi_of_type(config, core.positions, schedule(core.progress))
        _, reward, *_ = core.step(scripted.drive_to(config, core.positions, core.headings, targets))
    return reward


def test_split_schedule_completes_and_together_schedules_cannot(config):
    n = 300
    split = run_schedule(config, lambda p: scripted.split_schedule_types(config, p), n, seed=11)
    assert (split == 1.0).mean() >= 0.9, f"split schedule completed only {(split == 1.0).mean():.2f}"

    def together(order):
        """All 8 rovers head for order[progress] (the last entry once past the end)."""
        order = np.asarray(order)
        return lambda progress: np.repeat(order[np.minimum(progress, len(order) - 1)][:, None], 8, axis=1)

    schedules = {
        "next type needed": lambda p: scripted.together_schedule_types(config, p),
        "types 0, 2, 1, 3": together((0, 2, 1, 3)),
        "types 1, 0, 2, 3": together((1, 0, 2, 3)),
        "type 0 only": together((0,)),
    }
    for name, schedule in schedules.items():
        together = run_schedule(config, schedule, n, seed=12)
        assert together.max() <= 0.5, f"together schedule '{name}' reached {together.max()}"
