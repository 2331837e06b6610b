"""Files name only registered code: option libraries, sweep files and run configs that name
anything else are refused before it is imported, built or called (options_rl.registry)."""

from __future__ import annotations

import importlib
import inspect
import json
import os
import pkgutil
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium import spaces

import options_rl
from options_rl.common_io import META_KEY, save_npz_with_meta
from options_rl.options import OptionLibrary, UntrustedCodeError
from options_rl.registry import ENV_FACTORY, JOB, SCRIPTED, is_registered, register_scripted, registered_paths
from options_rl.zoo.runs.trust import ENV_FACTORY_VARIABLE, TRUST_VARIABLE
from tests.helpers import child_processes
from tests.tiny_parallel_envs import line_options

OBS = spaces.Box(0.0, 1.0, (2,), np.float32)


@pytest.fixture(autouse=True)
def nothing_trusted_beyond_the_defaults(monkeypatch):
    monkeypatch.delenv(TRUST_VARIABLE, raising=False)
    monkeypatch.delenv(ENV_FACTORY_VARIABLE, raising=False)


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


def hostile_kwargs(victim: Path) -> dict:
    """Keyword arguments that would make a file writer, a logger or a process launcher act on
    `victim`, were the code they go to ever built or called."""
    return {
        "path": str(victim),
        "text": "import os",
        "filename": str(victim),
        "rrd_path": str(victim),
        "spawn": True,
        "args": ["touch", str(victim)],
    }


def children() -> int:
    """How many processes this one has started that are still alive."""
    return len(child_processes(os.getpid()))


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")}


@pytest.mark.parametrize(
    "policy",
    [
        {"type": "scripted", "path": "subprocess:Popen", "kwargs": {"args": ["touch", "{marker}"]}},
        {"type": "scripted", "path": "os:system", "kwargs": {}},
        {"type": "scripted", "path": "builtins:eval"},
        # library attributes that are not registered: another module, a dunder escape, a file writer
        {"type": "scripted", "path": "options_rl.registry:importlib.import_module"},
        {"type": "scripted", "path": "options_rl.registry:resolve.__globals__"},
        {"type": "scripted", "path": "options_rl.common_io:atomic_write_text"},
    ],
)
def test_a_library_naming_unregistered_code_is_refused_before_it_runs(tmp_path, policy):
    marker = tmp_path / "marker"
    spec = json.loads(json.dumps(policy).replace("{marker}", str(marker)))
    path = crafted_library(tmp_path, spec)
    with pytest.raises((UntrustedCodeError, ValueError), match=r"crafted.npz: option 'right' policy"):
        OptionLibrary.load(path, trusted_modules=["tests"])
    assert not marker.exists()


@pytest.mark.parametrize(
    ("path", "victim_kwarg"),
    [
        ("options_rl.zoo.runs.csv_log:AppendingCSVOutputFormat", "filename"),
        ("options_rl.explain.rerun_log:RerunRolloutLogger", "rrd_path"),
    ],
)
def test_a_library_class_is_checked_before_it_is_built(tmp_path, path, victim_kwarg):
    # Classes of the library that write files when built: a library naming them with a victim
    # file as kwargs leaves the victim as it was (round 3 truncated or overwrote it).
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    crafted = crafted_library(tmp_path, {"type": "scripted", "path": path, "kwargs": {victim_kwarg: str(victim)}})
    with pytest.raises(UntrustedCodeError, match="is not a registered scripted option part"):
        OptionLibrary.load(crafted)
    assert victim.read_text() == "precious"


def test_registered_code_loads_and_unregistered_code_cannot_be_saved(tmp_path):
    path = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(
        tmp_path / "lib.npz"
    )
    assert OptionLibrary.load(path).names == [o.name for o in line_options()]  # registered in this process
    with pytest.raises(ValueError, match="not a module name"):
        OptionLibrary.load(path, trusted_modules=["tests; rm"])

    from options_rl.options import Option

    library = OptionLibrary(
        [Option(unregistered_policy, name="x")], observation_space=OBS, action_space=spaces.Discrete(3)
    )
    with pytest.raises(
        ValueError, match=r"'tests.test_trust:unregistered_policy' is not registered.*register_scripted"
    ):
        library.save(tmp_path / "x.npz")
    assert not is_registered(SCRIPTED, unregistered_policy)


def unregistered_policy(obs: np.ndarray) -> np.ndarray:
    return np.zeros(np.shape(obs)[:-1], np.int64)


def test_a_trusted_module_is_imported_to_find_what_it_registers(tmp_path, monkeypatch):
    # A user's module, not imported yet: refused (and not imported) until the caller trusts it;
    # trusted, it is imported and its decorated policy loads; its other functions stay refused.
    package = tmp_path / "user_skills_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "skills.py").write_text(
        "import numpy as np\n"
        "from options_rl.registry import register_scripted\n\n"
        "@register_scripted\n"
        "def go(obs):\n    return np.zeros(np.shape(obs)[:-1], np.int64)\n\n"
        "def not_registered(obs):\n    return go(obs)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    crafted = crafted_library(tmp_path, {"type": "scripted", "path": "user_skills_pkg.skills:go"})
    with pytest.raises(UntrustedCodeError, match="'user_skills_pkg.skills' is not trusted.*trusted_modules="):
        OptionLibrary.load(crafted)
    assert "user_skills_pkg.skills" not in sys.modules
    assert OptionLibrary.load(crafted, trusted_modules=["user_skills_pkg"])[0].name == "right"
    other = crafted_library(tmp_path, {"type": "scripted", "path": "user_skills_pkg.skills:not_registered"}, "o.npz")
    with pytest.raises(UntrustedCodeError, match="nobody registered it"):
        OptionLibrary.load(other, trusted_modules=["user_skills_pkg"])
    monkeypatch.delitem(sys.modules, "user_skills_pkg.skills")
    monkeypatch.delitem(sys.modules, "user_skills_pkg")


def test_registering_needs_a_name_a_file_can_hold():
    with pytest.raises(ValueError, match="only module-level functions and classes"):
        register_scripted(lambda obs: obs)
    with pytest.raises(ValueError, match="only callables"):
        from options_rl.registry import register

        register(SCRIPTED, 3)  # type: ignore[arg-type]


def test_sb3_classes_come_from_sb3s_registries(tmp_path):
    # An attribute path inside SB3 that reaches another package's class (multiprocessing.Process
    # through subproc_vec_env's `mp`) is refused: the class must be one an SB3 algorithm lists.
    marker = tmp_path / "marker"
    spec = {
        "type": "sb3",
        "policy_class": "stable_baselines3.common.vec_env.subproc_vec_env:mp.Process",
        "observation_space": {"type": "Box", "shape": [2], "dtype": "float32", "low": [0, 0], "high": [1, 1]},
        "action_space": {"type": "Discrete", "n": 3, "start": 0},
        "policy_kwargs": {"target": None, "args": ["touch", str(marker)]},
        "parameters": [],
    }
    with pytest.raises(UntrustedCodeError, match="is not one that SB3's registries list"):
        OptionLibrary.load(crafted_library(tmp_path, spec))
    spec["policy_class"] = "stable_baselines3.dqn.policies:DQNPolicy"
    spec["policy_kwargs"] = {"activation_fn": {"__class__": "subprocess:Popen"}}
    with pytest.raises(UntrustedCodeError, match=r"policy_kwargs\['activation_fn'\]: class 'subprocess:Popen'"):
        OptionLibrary.load(crafted_library(tmp_path, spec, "kw.npz"))
    assert not marker.exists()


def run_folder(tmp_path: Path, library: Path, env_id: str, env_kwargs: dict) -> Path:
    run = tmp_path / "run"
    run.mkdir(exist_ok=True)
    config = {"hyperparams": {"env_kwargs": env_kwargs}, "skills": str(library), "seed": 0, "env_id": env_id}
    (run / "config.yml").write_text(yaml.safe_dump(config))
    return run


def test_a_run_config_naming_a_library_function_as_its_env_writes_nothing(tmp_path, library):
    # Round 3: env_id options_rl.common_io:atomic_write_text with {path, text} wrote a .pth file
    # through `options-rl enjoy --run FOLDER`.
    from options_rl.zoo.enjoy import main as enjoy_main
    from options_rl.zoo.runs.loading import load_run

    victim = tmp_path / "x.pth"
    run = run_folder(tmp_path, library, "options_rl.common_io:atomic_write_text", hostile_kwargs(victim))
    with pytest.raises(UntrustedCodeError, match="'options_rl.common_io:atomic_write_text' is not a registered env"):
        load_run(run)
    with pytest.raises(UntrustedCodeError):
        enjoy_main(["--run", str(run), "--rrd", str(tmp_path / "out.rrd")])
    assert not victim.exists()
    run = run_folder(tmp_path, library, "subprocess:run", {"args": ["touch", str(victim)]})
    with pytest.raises(UntrustedCodeError, match="'subprocess:run' is not a registered env factory.*--trust-module"):
        load_run(run)
    assert not victim.exists()


def write_sweep_file(folder: Path, jobs: list[dict]) -> None:
    folder.mkdir(exist_ok=True)
    (folder / "sweep.json").write_text(json.dumps({"jobs": jobs, "meta": {}}))


def test_a_sweep_file_naming_another_target_or_env_is_refused_before_it_runs(tmp_path):
    from options_rl.zoo.sweeps.jobs import Job
    from options_rl.zoo.sweeps.sweep_files import read_sweep

    marker = tmp_path / "marker"
    folder = tmp_path / "sweep"
    write_sweep_file(folder, [{"target": "subprocess:run", "kwargs": {"args": ["touch", str(marker)]}, "label": "x"}])
    with pytest.raises(ValueError, match="'subprocess:run' is not one of the zoo's jobs"):
        read_sweep(folder)
    with pytest.raises(ValueError, match="not one of the zoo's jobs"):
        Job("os:system", {"command": "true"})
    # an allowed target whose env is a library function that writes files (round 3's H1 via a sweep)
    target = "options_rl.zoo.training.selector_jobs:train_selector_job"
    kwargs = {"run_dir": "r", "env_id": "options_rl.common_io:atomic_write_text", "hyperparams": {}}
    write_sweep_file(folder, [{"target": target, "kwargs": kwargs, "label": "x"}])
    with pytest.raises(UntrustedCodeError, match=r"sweep.json: job 0: env 'options_rl.common_io:atomic_write_text'"):
        read_sweep(folder)
    assert not marker.exists()


def unregistered_attributes() -> list[str]:
    """'module:attr' of every function and class defined in every importable options_rl module
    that is registered for no kind (the code a hostile file would most like to name)."""
    defined = set()
    for info in pkgutil.walk_packages(options_rl.__path__, "options_rl."):
        try:
            module = importlib.import_module(info.name)
        except Exception:  # an extra's module whose package is not installed
            continue
        for name, obj in vars(module).items():
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", None) == info.name:
                defined.add(f"{info.name}:{name}")
    registered = {p for kind in (SCRIPTED, ENV_FACTORY, JOB) for p in registered_paths(kind)}  # every module imported
    return sorted(defined - registered)


def other_modules() -> list[str]:
    """'module:attr' naming code in every other top-level module installed (never imported here)."""
    names = set(sys.stdlib_module_names) | {m.name for m in pkgutil.iter_modules()}
    return sorted(f"{name}:run" for name in names if name.isidentifier() and name not in ("options_rl", "tests"))


def refused_everywhere(tmp_path: Path, library: Path, paths: list[str]) -> None:
    """Each path named as a library's scripted policy (with a kwargs class), as a run config's
    env factory and as a sweep job's env factory and target: every load is refused, and neither
    a file in tmp_path nor a process appears or changes."""
    from options_rl.zoo.runs.loading import load_run
    from options_rl.zoo.sweeps.sweep_files import read_sweep

    victim = tmp_path / "victim"
    victim.write_text("precious")
    kwargs = hostile_kwargs(victim)
    before_modules = set(sys.modules)
    for i, path in enumerate(paths):
        folder = tmp_path / f"case_{i}"
        folder.mkdir()
        crafted = crafted_library(folder, {"type": "scripted", "path": path, "kwargs": kwargs})
        run = run_folder(folder, library, path, kwargs)
        target = "options_rl.zoo.training.selector_jobs:train_selector_job"
        write_sweep_file(folder / "sweep", [{"target": target, "kwargs": {"env_id": path, "hyperparams": {}}}])
        write_sweep_file(folder / "sweep_target", [{"target": path, "kwargs": kwargs}])
        files, processes = snapshot(tmp_path), children()
        with pytest.raises(UntrustedCodeError):
            OptionLibrary.load(crafted)
        with pytest.raises(UntrustedCodeError):
            load_run(run)
        with pytest.raises(UntrustedCodeError):
            read_sweep(folder / "sweep")
        with pytest.raises(ValueError, match="not one of the zoo's jobs"):
            read_sweep(folder / "sweep_target")
        assert snapshot(tmp_path) == files, path
        assert children() == processes, path
        assert victim.read_text() == "precious"
        shutil.rmtree(folder)
    foreign = {p.partition(":")[0] for p in paths if not p.startswith("options_rl")}
    assert not (foreign & (set(sys.modules) - before_modules))  # no other module was imported


def test_unregistered_code_is_refused_by_every_loader_a_sample(tmp_path, library):
    library_paths, other = unregistered_attributes(), other_modules()
    rng = np.random.default_rng(0)
    sample = [library_paths[i] for i in rng.choice(len(library_paths), 40, replace=False)]
    sample += [other[i] for i in rng.choice(len(other), 20, replace=False)]
    refused_everywhere(tmp_path, library, sample)


@pytest.mark.slow
def test_unregistered_code_is_refused_by_every_loader_all(tmp_path, library):
    refused_everywhere(tmp_path, library, unregistered_attributes() + other_modules())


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
