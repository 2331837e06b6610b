"""Faults of a run: folders claimed in a race and locked, settings changed under a resume,
damaged logs, real signals, killed sweeps, bad input and a full disk."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from options_rl.learners import OptionSelectors
from options_rl.learners.files import persistence
from options_rl.zoo import train
from options_rl.zoo.runs.folders import RunLock, next_run_dir
from tests.helpers import TINY, same_models, signal_at

REPO = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------- run folders
def test_runs_started_together_get_different_folders(tmp_path):
    claimed: list[Path] = []
    barrier = threading.Barrier(16)

    def claim() -> None:
        barrier.wait()
        claimed.append(next_run_dir(tmp_path, "selector", "MultiRover-v0"))

    threads = [threading.Thread(target=claim) for _ in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len({p.name for p in claimed}) == 16


def test_a_locked_run_folder_refuses_a_second_writer(tmp_path):
    with RunLock(tmp_path):
        with pytest.raises(ValueError, match="in use by pid"):
            RunLock(tmp_path).acquire()
    RunLock(tmp_path).acquire().release()  # free again
    assert not (tmp_path / ".lock").exists()  # and a folder nobody writes keeps no lock file
    held = RunLock(tmp_path).acquire()
    opened_before = os.open(tmp_path / ".lock", os.O_RDWR)  # a writer that opened the file in time...
    held.release()
    late = RunLock(tmp_path).acquire()  # ...and one that comes after the file was removed
    import fcntl

    fcntl.flock(opened_before, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the old inode: no longer the lock
    with pytest.raises(ValueError, match="in use"):
        RunLock(tmp_path).acquire()
    os.close(opened_before)
    late.release()


def test_a_finished_run_keeps_no_lock_and_a_folder_for_a_library_is_named(library, tmp_path):
    [run] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    assert not (run / ".lock").exists()
    with pytest.raises(IsADirectoryError, match="is a directory"):
        train.main(["selector", "--skills", str(library.parent), "-f", str(tmp_path), *TINY])


def test_resume_refuses_changed_settings_and_a_shorter_budget(library, tmp_path):
    [run] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    with pytest.raises(ValueError, match=r"selector.learning_rate: 0.001 -> 0.01"):
        train.main(["selector", "--resume", str(run), "--set", "selector.learning_rate=0.01", "--no-progress"])
    with pytest.raises(ValueError, match="shorter"):
        train.main(["selector", "--resume", str(run), "--n-episodes", "50", "--no-progress"])
    config = run / "config.yml"
    config.write_text(config.read_text().replace("decision_mode: fixed", "decision_mode: termination"))
    with pytest.raises(ValueError, match="decision_mode: 'fixed' -> 'termination'"):
        train.main(["selector", "--resume", str(run), "--no-progress"])


def test_a_longer_budget_on_resume_is_applied_and_recorded(library, tmp_path):
    import yaml

    [run] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    train.main(["selector", "--resume", str(run), "--n-episodes", "150", "--no-progress"])
    saved = yaml.safe_load((run / "config.yml").read_text())
    assert saved["hyperparams"]["n_episodes"] == 150 and saved["overrides"][0]["n_episodes"] == 150
    assert OptionSelectors.read_model(run / "model.zip")[0]["episodes_done"] == 150


def test_a_corrupt_last_line_of_progress_csv_survives_resume(library, tmp_path, monkeypatch):
    import signal

    from options_rl.zoo.runs.exits import RunInterrupted

    [straight] = train.main(["selector", "--skills", str(library), "-f", str(tmp_path / "a"), *TINY])
    signal_at(monkeypatch, 50, signal.SIGTERM)
    with pytest.raises(RunInterrupted) as stopped:
        train.main(["selector", "--skills", str(library), "-f", str(tmp_path / "b"), *TINY])
    assert stopped.value.exit_code == 143
    monkeypatch.undo()
    cut = tmp_path / "b" / "selector" / "MultiRover-v0_1"
    with open(cut / "progress.csv", "a") as f:
        f.write("0.25,0.1")  # a partial line, as a full disk leaves it
    with pytest.warns(UserWarning, match="unreadable"):
        train.main(["selector", "--resume", str(cut), "--no-progress"])
    assert (straight / "progress.csv").read_text() == (cut / "progress.csv").read_text()


# ---------------------------------------------------------------------- real signals
def _start_run(library: Path, log: Path, extra: list[str]) -> subprocess.Popen:
    args = [
        sys.executable,
        "-m",
        "options_rl.zoo.train",
        "selector",
        "--skills",
        str(library),
        "-f",
        str(log),
        "--n-episodes",
        "400",
        *TINY[2:],
        *extra,
    ]
    return subprocess.Popen(
        args,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )


def _resume_in_a_new_process(folder: Path) -> None:
    """`options_rl.zoo.train selector --resume FOLDER` (a run or a sweep) as a user would run it; it must succeed."""
    resumed = subprocess.run(
        [sys.executable, "-m", "options_rl.zoo.train", "selector", "--resume", str(folder), "--no-progress"],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert resumed.returncode == 0, resumed.stderr


def _wait_for_checkpoint(run: Path, proc: subprocess.Popen) -> None:
    """Wait for the run's first checkpoint as long as the process runs (no wall-clock limit)."""
    while not (run / "checkpoint.json").exists():
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)


@pytest.mark.parametrize("signum, code", [pytest.param(15, 143, marks=pytest.mark.slow), (9, -9)])
def test_a_real_signal_mid_run_then_resume_ends_where_an_uninterrupted_run_ends(library, tmp_path, signum, code):
    reference = _start_run(library, tmp_path / "a", [])
    assert reference.wait(timeout=300) == 0, reference.communicate()
    proc = _start_run(library, tmp_path / "b", [])
    cut = tmp_path / "b" / "selector" / "MultiRover-v0_1"
    _wait_for_checkpoint(cut, proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code
    if signum == 15:
        assert "SIGTERM" in err and "--resume" in err and "Traceback" not in err
    _resume_in_a_new_process(cut)
    straight = tmp_path / "a" / "selector" / "MultiRover-v0_1"
    same_models(straight, cut)
    assert (straight / "progress.csv").read_text() == (cut / "progress.csv").read_text()


def test_a_bad_input_on_the_command_line_prints_one_line(library, tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "options_rl.zoo.train",
            "selector",
            "--skills",
            str(library),
            "-f",
            str(tmp_path),
            "--set",
            "selector.learning_rate=abc",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "options-rl train: error: SelectorConfig.learning_rate='abc': must be a number in (0.0, 1.0], not str"
    ]
    assert not (tmp_path / "selector").exists() or not any((tmp_path / "selector").iterdir())  # no orphan folder


def test_a_real_sigint_during_the_first_evaluation_is_not_lost(library, tmp_path, monkeypatch):
    """The handlers are in place before the run's first evaluation and test, so a stop sent while
    they run (a sweep forwarding Ctrl-C at start-up) still ends in a checkpoint and exit 130."""
    import signal

    from options_rl.zoo.runs.exits import RunInterrupted
    from options_rl.zoo.training.selector_training import SelectorRun

    evaluate_now = SelectorRun.evaluate_now

    def evaluate_with_a_real_signal(self):
        if self.model.episodes_done == 0:
            os.kill(os.getpid(), signal.SIGINT)
        return evaluate_now(self)

    monkeypatch.setattr(SelectorRun, "evaluate_now", evaluate_with_a_real_signal)
    with pytest.raises(RunInterrupted) as stopped:
        train.main(["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    assert stopped.value.exit_code == 130
    run = tmp_path / "selector" / "MultiRover-v0_1"
    assert (run / "checkpoint.json").exists() and not (run / "model.zip").exists()


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_a_sweeps_workers_exit_when_its_parent_is_killed(library, tmp_path):
    proc = _start_run(library, tmp_path, ["--seeds", "0-1", "--workers", "2"])
    deadline = time.time() + 120
    workers: list[int] = []
    while len(workers) < 2:  # the pool's workers (the resource tracker is a child too)
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        workers = [c for c in _children(proc.pid) if "spawn_main" in (Path("/proc") / str(c) / "cmdline").read_text()]
        time.sleep(0.05)
    proc.kill()
    proc.communicate(timeout=60)
    deadline = time.time() + 20
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


def test_a_cut_or_missing_progress_csv_is_resumed_with_a_warning_naming_the_episodes_lost(tmp_path):
    from options_rl.zoo.runs.csv_log import AppendingCSVOutputFormat, kept_rows

    path = tmp_path / "progress.csv"
    lines = ["episode,reward"] + [f"{e},0.5" for e in range(25, 501, 25)]
    path.write_text("\n".join(lines[:5] + lines[9:13]) + "\n12")  # rows 125-200 and after 300 gone, a cut row
    with pytest.warns(UserWarning) as caught:
        header, rows = kept_rows(path, 500)
    said = " | ".join(str(w.message) for w in caught)
    assert "line 10 is unreadable" in said
    assert "episodes 100-225 are missing" in said and "episodes 300-500 are missing" in said
    assert [r[0] for r in rows] == ["25", "50", "75", "100", "225", "250", "275", "300"]
    path.write_bytes(b"episode,reward\n\xff\xfe\n")
    with pytest.raises(ValueError, match="progress.csv: not a readable progress.csv"):
        kept_rows(path, 25)
    path.unlink()
    with pytest.warns(UserWarning, match="progress.csv is missing: the rows for episodes 1-500 are lost"):
        AppendingCSVOutputFormat(str(path), keep_until=500).close()


@pytest.mark.parametrize(
    "bad, said",
    [
        (["--seed", "-1"], "seed=-1: must be >= 0"),
        (["--seeds", "5,1000000"], "seed=1000000: must be <= 999999"),
        (["--set", "n_eval_episodes=100000000"], "n_eval_episodes=100000000: must be <= 20000"),
    ],
)
def test_a_bad_seed_or_size_is_refused_before_any_folder_exists(library, tmp_path, bad, said):
    with pytest.raises(ValueError, match=said):
        train.main(["selector", "--skills", str(library), "-f", str(tmp_path / "logs"), *bad, "--no-progress"])
    assert not (tmp_path / "logs").exists()


@pytest.mark.slow
def test_a_seeds_sweep_whose_parent_was_killed_resumes_every_seed_from_its_sweep_file(library, tmp_path):
    seeds = ["--seeds", "0-2", "--workers", "2"]
    [*straight] = train.main(
        ["selector", "--skills", str(library), "-f", str(tmp_path / "a"), "--n-episodes", "400", *TINY[2:], *seeds]
    )
    proc = _start_run(library, tmp_path / "b", seeds)
    _wait_for_checkpoint(tmp_path / "b" / "selector" / "MultiRover-v0_1", proc)
    proc.kill()  # the parent: seed 2 never began
    proc.communicate(timeout=60)
    [sweep] = (tmp_path / "b" / "sweeps").iterdir()
    assert (sweep / "sweep.json").is_file()
    _resume_in_a_new_process(sweep)
    for a in straight:
        b = tmp_path / "b" / "selector" / a.name
        same_models(a, b)
        assert (a / "progress.csv").read_text() == (b / "progress.csv").read_text()


def test_a_full_disk_mid_run_is_one_line_and_the_run_resumes_to_an_uninterrupted_end(
    library, tmp_path, monkeypatch, capsys
):
    import errno

    from options_rl.zoo.runs.exits import EXIT_OS, run_cli

    args = ["selector", "--skills", str(library), "--n-episodes", "200", *TINY[2:]]
    [straight] = train.main([*args, "-f", str(tmp_path / "a")])
    real_write = persistence.write_zip
    calls = {"n": 0}

    def disk_fills_at_the_second_checkpoint(path, data, params):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real_write(path, data, params)

    monkeypatch.setattr(persistence, "write_zip", disk_fills_at_the_second_checkpoint)
    with pytest.raises(SystemExit) as stop:
        run_cli("options-rl train", train.main, [*args, "-f", str(tmp_path / "b")])
    assert stop.value.code == EXIT_OS
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "--resume" in err and "Traceback" not in err
    monkeypatch.undo()
    [cut] = (tmp_path / "b" / "selector").iterdir()
    train.main(["selector", "--resume", str(cut), "--no-progress"])
    same_models(straight, cut)


def test_a_folder_made_read_only_mid_run_names_the_failed_write_not_the_lock(library, tmp_path, monkeypatch, capsys):
    # As root nothing is read-only, so both failures a read-only folder gives are made by hand:
    # the checkpoint's write, and then the lock file's removal as the run lets go.
    import errno

    from options_rl.zoo.runs import folders
    from options_rl.zoo.runs.exits import EXIT_OS, run_cli

    def read_only_write(path, data, params):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    real_unlink = Path.unlink

    def read_only_unlink(self, missing_ok=False):
        if self.name == folders.LOCK_NAME:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(persistence, "write_zip", read_only_write)
    monkeypatch.setattr(Path, "unlink", read_only_unlink)
    with pytest.raises(SystemExit) as stop:
        run_cli("options-rl train", train.main, ["selector", "--skills", str(library), "-f", str(tmp_path), *TINY])
    assert stop.value.code == EXIT_OS
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Permission denied" in err and ".zip" in err and ".lock" not in err, err
