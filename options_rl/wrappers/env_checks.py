"""What the env and the options hand the runner, checked where a learner could not use it: a
non-finite reward or observation is the env's, an action outside the space is the option's;
each error names the env copy, the agent and the value, and the checks cost one pass when all is
well (BatchedOptionRunner and RunningOptions call them at every primitive step)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from options_rl.validation import EnvOutputError


def check_finite_env_output(
    obs: np.ndarray, reward: np.ndarray | None, episode_steps: np.ndarray, active: np.ndarray
) -> None:
    """Refuse a NaN or infinite reward [B, N] or observation [B, N, ...] of a running env copy
    (`active` [B]), naming the copy, the agent and the step of its episode (`episode_steps` [B]):
    left alone it would reach the Q-targets and read as a diverged training."""
    checked = [("observation", obs)] if obs.dtype.kind == "f" else []
    if reward is not None:
        checked.insert(0, ("reward", reward))
    # a finite sum means every entry is finite (one pass, no temporary); a NaN, an inf or an
    # overflow of the sum takes the exact look below
    if all(np.isfinite(values.sum()) for _, values in checked):
        return
    for what, values in checked:
        bad = ~np.isfinite(values.reshape(values.shape[0], values.shape[1], -1)).all(axis=2) & active[:, None]
        if bad.any():
            b, i = (int(x) for x in np.argwhere(bad)[0])
            raise EnvOutputError(
                f"the env returned a non-finite {what} {np.asarray(values[b, i]).tolist()!r} for agent {i} of "
                f"env copy {b} at step {int(episode_steps[b])} of its episode (the env's own output, before any learning)"
            )


def check_actions_in_space(act: np.ndarray, space: spaces.Space, option: str, sel: np.ndarray) -> None:
    """Refuse actions [M, *shape] outside a Discrete, MultiDiscrete, MultiBinary or Box space
    (NaN included), naming the option, the agent (the M True entries of `sel` [B, N], in order)
    and the value; the env would otherwise fail on it with an error that names neither."""
    if isinstance(space, spaces.Discrete):
        inside = (act >= space.start) & (act < space.start + space.n)
    elif isinstance(space, spaces.MultiDiscrete):
        start = np.asarray(space.start)
        inside = (act >= start) & (act < start + space.nvec)
    elif isinstance(space, spaces.MultiBinary):
        inside = (act == 0) | (act == 1)
    elif isinstance(space, spaces.Box):
        inside = (act >= space.low) & (act <= space.high)  # False for NaN
    else:
        return
    if inside.all():
        return
    j = int(np.argmin(inside.reshape(len(act), -1).all(axis=1)))
    b, i = (int(x) for x in np.argwhere(sel)[j])
    raise ValueError(
        f"option {option!r} returned the action {np.asarray(act[j]).tolist()!r} for agent {i} of env copy {b}, "
        f"outside the env's action space {space}"
    )
