"""Measures of evolved rover skills: reach rate (of all rovers, or of the rovers that can arrive
in time), arrival time, and the scripted split hand-off."""

from __future__ import annotations

import numpy as np

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig, scripted
from options_rl.envs.multi_rover.skills import training_starts, within_radius_of_type
from options_rl.options import Option


def run_skill(
    config: RoverConfig, option: Option, kind: int, positions: np.ndarray, headings: np.ndarray
) -> np.ndarray:
    """Every rover runs `option` (the skill of POI type `kind`) from the given starts; returns
    the inside-radius flags [T, E, N] for that type."""
    core = BatchedRoverCore(config, n_envs=len(positions))
    obs = core.reset(positions=positions, headings=headings)
    inside = []
    for _ in range(config.max_cycles):
        obs, *_, info = core.step(option.act_batch(obs))
        inside.append(within_radius_of_type(config, info["positions"], kind))
    return np.stack(inside)


def reachable_rovers(config: RoverConfig, kind: int, positions: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """[E, N] bool: the rovers that the true-state controller (steer straight for the nearest POI of
    `kind`, `scripted.drive_to`) has within its radius at the last step, from starts [E, N, 2], [E, N].
    A rover too far to arrive in `max_cycles` steps is no skill's failure: reach goals count these."""
    core = BatchedRoverCore(config, n_envs=len(positions))
    core.reset(positions=positions, headings=headings)
    kinds = np.full(positions.shape[:2], kind)
    _, info = scripted.drive_episode(config, core, lambda config, progress: kinds)
    return within_radius_of_type(config, info["positions"], kind)


def reach_rate(
    config: RoverConfig,
    option: Option,
    kind: int,
    positions: np.ndarray,
    headings: np.ndarray,
    among: np.ndarray | None = None,
) -> float:
    """Fraction of rovers within the radius of a POI of type `kind` at the last step.

    Args:
        config: the layout.
        option: the skill every rover runs.
        kind: its POI type.
        positions: starts [E, N, 2].
        headings: [E, N].
        among: [E, N] bool, count only these rovers (e.g. `reachable_rovers`); all when None.
    """
    inside = run_skill(config, option, kind, positions, headings)[-1]
    if among is None:
        return float(inside.mean())
    if not among.any():
        raise ValueError("reach_rate: `among` selects no rover")
    return float(inside[among].mean())


def reach_by_start_kind(
    config: RoverConfig, option: Option, kind: int, n_envs: int, rng: np.random.Generator
) -> dict[str, float]:
    """Reach of the skill of `kind` on n_envs whole-world and n_envs crowded starts drawn from
    `rng` (`training_starts`): {"world", "crowded"} of all rovers and {"world_of_reachable",
    "crowded_of_reachable"} of the rovers that can arrive in time (NaN where none can)."""
    out = {}
    for label, crowded in (("world", 0.0), ("crowded", 1.0)):
        positions, headings = training_starts(config, kind, n_envs, rng, crowded)
        reachable = reachable_rovers(config, kind, positions, headings)
        inside = run_skill(config, option, kind, positions, headings)[-1]
        out[label] = float(inside.mean())
        out[f"{label}_of_reachable"] = float(inside[reachable].mean()) if reachable.any() else float("nan")
    return out


def mean_arrival_step(
    config: RoverConfig, option: Option, kind: int, positions: np.ndarray, headings: np.ndarray
) -> float:
    """Mean first step (1-based) at which a rover is inside the radius; T + 1 for rovers that never arrive."""
    inside = run_skill(config, option, kind, positions, headings)
    arrived = inside.any(axis=0)
    first = np.where(arrived, inside.argmax(axis=0) + 1, config.max_cycles + 1)
    return float(first.mean())


def split_handoff_reward(
    config: RoverConfig, options: list[Option], n_episodes: int = 500, seed: int = 0, switch_step: int = 30
) -> float:
    """Mean global reward of the scripted 4 + 4 split using the skills: group A runs skill 0 for
    `switch_step` steps then skill 2; group B skill 1 then skill 3 (the skills issue's check)."""
    core = BatchedRoverCore(config, n_envs=n_episodes)
    obs = core.reset(seed=seed)
    n = config.n_rovers
    group_a = np.arange(n) < n // 2
    for t in range(config.max_cycles):
        first = t < switch_step
        a_skill, b_skill = (options[0], options[1]) if first else (options[2], options[3])
        actions = np.where(group_a[None, :, None], a_skill.act_batch(obs), b_skill.act_batch(obs))
        obs, reward, *_ = core.step(actions)
    return float(reward.mean())


def reactive_split_reward(config: RoverConfig, options: list[Option], n_episodes: int = 1000, seed: int = 0) -> float:
    """Mean global reward of the scripted split team using the skills (option k goes to POI
    type k): every step each rover runs the skill of its group's next type
    (`options_rl.envs.multi_rover.scripted.split_schedule_types`), reacting to the sequence's progress."""
    core = BatchedRoverCore(config, n_envs=n_episodes)
    obs = core.reset(seed=seed)
    reward = np.zeros(n_episodes)
    for _ in range(config.max_cycles):
        types = scripted.split_schedule_types(config, core.progress)  # [B, N]
        every = np.stack([option.act_batch(obs) for option in options])  # [K, B, N, 2]
        actions = np.take_along_axis(every, types[None, :, :, None], axis=0)[0]
        obs, reward, *_ = core.step(actions)
    return float(reward.mean())
