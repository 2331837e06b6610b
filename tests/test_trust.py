"""Files name no code the user did not trust: option libraries, sweep files and run configs
that point at other modules are refused before anything is imported or run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from options_rl.common_io import META_KEY, save_npz_with_meta
from options_rl.options import OptionLibrary, UntrustedCodeError
from options_rl.zoo.runs.trust import TRUST_VARIABLE
from tests.tiny_parallel_envs import line_options

OBS = spaces.Box(0.0, 1.0, (2,), np.float32)


@pytest.fixture(autouse=True)
def nothing_trusted_beyond_the_defaults(monkeypatch):
    monkeypatch.delenv(TRUST_VARIABLE, raising=False)


def crafted_library(tmp_path: Path, policy: dict, name: str = "crafted.npz") -> Path:
    """A scripted library whose first policy spec is replaced by `policy` (checksums recomputed,
    as whoever writes a hostile file would)."""
    path = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(
        tmp_path / "lib.npz"
    )
    with np.load(path) as npz:
        contents = {k: npz[k] for k in npz.files}
    meta = json.loads(str(contents.pop(META_KEY)))
    meta.pop("digests")
    meta.pop("meta_digest")
    meta["options"][0]["policy"] = policy
    return save_npz_with_meta(tmp_path / name, meta, contents)


@pytest.mark.parametrize(
    "policy",
    [
        {"type": "scripted", "path": "subprocess:Popen", "kwargs": {"args": ["touch", "{marker}"]}},
        {"type": "scripted", "path": "os:system", "kwargs": {}},
        {"type": "scripted", "path": "builtins:eval"},
        # a trusted module's attribute that is another module, and a dunder escape
        {"type": "scripted", "path": "options_rl.options.trust:importlib.import_module"},
        {"type": "scripted", "path": "options_rl.options.trust:is_trusted.__globals__"},
    ],
)
def test_a_library_naming_untrusted_code_is_refused_before_it_runs(tmp_path, policy):
    marker = tmp_path / "marker"
    spec = json.loads(json.dumps(policy).replace("{marker}", str(marker)))
    path = crafted_library(tmp_path, spec)
    with pytest.raises(UntrustedCodeError, match=r"crafted.npz: option 'right' policy"):
        OptionLibrary.load(path, trusted_modules=["tests"])
    assert not marker.exists()


def test_the_refusal_says_how_to_trust_and_trusting_loads(tmp_path):
    path = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(
        tmp_path / "lib.npz"
    )
    with pytest.raises(UntrustedCodeError, match=r"module 'tests.tiny_parallel_envs'.*trusted_modules=\['tests"):
        OptionLibrary.load(path)
    loaded = OptionLibrary.load(path, trusted_modules=["tests.tiny_parallel_envs"])
    assert loaded.names == [o.name for o in line_options()]
    OptionLibrary.load(path, trusted_modules=["tests"])  # a package trusts its submodules
    with pytest.raises(UntrustedCodeError):
        OptionLibrary.load(path, trusted_modules=["tests.tiny"])  # a prefix of a name is not its package
    with pytest.raises(ValueError, match="not a module name"):
        OptionLibrary.load(path, trusted_modules=["tests; rm"])


def test_a_re_exported_callable_is_judged_by_where_it_is_defined(tmp_path):
    # options_rl.options.trust imports importlib; a name bound in a trusted module but defined
    # elsewhere (here a class from the typing module) is refused.
    path = crafted_library(tmp_path, {"type": "scripted", "path": "options_rl.options.trust:Any"})
    with pytest.raises(UntrustedCodeError, match="defined in module"):
        OptionLibrary.load(path, trusted_modules=["tests"])


@settings(max_examples=40, deadline=None)
@given(
    module=st.from_regex(r"[a-z_]{1,8}(\.[a-z_]{1,8}){0,2}", fullmatch=True),
    name=st.from_regex(r"[A-Za-z_]{1,8}", fullmatch=True),
)
def test_any_other_module_a_library_names_is_refused_without_importing_it(tmp_path_factory, module, name):
    import sys

    tmp_path = tmp_path_factory.mktemp("lib")
    path = crafted_library(tmp_path, {"type": "scripted", "path": f"{module}:{name}"})
    imported_before = module in sys.modules
    with pytest.raises(UntrustedCodeError, match="not trusted"):
        OptionLibrary.load(path, trusted_modules=["tests"])
    assert (module in sys.modules) == imported_before


def test_a_sweep_file_naming_another_target_is_refused_before_it_runs(tmp_path):
    from options_rl.zoo.sweeps.jobs import Job
    from options_rl.zoo.sweeps.sweep_files import read_sweep

    marker = tmp_path / "marker"
    folder = tmp_path / "sweep"
    folder.mkdir()
    jobs = [{"target": "subprocess:run", "kwargs": {"args": ["touch", str(marker)]}, "label": "x"}]
    (folder / "sweep.json").write_text(json.dumps({"jobs": jobs, "meta": {}}))
    with pytest.raises(ValueError, match="'subprocess:run' is not one of the zoo's jobs"):
        read_sweep(folder)
    with pytest.raises(ValueError, match="not one of the zoo's jobs"):
        Job("os:system", {"command": "true"})
    assert not marker.exists()


def test_a_run_config_naming_an_untrusted_env_factory_is_refused(tmp_path, library):
    from options_rl.zoo.runs.loading import load_run

    marker = tmp_path / "marker"
    run = tmp_path / "run"
    run.mkdir()
    config = {"hyperparams": {}, "skills": str(library), "seed": 0, "env_id": "subprocess:run"}
    (run / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match=r"'subprocess:run' names code in module 'subprocess'.*--trust-module"):
        load_run(run)
    assert not marker.exists()


@pytest.mark.parametrize("name", ["../../x.zip", "/etc/passwd", "sub/model.zip", ".."])
def test_a_checkpoint_pointer_naming_a_file_outside_its_folder_is_refused(tmp_path, name):
    from options_rl.learners.files.persistence import CHECKPOINT_POINTER, load_checkpoint_unit, save_checkpoint_unit

    folder = tmp_path / "run"
    folder.mkdir()
    pointer = save_checkpoint_unit(folder, 10, {"episodes_done": 10}, {}, {"x": np.zeros(3)})
    pointer["model"] = name
    pointer["sha256"][name] = pointer["sha256"].pop(next(k for k in pointer["sha256"] if k.endswith(".zip")))
    (folder / CHECKPOINT_POINTER).write_text(json.dumps(pointer))
    with pytest.raises(ValueError, match="not a plain file name inside the run folder"):
        load_checkpoint_unit(folder)
    pointer["sha256"].pop(name)
    (folder / CHECKPOINT_POINTER).write_text(json.dumps(pointer))
    with pytest.raises(ValueError, match="has no sha256"):
        load_checkpoint_unit(folder)
