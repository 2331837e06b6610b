"""options-rl baselines against hand-enumerated values, and the report on any return scale:
scores normalised between random choice and the best baseline, a per-env solved threshold, a
reference chosen where the default is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium import spaces

from options_rl.options import OptionLibrary
from options_rl.zoo import baselines, report, train
from options_rl.zoo.reporting.figures import profile_scores
from options_rl.zoo.reporting.normalised import task_normaliser
from options_rl.zoo.runs.records import collect
from options_rl.zoo.training.baselines import best_fixed_assignment
from tests.test_library_kinds import OBS
from tests.tiny_parallel_envs import line_options

ENV = "tests.tiny_parallel_envs:line_world"  # 2 agents on 0..5, +1 each on reaching 5, 8 steps


def test_the_assignment_search_is_exhaustive_within_the_budget_and_coordinate_beyond_it():
    values = {a: float(a.count(0)) - 0.1 * a[1] for a in np.ndindex(3, 3)}  # (0, 0) is best

    def value(a):
        return values[tuple(a)]

    every = [[0, 1, 2], [0, 1, 2]]
    assert best_fixed_assignment(value, every, 9) == ((0, 0), 2.0, "exhaustive", 9)
    best, score, how, evaluated = best_fixed_assignment(value, every, 4)
    assert how == "coordinate search" and evaluated <= 4 and best == (0, 0) and score == 2.0
    with pytest.raises(ValueError, match="--budget 2: must be at least the number of options"):
        best_fixed_assignment(value, every, 2)
    # agents of two groups: only their own options are tried (1 x 2 assignments, not 3 x 3)
    assert best_fixed_assignment(value, [[2], [0, 1]], 9) == ((2, 0), 1.0, "exhaustive", 2)


@pytest.fixture()
def line_setup(tmp_path):
    library = OptionLibrary(line_options(), observation_space=OBS, action_space=spaces.Discrete(3))
    lib = library.save(tmp_path / "l.npz")
    hp = {"decision_mode": "termination", "n_episodes": 8, "eval_every": 4, "n_eval_episodes": 4}
    hp.update(n_test_episodes=50, test_every=8, solved_at=0.75)
    selector = {"n_parallel_episodes": 4, "learning_starts": 4, "batch_size": 8}
    path = tmp_path / "hp.yml"
    path.write_text(yaml.safe_dump({ENV: {**hp, "selector": selector}}))
    return lib, path


def test_baselines_on_a_tiny_env_match_hand_enumerated_values(line_setup, tmp_path):
    lib, hp = line_setup
    folder = baselines.main(["--env", ENV, "--skills", str(lib), "--hyperparams", str(hp), "-f", str(tmp_path)])
    runs = {r.method: r for r in collect([folder])}
    assert set(runs) == {"random_choice", "everyone_right", "everyone_stay", "everyone_left", "best_fixed_assignment"}
    assert all(r.baseline and r.solved_at == 0.75 for r in runs.values())
    # going right, every agent reaches 5 within 8 steps from any start: team return (1 + 1) / 2
    assert runs["everyone_right"].score_at(15_000) == 1.0
    assert runs["everyone_stay"].score_at(0) == 0.0
    assert runs["everyone_left"].score_at(0) == 0.0  # left, or right where left may not start: never 5
    assert runs["best_fixed_assignment"].score_at(0) == 1.0
    config = yaml.safe_load((folder / "best_fixed_assignment" / "config.yml").read_text())
    assert config["assignment"] == ["right", "right"] and "exhaustive over 9" in config["description"]
    assert 0.0 < runs["random_choice"].score_at(0) < 1.0
    assert "| everyone_right | every agent runs right | 1.000 +- 0.000 |" in (folder / "baselines.md").read_text()


def test_the_report_normalises_between_random_choice_and_the_best_baseline(line_setup, tmp_path):
    lib, hp = line_setup
    folder = baselines.main(["--env", ENV, "--skills", str(lib), "--hyperparams", str(hp), "-f", str(tmp_path)])
    args = [
        "selector",
        "--env",
        ENV,
        "--skills",
        str(lib),
        "--hyperparams",
        str(hp),
        "--seeds",
        "0-1",
        "--method",
        "vdn",
    ]
    train.main([*args, "-f", str(tmp_path), "--no-progress"])
    runs = collect([folder, tmp_path / "selector"])
    random = next(r for r in runs if r.method == "random_choice").score_at(0)
    text, _ = report.build_report(runs, tmp_path / "report")
    assert f"normalised: random_choice {random:.3f} = 0, best_fixed_assignment 1.000 = 1" in text
    assert "solved = seeds >= 0.75" in text and "P(> best_fixed_assignment)" in text  # no `selector` runs here
    assert "IQM at 8 [95% CI] | normalised IQM at 8 [95% CI]" in text  # the budget of the trained runs
    methods = [
        line.split(" | ")[0].strip("| ") for line in text.splitlines() if line.startswith("| ") and "---" not in line
    ]
    assert methods[1:] == [
        "vdn",
        "best_fixed_assignment",
        "everyone_left",
        "everyone_right",
        "everyone_stay",
        "random_choice",
    ]
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    learned = [r for r in runs if r.method == "vdn"]
    scores = np.array([r.score_at(8) for r in learned])
    from options_rl.zoo.reporting.statistics import aggregate

    normalised = aggregate((scores - random) / (1.0 - random))["iqm"]
    assert f"{normalised.value:.3f}" in rows["vdn"].split(" | ")[3]
    assert rows["random_choice"].split(" | ")[3].startswith("0.000") and rows["everyone_right"].split(" | ")[
        3
    ].startswith("1.000")
    assert f"{int((scores >= 0.75).sum())}/2" in rows["vdn"]
    # the performance profile is of the normalised scores: random choice 0, the best baseline 1
    profile, taus, xlabel = profile_scores(runs, 8, task_normaliser(runs))
    assert profile["random_choice"].tolist() == [[0.0]] and profile["everyone_right"].tolist() == [[1.0]]
    np.testing.assert_allclose(profile["vdn"][:, 0], (scores - random) / (1.0 - random))
    assert taus[0] <= 0.0 and taus[-1] >= 1.0 and "best_fixed_assignment = 1" in xlabel


def test_rover_runs_keep_their_solved_threshold_and_other_envs_have_none_unless_given(tmp_path):
    from options_rl.zoo.runs.records import solved_threshold

    assert solved_threshold({}, "MultiRover-v0") == 0.9
    assert solved_threshold({}, ENV) is None
    assert solved_threshold({"solved_at": 3}, ENV) == 3.0


class LineHooks:
    """Hooks that define only scripted_teams: the rest stay generic."""

    def scripted_teams(self, spec, library):
        right = library.names.index("right")

        def choose(point, runner):
            return np.full(point.needs_decision.shape, right)

        return {"scripted_all_right": ("every agent goes right", choose)}


def test_a_registered_domain_adds_its_scripted_team_and_keeps_the_generic_hooks(line_setup, tmp_path):
    from options_rl.zoo.domains import registry

    registry.register_domain(ENV, LineHooks())
    try:
        lib, hp = line_setup
        folder = baselines.main(["--env", ENV, "--skills", str(lib), "--hyperparams", str(hp), "-f", str(tmp_path)])
        runs = {r.method: r for r in collect([folder])}
        assert runs["scripted_all_right"].score_at(0) == 1.0
        assert registry.EnvSpec(ENV, {}).agent_names() == ["agent_0", "agent_1"]  # generic
    finally:
        registry._REGISTERED.pop(ENV)
    with pytest.raises(ValueError, match="env_id=''"):
        registry.register_domain("", LineHooks())


def test_an_installed_package_declares_its_domain_hooks_by_entry_point(tmp_path):
    import subprocess
    import sys

    site = tmp_path / "site"
    (site / "line_domain").mkdir(parents=True)
    (site / "line_domain" / "__init__.py").write_text(
        "class Hooks:\n    def sync_indices(self, spec):\n        return [1]\nHOOKS = Hooks()\n"
    )
    info = site / "line_domain-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: line-domain\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[options_rl.domains]\n{ENV} = line_domain:HOOKS\n")
    code = (
        "from options_rl.zoo.domains.registry import EnvSpec\n"
        f"spec = EnvSpec({ENV!r})\n"
        "print(spec.sync_event().indices, spec.agent_names())\n"
    )
    env = {
        "PYTHONPATH": f"{site}:{Path(__file__).resolve().parents[1]}",
        "PATH": "/usr/bin:/bin",
        "OPTIONS_RL_TRUST_MODULES": "tests.tiny_parallel_envs",  # as --env on a command line does
    }
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("[1] ") and "agent_0" in run.stdout, run.stdout


def test_the_rover_presets_descriptions_label_rover_runs_only():
    from options_rl.zoo.runs.records import label

    assert label("selector") == "Q-network selection (the thesis' settings)"
    assert label("selector", "mpe2.simple_spread_v3:parallel_env") == "selector"


def test_the_default_budget_is_one_some_run_ended_at():
    from options_rl.zoo.reporting.tables import default_budgets
    from options_rl.zoo.runs.records import RunRecord

    def run(last, baseline=False):
        return RunRecord(Path("."), "m", "t", 0, {last: np.zeros(1)}, baseline=baseline)

    # half the runs end at 3,000 and half at 9,000: the median would be 6,000, a budget none reached
    assert default_budgets([run(3000)] * 5 + [run(9000)] * 5 + [run(0, baseline=True)]) == [5000, 9000]
    assert default_budgets([run(3000)] * 3 + [run(9000)] * 2) == [3000]
