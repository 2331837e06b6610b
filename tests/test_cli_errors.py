"""The zoo's commands end by kind of error: one line for a refused input or an OS error (the
path named, a full disk with how to go on), the traceback for errors in the user's own code and
for bugs, and every traceback with --debug."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest

from options_rl.validation import UserCodeError
from options_rl.zoo.runs.exits import EXIT_OS, EXIT_USAGE, run_cli

REPO = Path(__file__).resolve().parents[1]


def raising(err: BaseException):
    def main(argv):
        raise err

    return main


def test_a_refused_input_is_one_line_and_debug_shows_its_traceback(capsys):
    with pytest.raises(SystemExit) as stop:
        run_cli("prog", raising(ValueError("--seed -1: must be >= 0")), [])
    assert stop.value.code == EXIT_USAGE
    assert capsys.readouterr().err == "prog: error: --seed -1: must be >= 0\n"
    with pytest.raises(ValueError, match="--seed -1"):
        run_cli("prog", raising(ValueError("--seed -1: must be >= 0")), ["--debug"])


def test_an_os_error_on_a_path_the_user_gave_is_one_line_naming_it(capsys, tmp_path, library):
    from options_rl.zoo import train

    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as stop:
        run_cli("prog", train.main, ["selector", "--skills", str(library), "-f", str(tmp_path / "a_file")])
    assert stop.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Errno" not in err and "a_file" in err


def test_an_os_error_is_one_line_naming_the_path_and_a_full_disk_says_how_to_go_on(capsys):
    with pytest.raises(SystemExit) as stop:
        run_cli("prog", raising(PermissionError(errno.EACCES, "Permission denied", "/ro/run")), [])
    assert stop.value.code == EXIT_OS
    assert capsys.readouterr().err == "prog: error: Permission denied (/ro/run)\n"
    with pytest.raises(SystemExit):
        run_cli("prog", raising(OSError(errno.ENOSPC, "No space left on device", "/full/x.npz")), [])
    err = capsys.readouterr().err
    assert "No space left on device (/full/x.npz)" in err and "--resume" in err and err.count("\n") == 1


@pytest.mark.parametrize("err", [TypeError("a bug"), KeyError("a bug"), UserCodeError("in your factory")])
def test_a_bug_or_an_error_in_user_code_keeps_its_traceback(err):
    with pytest.raises(type(err)):
        run_cli("prog", raising(err), [])


def _train(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "options_rl.zoo.train", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def test_a_factory_with_a_bug_shows_its_traceback_and_bad_kwargs_are_one_line(tmp_path):
    import yaml
    from gymnasium import spaces

    from options_rl.options import OptionLibrary
    from tests.test_library_kinds import OBS
    from tests.tiny_parallel_envs import line_options

    lib = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3))
    lib = lib.save(tmp_path / "lib.npz")
    hyperparams = tmp_path / "hp.yml"
    ids = ["tests.tiny_parallel_envs:buggy_line_world", "tests.tiny_parallel_envs:line_world"]
    hyperparams.write_text(yaml.safe_dump({i: {"n_episodes": 20} for i in ids}))
    common = ["--skills", str(lib), "--hyperparams", str(hyperparams), "-f", str(tmp_path / "logs")]
    buggy = _train(["selector", "--env", ids[0], *common])
    assert buggy.returncode == 1 and "Traceback" in buggy.stderr
    assert "no_such_argument" in buggy.stderr and "the factory raised TypeError" in buggy.stderr
    bad = _train(["selector", "--env", ids[1], "--env-kwargs", "width:3", *common])
    assert bad.returncode == EXIT_USAGE and "Traceback" not in bad.stderr
    assert "unexpected keyword argument 'width'" in bad.stderr and bad.stderr.count("\n") == 1


def test_exploration_that_needs_a_horizon_is_refused_before_any_folder_exists(tmp_path):
    import yaml
    from gymnasium import spaces

    from options_rl.options import OptionLibrary
    from options_rl.zoo import train
    from tests.test_library_kinds import OBS
    from tests.tiny_parallel_envs import line_options

    lib = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(tmp_path / "l.npz")
    env = "tests.tiny_parallel_envs:line_world_without_horizon"
    hyperparams = tmp_path / "hp.yml"
    hyperparams.write_text(yaml.safe_dump({env: {"n_episodes": 20, "selector": {"committed_exploration": 0.5}}}))
    args = ["selector", "--env", env, "--skills", str(lib), "--hyperparams", str(hyperparams)]
    with pytest.raises(ValueError, match="need the env's horizon"):
        train.main([*args, "-f", str(tmp_path / "logs"), "--no-progress"])
    assert not (tmp_path / "logs").exists()


def test_an_error_in_a_scripted_option_keeps_its_traceback_and_leaves_no_run_folder(tmp_path):
    import yaml
    from gymnasium import spaces

    from options_rl.options import Option, OptionLibrary
    from options_rl.zoo import train
    from tests.test_library_kinds import OBS
    from tests.tiny_parallel_envs import broken_policy, line_options

    options = [*line_options()[:2], Option(broken_policy, name="broken", max_steps=2)]
    lib = OptionLibrary(options, observation_space=OBS, action_space=spaces.Discrete(3)).save(tmp_path / "l.npz")
    env = "tests.tiny_parallel_envs:line_world"
    hyperparams = tmp_path / "hp.yml"
    hyperparams.write_text(yaml.safe_dump({env: {"n_episodes": 20, "selector": {"exploration_initial_eps": 1.0}}}))
    args = ["selector", "--env", env, "--skills", str(lib), "--hyperparams", str(hyperparams)]
    with pytest.raises(UserCodeError, match="raised RuntimeError: a bug in the user's skill") as caught:
        train.main([*args, "-f", str(tmp_path / "logs"), "--no-progress"])
    assert isinstance(caught.value.__cause__, RuntimeError)  # the skill's own traceback
    assert not (tmp_path / "logs" / "selector").exists()  # neither the run folder nor an empty method folder


def test_a_horizon_the_env_does_not_give_is_taken_from_the_command_line(tmp_path):
    import yaml
    from gymnasium import spaces

    from options_rl.options import OptionLibrary
    from options_rl.zoo import train
    from tests.test_library_kinds import OBS
    from tests.tiny_parallel_envs import line_options

    lib = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3)).save(tmp_path / "l.npz")
    env = "tests.tiny_parallel_envs:line_world_without_horizon"
    hyperparams = tmp_path / "hp.yml"
    selector = {"committed_exploration": 0.5, "n_parallel_episodes": 4, "learning_starts": 4, "batch_size": 8}
    hp = {"n_episodes": 8, "eval_every": 4, "n_eval_episodes": 4, "n_test_episodes": 4, "test_every": 8}
    hyperparams.write_text(yaml.safe_dump({env: {**hp, "selector": selector}}))
    args = ["selector", "--env", env, "--skills", str(lib), "--hyperparams", str(hyperparams), "--horizon", "8"]
    train.main([*args, "-f", str(tmp_path / "logs"), "--no-progress"])
    (run,) = (tmp_path / "logs" / "selector").iterdir()
    assert (run / "model.zip").is_file()
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config.get("horizon", config.get("hyperparams", {}).get("horizon")) == 8, config


def test_train_selector_takes_a_preset_by_name(library, tmp_path):
    import yaml

    from options_rl.zoo import train
    from options_rl.zoo.runs.hyperparams import load_hyperparams
    from tests.helpers import TINY

    [run] = train.main(
        ["selector", "--skills", str(library), "-f", str(tmp_path), "--algo", "selector_coordinated", *TINY]
    )
    config = yaml.safe_load((run / "config.yml").read_text())
    preset = load_hyperparams("selector_coordinated", "MultiRover-v0")  # from the installed package
    assert config["method"] == "selector_coordinated"
    assert config["hyperparams"]["selector"]["mixer"] == preset["selector"]["mixer"] == "qmix"
    with pytest.raises(ValueError, match="give one of them"):
        train.main(["selector", "--skills", str(library), "--algo", "selector", "--hyperparams", "x.yml"])
    with pytest.raises(SystemExit):  # argparse: not a preset
        train.main(["selector", "--skills", str(library), "--algo", "no_such_preset"])
