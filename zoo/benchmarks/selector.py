"""`options-rl bench selector`: selector training speed, the thesis' learner and the coordinated
selector, S seeds alone (S = 1) or as one SeedBatch, with each torch thread count asked for, and
where the time goes (env stepping, option acting, buffer work, gradient updates, the rest)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from options_rl.envs.multi_rover import RoverConfig
from options_rl.envs.multi_rover.kernels import warm_up


def library_or_random(path: str | None):
    """The skills in `path`, or four random skill-shaped MLP options when no library is given."""
    from options_rl.options import OptionLibrary
    from options_rl.options.mlp import n_params
    from options_rl.zoo.training.skill_training import SkillHyperparams, layer_sizes, skill_option

    if path is not None:
        return OptionLibrary.load(path), path
    cfg, hp = RoverConfig(), SkillHyperparams()
    rng = np.random.default_rng(0)
    options = [skill_option(cfg, k, rng.normal(0, 1, n_params(layer_sizes(cfg, k, hp))), hp) for k in range(4)]
    return options, "random MLPs (no --library given)"


class _Timed:
    """Wraps a callable and adds the seconds spent in it to `totals[name]`."""

    def __init__(self, fn: Callable, totals: dict[str, float], name: str) -> None:
        self.fn, self.totals, self.name = fn, totals, name

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.totals[self.name] += time.perf_counter() - start


def bench_selector(
    library: str | None,
    n_episodes: int = 2000,
    seed_counts: tuple[int, ...] = (1, 15),
    thread_counts: tuple[int, ...] = (1,),
) -> dict[str, dict[str, float]]:
    """Episodes per second per seed-equivalent (the thesis' learner and the coordinated
    selector, one core) for S seeds trained alone (S = 1) or as one SeedBatch, the ratio to
    S = 1, and where the time goes: env stepping, option acting (the skills' MLPs), buffer work,
    gradient updates, and the rest (exploration, Q-values for acting, Python); each row with
    each of `thread_counts` torch threads (OPTIONS_RL_TORCH_THREADS, which learn() follows)."""
    import os

    warm_up()
    options, source = library_or_random(library)
    out: dict[str, dict[str, float]] = {}
    print(f"selector training, {n_episodes} episodes per seed; skills: {source}; ratio: to S = 1 at 1 thread")
    print(
        f"{'learner':<13s} {'S':>3s} {'thr':>3s} {'episodes/s':>10s} {'s/seed 15k':>10s} {'ratio':>6s} {'env':>5s} "
        f"{'acting':>6s} {'buffer':>6s} {'updates':>7s} {'other':>5s}"
    )
    before = os.environ.get("OPTIONS_RL_TORCH_THREADS")
    for name, yml in (("thesis", "selector"), ("coordinated", "selector_coordinated")):
        for n_seeds in seed_counts:
            for threads in thread_counts:
                os.environ["OPTIONS_RL_TORCH_THREADS"] = str(threads)
                row = _time_selector(yml, options, n_seeds, n_episodes)
                key = f"{name} S={n_seeds}" + ("" if threads == 1 else f" threads={threads}")
                base = out.get(f"{name} S=1", row)["episodes_per_s"]
                row["ratio"] = row["episodes_per_s"] / base
                out[key] = row
                print(
                    f"{name:<13s} {n_seeds:>3d} {threads:>3d} {row['episodes_per_s']:>10,.0f} {row['seconds_per_15k']:>10.2f} "
                    f"{row['ratio']:>5.1f}x "
                    + " ".join(
                        f"{100 * row[k]:>{w}.0f}%"
                        for k, w in (("env", 4), ("acting", 5), ("buffer", 5), ("updates", 6), ("other", 4))
                    )
                )
    if before is None:
        os.environ.pop("OPTIONS_RL_TORCH_THREADS", None)
    else:
        os.environ["OPTIONS_RL_TORCH_THREADS"] = before
    return out


def _time_selector(yml: str, options, n_seeds: int, n_episodes: int) -> dict[str, float]:
    """One timing row: S seeds (0 .. S-1) of the config `yml`, alone for S = 1, else a SeedBatch."""
    from options_rl.learners import OptionSelectors
    from options_rl.learners.seed_batch import SeedBatch
    from options_rl.zoo.domains.registry import EnvSpec
    from options_rl.zoo.runs.hyperparams import load_hyperparams
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams, make_runner

    hp = SelectorRunHyperparams.from_dict(load_hyperparams(yml, "MultiRover-v0"))
    spec, per_seed = EnvSpec("MultiRover-v0"), hp.selector.parallel_episodes

    def runner(n_envs: int):
        return make_runner(
            spec, options, hp.decision_mode, n_envs, hp.decision_period, hp.selector.gamma, horizon=hp.horizon
        )

    models = [OptionSelectors(runner(per_seed), config=hp.selector, seed=s) for s in range(n_seeds)]
    totals = dict.fromkeys(("env", "acting", "buffer", "updates"), 0.0)
    # Each stage's time, by wrapping the bound methods of these instances.
    for m in models:
        m.learner.store = _Timed(m.learner.store, totals, "buffer")  # type: ignore[method-assign]
    trainer: OptionSelectors | SeedBatch
    if n_seeds == 1:
        trainer, batched = models[0], models[0].runner
    else:
        batched = runner(per_seed * n_seeds)
        trainer = SeedBatch(models, batched)
    trainer.train_step = _Timed(trainer.train_step, totals, "updates")  # type: ignore[method-assign]
    batched.env.step = _Timed(batched.env.step, totals, "env")
    batched.primitive_actions = _Timed(batched.primitive_actions, totals, "acting")  # type: ignore[method-assign]
    start = time.perf_counter()
    trainer.learn(n_episodes)
    wall = time.perf_counter() - start
    shares = {k: v / wall for k, v in totals.items()}
    shares["other"] = 1.0 - sum(shares.values())
    rate = n_seeds * n_episodes / wall
    return {"episodes_per_s": rate, "seconds_per_15k": 15_000 / rate, **shares}


def preset_fingerprints(library: str | None, n_episodes: int = 2000, seed: int = 0) -> dict[str, str]:
    """sha256 (16 hex digits) of the shipped presets' parameters and training rewards after
    `n_episodes` episodes of one seed on the rover default (random skill MLPs without a
    library): a change that should not alter training must leave these equal."""
    import hashlib

    from options_rl.learners import OptionSelectors
    from options_rl.zoo.domains.registry import EnvSpec
    from options_rl.zoo.runs.hyperparams import load_hyperparams
    from options_rl.zoo.training.selector_settings import SelectorRunHyperparams, make_runner

    warm_up()
    options, source = library_or_random(library)
    out = {}
    for yml in ("selector", "selector_coordinated"):
        hp = SelectorRunHyperparams.from_dict(load_hyperparams(yml, "MultiRover-v0"))
        cfg = hp.selector
        runner = make_runner(
            EnvSpec("MultiRover-v0"),
            options,
            hp.decision_mode,
            cfg.parallel_episodes,
            hp.decision_period,
            cfg.gamma,
            horizon=hp.horizon,
        )
        model = OptionSelectors(runner, config=cfg, seed=seed).learn(n_episodes)
        digest = hashlib.sha256()
        for p in model.learner.parameters:
            digest.update(p.detach().cpu().numpy().tobytes())
        digest.update(np.asarray(model.episode_rewards).tobytes())
        out[yml] = digest.hexdigest()[:16]
        print(
            f"{yml:<22s} {out[yml]}  ({model.updates_done} updates, {n_episodes} episodes, seed {seed}; skills: {source})"
        )
    return out
