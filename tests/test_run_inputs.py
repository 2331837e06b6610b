"""A run is bound to its inputs (the library's sha256 in config.yml and every checkpoint), a run
killed before its first checkpoint resumes afresh, sweeps resume from any directory, corrupt
files are named, and an option's out-of-range action names the option."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium import spaces

from options_rl.common_io import file_digest
from options_rl.envs.multi_rover import RoverConfig
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.options import Option, OptionLibrary
from options_rl.zoo import enjoy, train
from options_rl.zoo.runs.digests import DIGESTS_KEY
from tests.helpers import TINY, same_models
from tests.test_wrappers import random_skill
from tests.tiny_parallel_envs import line_options, line_world


def other_library(path: Path) -> Path:
    """A valid rover library with the same option names and spaces, other weights."""
    cfg = RoverConfig()
    return OptionLibrary(
        [random_skill(k, seed=7) for k in range(4)],
        observation_space=spaces.Box(0, 1, (cfg.obs_dim,), np.float32),
        action_space=spaces.Box(-1, 1, (2,), np.float32),
        env_config=cfg.to_dict(),
    ).save(path)


@pytest.fixture(scope="module")
def stopped_run(library, tmp_path_factory) -> tuple[Path, Path]:
    """(a run stopped with a checkpoint at 50 of 100 episodes, the copy of the library it trained on)."""
    folder = tmp_path_factory.mktemp("inputs")
    skills = Path(shutil.copy(library, folder / "skills.npz"))
    [run] = train.main(["selector", "--skills", str(skills), "-f", str(folder / "logs"), "--stop-at", "50", *TINY])
    return run, skills


def test_config_and_checkpoint_record_the_librarys_digest(stopped_run):
    from options_rl.learners.files.persistence import read_checkpoint_metadata

    run, skills = stopped_run
    expected = {str(skills.resolve()): file_digest(skills)}
    assert yaml.safe_load((run / "config.yml").read_text())[DIGESTS_KEY] == expected
    assert read_checkpoint_metadata(run)[DIGESTS_KEY] == expected


def test_a_swapped_library_is_refused_on_resume_and_enjoy_naming_both_digests(stopped_run, tmp_path):
    run, skills = stopped_run
    before = file_digest(skills)
    saved = Path(shutil.copy(skills, tmp_path / "saved.npz"))
    other_library(skills)  # same names and spaces, other behaviour
    after = file_digest(skills)
    try:
        with pytest.raises(ValueError, match=rf"{skills.resolve()} has changed .*sha256 {after} now, {before} then"):
            train.main(["selector", "--resume", str(run), "--no-progress"])
        with pytest.raises(ValueError, match=rf"has changed since {run / 'config.yml'} was written"):
            enjoy.enjoy(run, n_episodes=1, rrd=tmp_path / "out.rrd", out_dir=tmp_path)
    finally:
        shutil.copy(saved, skills)
    train.main(["selector", "--resume", str(run), "--no-progress"])  # the library it trained on: resumes
    assert (run / "model.zip").exists()


def test_a_run_killed_before_its_first_checkpoint_resumes_afresh(library, tmp_path, capsys):
    from options_rl.zoo.training.selector_jobs import selector_job
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

    [straight] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path / "a"), *TINY])
    # what a kill during the first evaluation leaves: config.yml, command.txt, a started progress.csv
    hp = SelectorRunHyperparams.from_dict(yaml.safe_load((straight / "config.yml").read_text())["hyperparams"])
    cut = tmp_path / "b" / "run"
    cut.mkdir(parents=True)
    selector_job(cut, str(library), hp, 0)
    (cut / "progress.csv").write_text("episode,train/reward_mean\n25,0.1\n")
    train.main(["selector", "--resume", str(cut), "--no-progress"])
    assert "no checkpoint was written before the run stopped; starting it afresh" in capsys.readouterr().out
    same_models(straight, cut)
    assert (straight / "progress.csv").read_text() == (cut / "progress.csv").read_text()


def test_a_sweep_resumes_from_another_directory(library, tmp_path, monkeypatch):
    from options_rl.zoo.sweeps.sweep_files import read_sweep

    monkeypatch.chdir(tmp_path)
    runs = train.main(["selector", "--skills", str(library), "-f", "logs", "--seeds", "0,1", "--workers", "2", *TINY])
    sweep = Path("logs/sweeps/selector_MultiRover-v0_1")
    stored = json.loads((sweep / "sweep.json").read_text())
    expected = ["../../selector/MultiRover-v0_1", "../../selector/MultiRover-v0_2"]
    assert [j["kwargs"]["run_dir"] for j in stored["jobs"]] == expected  # relative to the sweep folder
    shutil.move(tmp_path / "logs", tmp_path / "moved")  # the whole log folder moves ...
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # ... and the sweep resumes from another directory
    jobs, _ = read_sweep(tmp_path / "moved" / "sweeps" / sweep.name)
    assert [j.kwargs["run_dir"] for j in jobs] == [str(tmp_path / "moved" / "selector" / r.name) for r in runs]
    train.main(["selector", "--resume", str(tmp_path / "moved" / "sweeps" / sweep.name), "--no-progress"])


@pytest.mark.parametrize("name", ["test.npz", "summary.json", "progress.csv"])
def test_a_corrupt_run_file_is_named_in_one_line_by_the_report(library, tmp_path, name, capsys):
    from options_rl.zoo import report

    [run] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    path = run / name
    if name == "test.npz":
        path.write_bytes(path.read_bytes()[:100])  # truncated
        assert not zipfile.is_zipfile(path)
    elif name == "summary.json":
        path.write_text('{"seconds": ')
    else:
        path.write_text("episode,train/reward_mean\n25,0.1\nx,y\n")
    with pytest.raises(SystemExit) as ended:
        report.run_cli("options-rl report", report.main, [str(tmp_path), "--out", str(tmp_path / "report")])
    assert ended.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0], err


def seven(obs: np.ndarray) -> np.ndarray:
    return np.full(np.shape(obs)[:-1], 7, dtype=np.int64)


seven.batched = True  # type: ignore[attr-defined]


def test_an_out_of_range_action_names_the_option_the_agent_and_the_value():
    options = [*line_options()[:2], Option(seven, name="seven", max_steps=2)]
    config = SelectorConfig(
        n_parallel_episodes=2, learning_starts=2, batch_size=2, exploration_initial_eps=1.0, exploration_final_eps=1.0
    )
    model = OptionSelectors(line_world, options, config, seed=0)
    with pytest.raises(ValueError, match=r"option 'seven' returned the action 7 for agent \d of env copy \d, outside"):
        model.learn(8)
