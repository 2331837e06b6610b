"""The wheel as a user installs it: one import root (options_rl), the zoo's data inside it, the
console script, and the README's example run from a project that has its own `envs/` package."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from tests.test_readme_example import readme_example

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(REPO)],
        check=True,
        capture_output=True,
    )
    (found,) = out.glob("options_rl-*.whl")
    return found


@pytest.fixture(scope="module")
def fresh_venv(wheel, tmp_path_factory) -> Path:
    """A new venv with only the wheel installed; its dependencies come from this interpreter's
    site-packages as a plain path entry (its .pth files, among them this checkout's editable
    install, are not run)."""
    venv = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    (Path(site) / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv


def test_the_wheel_installs_one_import_root_with_the_zoo_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"options_rl"}, top
    assert "options_rl/zoo/hyperparams/selector_coordinated.yml" in names
    assert "options_rl/envs/multi_rover/__init__.py" in names
    metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
    requires = [
        line for line in zipfile.ZipFile(wheel).read(metadata).decode().splitlines() if line.startswith("Requires-Dist")
    ]
    core = [r for r in requires if "extra ==" not in r]
    assert not any("optuna" in r or "rliable" in r or "ray" in r for r in core), core
    assert any("optuna" in r and 'extra == "zoo"' in r for r in requires), requires
    entry_points = zipfile.ZipFile(wheel).read(metadata.replace("METADATA", "entry_points.txt")).decode()
    assert "options-rl = options_rl.zoo.console:main" in entry_points


def test_the_readme_example_and_the_console_script_run_beside_a_users_own_envs_package(fresh_venv, tmp_path):
    project = tmp_path / "user_project"
    (project / "envs").mkdir(parents=True)
    (project / "envs" / "__init__.py").write_text("MINE = True\n")
    (project / "example.py").write_text(
        "import options_rl, envs\n"
        "assert envs.MINE and 'site-packages' in options_rl.__file__, options_rl.__file__\n"
        "from options_rl.zoo.domains.registry import EnvSpec\n"
        "EnvSpec('MultiRover-v0').make_parallel()\n"
        "from options_rl.zoo.runs.hyperparams import load_hyperparams\n"
        "from options_rl.zoo.studies.optuna_search import load_search_space\n"
        "from options_rl.zoo.task_suite import load_tasks\n"
        "assert load_hyperparams('selector_coordinated', 'MultiRover-v0')['selector']\n"
        "assert 'default' in load_tasks() and load_search_space('selector_coordinated')\n"
        + readme_example()
        + "print('episodes', model.episodes_done)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run(
        [str(fresh_venv / "bin" / "python"), "example.py"], cwd=project, env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "episodes 320" in run.stdout
    help_run = subprocess.run(
        [str(fresh_venv / "bin" / "options-rl"), "train", "selector", "--help"],
        cwd=project,
        env=env,
        capture_output=True,
        text=True,
    )
    assert help_run.returncode == 0, help_run.stderr
    assert "usage: options-rl train selector" in help_run.stdout
    listing = subprocess.run(
        [str(fresh_venv / "bin" / "options-rl")], cwd=project, env=env, capture_output=True, text=True
    )
    assert listing.returncode == 2 and "commands:" in listing.stdout and "  train " in listing.stdout
    unknown = subprocess.run(
        [str(fresh_venv / "bin" / "options-rl"), "tarin"], cwd=project, env=env, capture_output=True, text=True
    )
    assert unknown.returncode == 2 and unknown.stderr.strip().startswith("options-rl: error: unknown command 'tarin'")


def test_names_that_files_wrote_before_the_move_still_load():
    from options_rl.envs.multi_rover.skills import swept_observation
    from options_rl.registry import SCRIPTED, register_path
    from options_rl.registry import resolve as resolve_registered
    from options_rl.zoo.sweeps.jobs import Job, resolve
    from options_rl.zoo.training.ccea_training import ccea_job

    register_path(SCRIPTED, "options_rl.envs.multi_rover.skills:swept_observation")  # registered for the test
    named = resolve_registered(SCRIPTED, "envs.multi_rover.skills:swept_observation", "a library's predicate")
    assert named is swept_observation
    assert (
        Job("zoo.selector_jobs:train_selector_job").target == "options_rl.zoo.training.selector_jobs:train_selector_job"
    )
    assert resolve("zoo.ccea_training:ccea_job") is ccea_job
    with pytest.raises(ValueError, match="'zoo.train:main' is not one of the zoo's jobs"):
        Job("zoo.train:main")


def test_the_checkout_folders_refuse_a_second_copy_of_every_module():
    # zoo/ and envs/ are options_rl.zoo and options_rl.envs through symlinks: imported as top-level
    # packages they would load each module twice (two RunInterrupted classes, two rover cores)
    project = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, "-m", "zoo.train", "--help"], cwd=project, capture_output=True, text=True)
    assert run.returncode != 0 and run.stderr.count("\n") == 1, run.stderr
    assert "run `python -m options_rl.zoo.COMMAND`" in run.stderr
    imported = subprocess.run([sys.executable, "-c", "import envs"], cwd=project, capture_output=True, text=True)
    assert "ImportError: the domains are the package options_rl.envs" in imported.stderr
    import options_rl.zoo.runs.exits as exits

    assert "zoo" not in sys.modules and exits.RunInterrupted.__module__ == "options_rl.zoo.runs.exits"
