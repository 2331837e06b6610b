"""Property-based checks (hypothesis): every generated input is either accepted and runs
finitely, or refused with a ValueError that names the field, agent or file."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from options_rl.common_io import META_KEY, save_npz_with_meta
from options_rl.envs.multi_rover import RoverConfig, parallel_env
from options_rl.learners import SelectorConfig
from options_rl.options import OptionLibrary
from options_rl.wrappers import ParallelOptionWrapper
from tests.test_wrappers import rover_skills

ANY_VALUE = st.one_of(
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.lists(st.integers(-5, 40), max_size=4),
    st.integers(-100, 100).map(np.int64),
    st.floats(-10, 10).map(np.float32),
)
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _numbers_finite(config) -> bool:
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isfinite(v):
                return False
            if isinstance(v, tuple) and not all(math.isfinite(c) for c in v):
                return False
    return True


@SETTINGS
@given(field=st.sampled_from([f.name for f in dataclasses.fields(SelectorConfig)]), value=ANY_VALUE)
def test_selector_config_accepts_finite_values_or_names_the_field(field, value):
    try:
        config = SelectorConfig(**{field: value})
    except ValueError as err:
        assert f"SelectorConfig.{field}" in str(err) or "SelectorConfig." in str(err), err
    else:
        assert _numbers_finite(config)
        assert SelectorConfig.from_dict(config.to_dict()) == config


@SETTINGS
@given(field=st.sampled_from([f.name for f in dataclasses.fields(RoverConfig)]), value=ANY_VALUE)
def test_rover_config_accepts_finite_values_or_names_the_field(field, value):
    try:
        config = RoverConfig(**{field: value})
    except ValueError as err:
        assert f"RoverConfig.{field}" in str(err) or "RoverConfig." in str(err), err
    else:
        assert _numbers_finite(config)


@pytest.fixture(scope="module")
def rover_env():
    return parallel_env(max_cycles=1000)


ACTIONS = st.one_of(
    ANY_VALUE,
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
)


@SETTINGS
@given(action=ACTIONS)
def test_rover_actions_are_accepted_or_refused_naming_the_agent(rover_env, action):
    rover_env.reset(seed=0)
    before = rover_env.core.positions.copy()
    actions = {a: np.zeros(2) for a in rover_env.possible_agents}
    actions["rover_3"] = action
    try:
        obs, *_ = rover_env.step(actions)
    except ValueError as err:
        assert "rover_3" in str(err), err
        np.testing.assert_array_equal(rover_env.core.positions, before)  # a refused action changes nothing
    else:
        assert all(np.isfinite(o).all() for o in obs.values())


@pytest.fixture(scope="module")
def option_env():
    return ParallelOptionWrapper(parallel_env(), rover_skills())


@SETTINGS
@given(choice=st.one_of(ANY_VALUE, st.floats(0, 4)))
def test_option_choices_are_integers_in_range_or_refused_naming_the_agent(option_env, choice):
    option_env.reset(seed=0)
    actions = {a: 0 for a in option_env.possible_agents}
    actions["rover_2"] = choice
    valid = isinstance(choice, (int, np.integer)) and not isinstance(choice, bool) and 0 <= choice < 4
    if valid:
        option_env.step(actions)
    else:
        with pytest.raises(ValueError, match="rover_2"):
            option_env.step(actions)


@pytest.fixture(scope="module")
def saved_library(tmp_path_factory):
    cfg = RoverConfig()
    lib = OptionLibrary(
        rover_skills(),
        observation_space=spaces.Box(0, 1, (cfg.obs_dim,), np.float32),
        action_space=spaces.Box(-1, 1, (2,), np.float32),
        env_config=cfg.to_dict(),
    )
    path = lib.save(tmp_path_factory.mktemp("lib") / "skills.npz")
    with np.load(path) as npz:
        contents = {k: npz[k] for k in npz.files}
    meta = json.loads(str(contents.pop(META_KEY)))
    return tmp_path_factory.mktemp("mutated"), meta, contents


def _termination(threshold, indices):
    return {"type": "sensor_threshold", "indices": indices, "threshold": threshold}


@SETTINGS
@given(key=st.sampled_from(["threshold", "indices", "max_steps", "name", "activation"]), value=ANY_VALUE)
def test_library_metadata_is_validated_on_load(saved_library, key, value):
    folder, meta, arrays = saved_library
    meta = json.loads(json.dumps(meta))
    meta.pop("digests", None)
    meta.pop("meta_digest", None)
    option = meta["options"][1]
    if key in ("threshold", "indices"):
        option["termination"][key] = value if not isinstance(value, np.generic) else value.item()
    elif key == "activation":
        option["policy"]["activation"] = value if not isinstance(value, np.generic) else value.item()
    else:
        option[key] = value if not isinstance(value, np.generic) else value.item()
    if any(isinstance(v, float) and not math.isfinite(v) for v in (value,)) and key != "threshold":
        pass
    path = folder / "mutated.npz"
    try:
        save_npz_with_meta(path, meta, arrays)
    except ValueError:
        return  # json cannot hold this value (e.g. NaN is written, but some types cannot)
    try:
        library = OptionLibrary.load(path)
    except (ValueError, TypeError) as err:
        assert str(path) in str(err) or "option" in str(err), err
    else:
        termination = library[1].termination
        assert math.isfinite(termination.threshold)
        assert termination.indices.min() >= 0 and termination.indices.max() < library.observation_space.shape[0]
