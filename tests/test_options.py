"""Option, MLPPolicy and the OptionLibrary file: behaviour, round trips and clear errors."""

import json
import zipfile

import numpy as np
import pytest
from gymnasium import spaces

from options_rl.common_io import META_KEY
from options_rl.options import MLPPolicy, Option, OptionLibrary, SensorThreshold
from options_rl.options.mlp import n_params, unflatten
from options_rl.options.option import ThresholdTable


def make_policy(seed: int = 0, sizes=(6, 5, 2), input_indices=None) -> MLPPolicy:
    rng = np.random.default_rng(seed)
    return MLPPolicy.from_flat(rng.normal(size=n_params(sizes)), sizes, input_indices=input_indices)


def make_library(n_options: int = 2) -> OptionLibrary:
    options = [
        Option(
            make_policy(i, input_indices=range(6)),
            name=f"skill_{i}",
            max_steps=5 + i,
            termination=SensorThreshold([0, 1], 0.5) if i == 0 else None,
        )
        for i in range(n_options)
    ]
    return OptionLibrary(
        options,
        observation_space=spaces.Box(0, 1, (8,), np.float32),
        action_space=spaces.Box(-1, 1, (2,), np.float32),
        env_config={"coupling": 3, "sequence": [0, 1]},
        training={"seconds": [1.5, 2.0]},
    )


def test_mlp_matches_hand_computation_and_batches():
    w0, b0 = np.array([[1.0, -1.0], [0.5, 0.0]]), np.array([0.0, 0.1])
    w1, b1 = np.array([[2.0], [1.0]]), np.array([-0.5])
    policy = MLPPolicy([w0, w1], [b0, b1])
    x = np.array([0.3, -0.2])
    expected = np.tanh(np.tanh(x @ w0 + b0) @ w1 + b1)
    np.testing.assert_allclose(policy(x), expected, rtol=1e-6)
    batch = np.stack([x, -x, 2 * x]).reshape(3, 1, 2)
    out = policy(batch)
    assert out.shape == (3, 1, 1)
    np.testing.assert_allclose(out[0, 0], expected, rtol=1e-6)


def test_flat_parameter_layout_round_trips():
    sizes = (4, 3, 2)
    params = np.arange(n_params(sizes), dtype=float)
    weights, biases = unflatten(params, sizes)
    assert [w.shape for w in weights] == [(4, 3), (3, 2)] and [b.shape for b in biases] == [(3,), (2,)]
    assert weights[0][0, 0] == 0 and biases[0][0] == 12 and weights[1][0, 0] == 15
    with pytest.raises(ValueError, match="need 23"):
        unflatten(np.zeros(22), sizes)


def test_option_defaults_and_batched_forms():
    opt = Option(make_policy(), name="go", max_steps=3)
    obs = np.random.default_rng(0).uniform(size=(4, 6))
    assert opt.act_batch(obs).shape == (4, 2)
    assert not opt.terminates(obs[0]) and opt.can_start(obs[0])
    assert opt.terminates_batch(obs).tolist() == [False] * 4
    plain = Option(
        lambda o: np.array([o[0], -o[0]]),
        name="plain",
        termination=lambda o: o[0] > 0.5,
        initiation=lambda o: o[1] < 0.5,
    )
    np.testing.assert_allclose(plain.act_batch(obs), np.stack([[o[0], -o[0]] for o in obs]))
    assert plain.terminates_batch(obs).tolist() == (obs[:, 0] > 0.5).tolist()
    assert plain.can_start_batch(obs).tolist() == (obs[:, 1] < 0.5).tolist()
    with pytest.raises(ValueError, match="max_steps=0"):
        Option(make_policy(), name="bad", max_steps=0)


def test_sensor_threshold_predicate():
    term = SensorThreshold([1, 2], 0.5)
    assert term(np.array([0.9, 0.2, 0.49])) is False
    assert term(np.array([0.0, 0.2, 0.5])) is True
    assert term(np.array([[0.0, 0.6, 0.0], [0.0, 0.1, 0.1]])).tolist() == [True, False]


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64])
def test_threshold_table_equals_each_options_own_predicate(dtype):
    # 0.1 is not a float32: the table must compare as the scalar predicate does (in float32 for
    # float32 observations; in float64, not truncated, for integer ones).
    scale = 10 if dtype == np.int64 else 1
    predicates = [SensorThreshold([0, 1], 0.1 * scale), SensorThreshold([2, 3], 0.5 * scale)]
    predicates.append(SensorThreshold([1, 4], 0.35 * scale))
    table = ThresholdTable.of(predicates)
    rng = np.random.default_rng(0)
    values = np.array([0.0, 0.1, 0.3, 0.5, 0.7]) * scale
    obs = rng.choice(values.astype(dtype), size=(40, 6, 5))
    current = rng.integers(-1, 3, size=(40, 6))
    expected = np.zeros(current.shape, dtype=bool)
    for k, predicate in enumerate(predicates):
        expected[current == k] = predicate(obs[current == k])
    assert expected.any() and not expected.all()
    assert np.array_equal(table(obs, current), expected)
    assert ThresholdTable.of([SensorThreshold([0], 0.5), SensorThreshold([0, 1], 0.5)]) is None
    assert ThresholdTable.of([SensorThreshold([0], 0.5), None]) is None


def test_library_save_load_round_trips_exactly(tmp_path):
    library = make_library()
    path = library.save(tmp_path / "skills.npz")
    loaded = OptionLibrary.load(
        path, observation_space=spaces.Box(0, 1, (8,), np.float32), env_config={"coupling": 3, "sequence": [0, 1]}
    )
    assert loaded.names == library.names
    assert [o.max_steps for o in loaded] == [5, 6]
    assert loaded.training == library.training and loaded.env_config == library.env_config
    obs = np.random.default_rng(1).uniform(size=(10, 8)).astype(np.float32)
    for a, b in zip(library, loaded):
        np.testing.assert_array_equal(a.act_batch(obs), b.act_batch(obs))
        np.testing.assert_array_equal(a.terminates_batch(obs), b.terminates_batch(obs))
    assert loaded.observation_space == library.observation_space
    assert not list(tmp_path.glob("*.tmp"))  # the temp file was renamed away


def test_truncated_file_gives_clear_error(tmp_path):
    path = make_library().save(tmp_path / "skills.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        OptionLibrary.load(path)


def test_corrupt_array_fails_its_checksum(tmp_path):
    path = make_library().save(tmp_path / "skills.npz")
    with np.load(path, allow_pickle=False) as npz:
        contents = {k: npz[k] for k in npz.files}
    contents["option1/w0"] = contents["option1/w0"] + 1.0
    with open(path, "wb") as f:
        np.savez(f, **contents)
    with pytest.raises(ValueError, match=r"'option1/w0' does not match its checksum"):
        OptionLibrary.load(path)


def test_shape_mismatch_inside_the_file_is_named(tmp_path):
    path = make_library().save(tmp_path / "skills.npz")
    with np.load(path, allow_pickle=False) as npz:
        contents = {k: npz[k] for k in npz.files}
    meta = json.loads(str(contents[META_KEY]))
    meta["options"][0]["policy"]["layer_sizes"] = [6, 7, 2]
    meta.pop("digests")
    from options_rl.common_io import save_npz_with_meta

    contents.pop(META_KEY)
    save_npz_with_meta(path, meta, contents)
    with pytest.raises(ValueError, match=r"skill_0.*'option0/w0' has shape \(6, 5\).*need \(6, 7\)"):
        OptionLibrary.load(path)


def test_mismatched_env_is_named(tmp_path):
    path = make_library().save(tmp_path / "skills.npz")
    with pytest.raises(ValueError, match=r"shape \(8,\).*\(24,\)"):
        OptionLibrary.load(path, observation_space=spaces.Box(0, 1, (24,), np.float32))
    with pytest.raises(ValueError, match=r"env_config\['coupling'\]=3.*2"):
        OptionLibrary.load(path, env_config={"coupling": 2, "sequence": [0, 1]})


def test_not_a_library_and_pickles_are_refused(tmp_path):
    other = tmp_path / "other.npz"
    with open(other, "wb") as f:
        np.savez(f, x=np.zeros(3))
    with pytest.raises(ValueError, match="no metadata"):
        OptionLibrary.load(other)
    pickled = tmp_path / "pickled.npz"
    with open(pickled, "wb") as f:
        np.savez(f, **{META_KEY: np.array([{"a": 1}], dtype=object)})
    with pytest.raises(ValueError, match="corrupt"):
        OptionLibrary.load(pickled)  # object arrays need pickle: refused
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(ValueError, match="no metadata"):
        OptionLibrary.load(tmp_path / "empty.npz")


def test_unsavable_options_are_refused(tmp_path):
    lib = OptionLibrary(
        [Option(lambda o: o, name="lambda")],
        observation_space=spaces.Box(0, 1, (2,)),
        action_space=spaces.Box(-1, 1, (2,)),
    )
    with pytest.raises(ValueError, match="cannot be saved: a library names scripted code by its module path"):
        lib.save(tmp_path / "x.npz")
    with pytest.raises(ValueError, match="unique"):
        OptionLibrary(
            [Option(make_policy(), name="a"), Option(make_policy(), name="a")],
            observation_space=spaces.Box(0, 1, (6,)),
            action_space=spaces.Box(-1, 1, (2,)),
        )
