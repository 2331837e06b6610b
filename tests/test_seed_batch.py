"""Seeds as a batch dimension: a seed trained in a SeedBatch equals the same seed trained alone
(model, Adam state, buffers, training rewards), in the library and through the zoo's run folders,
and a vectorised run checkpoints and resumes bit-identically."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.seed_batch import SeedBatch
from options_rl.options import OptionLibrary
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from options_rl.zoo.domains.registry import EnvSpec
from options_rl.zoo.training.selector_jobs import seed_groups
from options_rl.zoo.training.selector_settings import make_runner
from tests.helpers import QMIX_ABOVE_MEDIAN, TINY, assert_same_training, same_models
from tests.tiny_parallel_envs import LineWorld, line_options

# Bit-identity across batching, replay and resume: CI runs these under several BLAS kernels too.
pytestmark = pytest.mark.determinism

BASE = dict(n_parallel_episodes=10, learning_starts=10, batch_size=16, buffer_size=3000)
VARIANTS = {
    "thesis": ("fixed", {}),
    "coordinated": (
        "termination",
        {
            "mixer": "qmix",
            "hysteretic_weight": 0.2,
            "updates_per_episode": 2,
            "committed_exploration": 0.6,
            "team_exploration": 0.3,
        },
    ),
    "vdn": ("termination", {"mixer": "vdn", "team_exploration": 0.3, "team_exploration_timing": "joint_decisions"}),
    "qmix_sub_team": (
        "termination",
        {"mixer": "qmix", "team_exploration": 0.3, "sub_team_exploration": 0.5, "sub_team_exploration_final": 0.2},
    ),
    "qmix_above_median": ("termination", QMIX_ABOVE_MEDIAN),
    "smdp_per_double": (
        "fixed",
        {"target": "smdp", "replay": "prioritized", "double_q": True, "target_update_interval": 7},
    ),
    "lambda_hysteretic": ("termination", {"target": "lambda", "td_lambda": 0.8, "hysteretic_weight": 0.3}),
}
# 17 seeds: a stacked one-element tensor (QMIX's output bias) then spans full vector lanes
# and a tail on AVX2 (8 lanes) and AVX-512 (16), where a seed's own tensor is all tail.
SEEDS = [3, 8, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25]


def runner(library, mode: str, n_envs: int):
    return make_runner(EnvSpec("MultiRover-v0"), OptionLibrary.load(library), mode, n_envs)


def models_for(library, variant: str) -> tuple[list[OptionSelectors], str]:
    mode, overrides = VARIANTS[variant]
    config = SelectorConfig(**{**BASE, **overrides})
    return [OptionSelectors(runner(library, mode, 10), config=config, seed=s) for s in SEEDS], mode


@pytest.mark.parametrize(
    "variant", [pytest.param(v, marks=pytest.mark.slow) if v in ("smdp_per_double",) else v for v in sorted(VARIANTS)]
)
def test_a_seed_in_a_batch_trains_exactly_as_alone(library, variant):
    alone, mode = models_for(library, variant)
    for m in alone:
        m.learn(40)
    batched, _ = models_for(library, variant)
    SeedBatch(batched, runner(library, mode, 10 * len(SEEDS))).learn(40)
    for a, b in zip(alone, batched):
        assert_same_training(a, b)
    # the seeds stay different runs
    assert not torch.equal(alone[0].learner.parameters[0], alone[1].learner.parameters[0])


def test_a_batch_continues_from_its_seeds_checkpoints_bit_identically(library, tmp_path):
    straight, mode = models_for(library, "coordinated")
    n = 10 * len(SEEDS)
    SeedBatch(straight, runner(library, mode, n)).learn(60)
    first, _ = models_for(library, "coordinated")
    stop_at_30 = [lambda m: m.episodes_done < 30] * len(first)
    SeedBatch(first, runner(library, mode, n)).learn(60, callbacks=stop_at_30)
    assert [m.episodes_done for m in first] == [30] * len(first)
    for m in first:
        m.save_checkpoint(tmp_path / f"seed_{m.seed}")
    resumed, _ = models_for(library, "coordinated")
    for m in resumed:
        m.load_checkpoint(tmp_path / f"seed_{m.seed}")
    SeedBatch(resumed, runner(library, mode, n)).learn(30, reset_num_episodes=False)
    for a, b in zip(straight, resumed):
        assert_same_training(a, b)


def test_a_callback_that_stops_stops_every_seed_at_that_batch(library):
    models, mode = models_for(library, "thesis")
    stops = [None] * len(models)
    stops[1] = lambda m: m.episodes_done < 20
    SeedBatch(models, runner(library, mode, 10 * len(models))).learn(60, callbacks=stops)
    assert [m.episodes_done for m in models] == [20] * len(models)


def test_seed_batch_refuses_what_it_cannot_batch(library):
    models, mode = models_for(library, "thesis")
    with pytest.raises(ValueError, match="holds 20 envs"):
        SeedBatch(models, runner(library, mode, 20))
    other = OptionSelectors(
        runner(library, mode, 10), config=SelectorConfig(**{**BASE, "learning_rate": 0.01}), seed=99
    )
    with pytest.raises(ValueError, match="seed 99's selector config differs"):
        SeedBatch([models[0], other], runner(library, mode, 20))
    with pytest.raises(ValueError, match="repeat"):
        SeedBatch([models[0], models[0]], runner(library, mode, 20))
    for overrides, match in (({"parameter_sharing": "full"}, "parameter_sharing"), ({"lenient": True}, "lenient")):
        config = SelectorConfig(**{**BASE, **overrides})
        pair = [OptionSelectors(runner(library, mode, 10), config=config, seed=s) for s in (0, 1)]
        with pytest.raises(ValueError, match=match):
            SeedBatch(pair, runner(library, mode, 20))


def test_block_seeds_reset_each_block_as_its_own_batch():
    big = BatchedRoverCore(RoverConfig(), n_envs=6).reset(seed=[5, 9])
    small = [BatchedRoverCore(RoverConfig(), n_envs=3).reset(seed=s) for s in (5, 9)]
    np.testing.assert_array_equal(big, np.concatenate(small))
    with pytest.raises(ValueError, match="equal blocks"):
        BatchedRoverCore(RoverConfig(), n_envs=5).reset(seed=[1, 2])
    from mpe2 import simple_spread_v3

    def make():
        return simple_spread_v3.parallel_env(N=2, max_cycles=5)

    big_pz = VectorParallelEnv([make] * 4).reset(seed=[7, 100])
    small_pz = [VectorParallelEnv([make] * 2).reset(seed=s) for s in (7, 100)]
    np.testing.assert_array_equal(big_pz, np.concatenate(small_pz))


def test_seed_groups_split_the_seeds_in_order_and_evenly():
    assert seed_groups(list(range(15)), 2) == [list(range(8)), list(range(8, 15))]
    assert seed_groups([4, 5], 8) == [[4], [5]]
    assert seed_groups([1, 2, 3], 1) == [[1, 2, 3]]


def read(run_dir, name):
    with np.load(run_dir / name) as data:
        return {k: data[k] for k in data.files}


def test_vectorized_runs_write_the_same_folders_as_separate_runs(library, tmp_path):
    from options_rl.zoo.train import main

    common = ["selector", "--skills", str(library), "--seeds", "1-2", "--workers", "1", *TINY]
    alone = main([*common, "-f", str(tmp_path / "alone")])
    batched = main([*common, "-f", str(tmp_path / "batched"), "--vectorize"])
    assert len(alone) == len(batched) == 2
    for a, b in zip(alone, batched):
        same_models(a, b)
        for name in ("evaluations.npz", "test.npz"):
            for key, value in read(a, name).items():
                np.testing.assert_array_equal(value, read(b, name)[key])
        rows_a = (a / "progress.csv").read_text().splitlines()
        rows_b = (b / "progress.csv").read_text().splitlines()
        assert rows_a == rows_b
        assert json.loads((b / "summary.json").read_text())["episodes"] == 100


def test_a_stopped_vectorized_job_resumes_to_the_same_models(library, tmp_path):
    from options_rl.zoo.training.selector_jobs import seed_batch_job
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

    hp = SelectorRunHyperparams.from_dict(
        {
            "n_episodes": 100,
            "eval_every": 50,
            "checkpoint_every": 50,
            "n_eval_episodes": 20,
            "n_test_episodes": 40,
            "selector": {"n_parallel_episodes": 25, "learning_starts": 25},
        }
    )
    results = {}
    for name, stop_at in (("straight", None), ("staged", 50)):
        dirs = [tmp_path / name / f"seed_{s}" for s in (4, 6)]
        for d in dirs:
            d.mkdir(parents=True)
        job = seed_batch_job(dirs, str(library), hp, [4, 6])
        from options_rl.zoo.sweeps.jobs import resolve

        target = resolve(job.target)
        if stop_at is None:
            results[name] = target(**job.kwargs)
        else:
            first = target(**job.kwargs, stop_at=stop_at)
            assert not first["finished"] and [r["episodes"] for r in first["seed_results"]] == [50, 50]
            results[name] = target(**job.kwargs, resume=True)
        assert results[name]["finished"]
    for s in (4, 6):
        same_models(tmp_path / "straight" / f"seed_{s}", tmp_path / "staged" / f"seed_{s}")


def test_vectorize_makes_one_job_per_worker_where_it_can_and_one_per_seed_elsewhere(library, tmp_path):
    from options_rl.zoo.training.selector_jobs import selector_jobs
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams

    plain = SelectorRunHyperparams.from_dict({})
    shared = SelectorRunHyperparams.from_dict({"selector": {"parameter_sharing": "full"}})
    batched = selector_jobs(tmp_path / "plain", str(library), plain, [0, 1, 2, 3], "plain", True, 2)
    assert [j.kwargs["seeds"] for j in batched] == [[0, 1], [2, 3]]
    assert all((tmp_path / "plain" / f"seed_{s}" / "config.yml").is_file() for s in range(4))
    per_seed = selector_jobs(tmp_path / "shared", str(library), shared, [0, 1, 2, 3], "shared", True, 2)
    assert [j.kwargs["seed"] for j in per_seed] == [0, 1, 2, 3]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
@pytest.mark.parametrize("variant", ["thesis", "coordinated"])
def test_a_seed_batch_on_cuda_matches_the_cpu_within_float_tolerance(library, variant):
    mode, overrides = VARIANTS[variant]
    config = SelectorConfig(**{**BASE, **overrides})
    q = {}
    for device in ("cpu", "cuda"):
        models = [OptionSelectors(runner(library, mode, 10), config=config, seed=s, device=device) for s in SEEDS[:3]]
        SeedBatch(models, runner(library, mode, 30)).learn(20)
        obs = BatchedRoverCore(RoverConfig(), n_envs=4).reset(seed=1)
        q[device] = np.stack([m.q_values(obs) for m in models])
    np.testing.assert_allclose(q["cuda"], q["cpu"], rtol=1e-4, atol=1e-5)


def test_ctrl_c_stops_every_vectorized_seed_at_a_checkpoint_and_each_resumes_to_the_same_model(
    library, tmp_path, monkeypatch
):
    import signal

    from options_rl.learners.files.persistence import checkpoint_model_path
    from options_rl.zoo.runs.exits import RunInterrupted
    from options_rl.zoo.train import main
    from tests.helpers import signal_at

    common = ["selector", "--skills", str(library), "--seeds", "1-2", "--workers", "1", "--vectorize", *TINY]
    straight = main([*common, "-f", str(tmp_path / "a")])
    signal_at(monkeypatch, 50, signal.SIGINT)
    with pytest.raises(RunInterrupted, match="--resume") as stopped:
        main([*common, "-f", str(tmp_path / "b")])
    assert stopped.value.exit_code == 130
    cut = sorted((tmp_path / "b" / "selector").iterdir())
    assert [OptionSelectors.read_model(checkpoint_model_path(d))[0]["episodes_done"] for d in cut] == [50, 50]
    monkeypatch.undo()
    for d in cut:  # each seed continues on its own, to the model it would have reached in the batch
        main(["selector", "--resume", str(d), "--no-progress"])
    for a, b in zip(straight, cut):
        same_models(a, b)


def test_vectorize_refuses_a_shared_learner_before_any_folder_exists(library, tmp_path):
    from options_rl.zoo.train import main

    with pytest.raises(ValueError, match="parameter_sharing='full'"):
        main(
            ["selector", "--skills", str(library), "--seeds", "1-2", "--vectorize", "-f", str(tmp_path)]
            + ["--set", "selector.parameter_sharing=full", "--no-progress"]
        )
    assert not (tmp_path / "selector").exists()


def _zoo_train(args: list[str], **popen) -> subprocess.Popen:
    repo = Path(__file__).resolve().parents[1]
    return subprocess.Popen(
        [sys.executable, "-m", "options_rl.zoo.train", *args],
        cwd=repo,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(repo)},
        **popen,
    )


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_vectorized_group_resumes_by_its_printed_commands_and_seed_by_seed(library, tmp_path, signum):
    from options_rl.zoo.train import main

    common = ["selector", "--skills", str(library), "--seeds", "1-2", "--workers", "1", "--vectorize"]
    common += ["--n-episodes", "400", *TINY[2:]]
    straight = main([*common, "-f", str(tmp_path / "a")])
    proc = _zoo_train([*common, "-f", str(tmp_path / "b")])
    cut = [tmp_path / "b" / "selector" / d.name for d in straight]
    deadline = time.time() + 300
    while not all((d / "checkpoint.json").exists() for d in cut):
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.02)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    if signum == signal.SIGTERM:
        assert proc.returncode == 143 and "Traceback" not in err
        commands = [line.split("continue with: ", 1)[1] for line in err.splitlines() if "continue with: " in line]
        assert len(commands) == len(cut), err
    else:
        assert proc.returncode == -signal.SIGKILL
        commands = [f"options-rl train selector --resume {d} --no-progress" for d in cut]
    for command in commands:  # each seed continues alone, from the group's checkpoint
        argv = shlex.split(command)
        assert argv[:2] == ["options-rl", "train"], command
        resumed = _zoo_train([*argv[2:], "--no-progress"] if "--no-progress" not in argv else argv[2:])
        out, err = resumed.communicate(timeout=300)
        assert resumed.returncode == 0, err
    for a, b in zip(straight, cut):
        same_models(a, b)
        assert (a / "progress.csv").read_text() == (b / "progress.csv").read_text()


@pytest.mark.parametrize("target", ["smdp", "lambda"])
def test_seeds_that_start_learning_at_different_batches_train_exactly_as_alone(target):
    """Each seed's target network is copied on its own update count, not on the first seed's:
    on the line world (random starts, agents that leave early) the seeds' buffers hold a batch
    of 9 after different batches."""
    config = SelectorConfig(
        target=target,
        td_lambda=0.8,
        target_update_interval=3,
        learning_starts=0,
        gamma=0.9,
        batch_size=9,
        n_parallel_episodes=2,
        mixer="none",
    )
    seeds = [0, 1, 2, 3]

    def line_runner(copies: int) -> BatchedOptionRunner:
        fns = [lambda: LineWorld(n_agents=2, length=4, max_cycles=6)] * copies
        return BatchedOptionRunner(VectorParallelEnv(fns), line_options(max_steps=2), gamma=0.9)

    def models() -> list[OptionSelectors]:
        return [OptionSelectors(line_runner(2), config=config, seed=s) for s in seeds]

    alone = models()
    for m in alone:
        m.learn(16)
    interval = config.target_update_interval  # the seeds' copies fall at different batches:
    assert len({m.updates_done % interval for m in alone}) > 1, "the seeds must become ready at different batches"
    batched = models()
    SeedBatch(batched, line_runner(2 * len(seeds))).learn(16)
    for a, b in zip(alone, batched):
        assert_same_training(a, b)
