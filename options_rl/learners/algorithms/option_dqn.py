"""SB3's DQN on an option wrapper, with the semi-MDP target r + (1 - done) * gamma^k max Q'(s', o').

SB3's DQN discounts every transition by gamma; a transition of OptionWrapper is an option that
ran k primitive steps, and its value is discounted by gamma^k. `OptionReplayBuffer` (SB3's
`replay_buffer_class`) records each option's k from `info["option_duration"]` and hands DQN
`discounts` = gamma^k, which SB3's DQN uses in place of gamma. `OptionDQN` is DQN with that
buffer and the algorithm's own gamma passed to it, checked against the wrapper's (the
wrapper discounts the rewards inside an option with its gamma).
"""

from __future__ import annotations

from typing import Any

from stable_baselines3 import DQN

from options_rl.learners.data.option_buffer import OptionReplayBuffer
from options_rl.learners.data.prioritized import PrioritizedOptionReplayBuffer


class OptionDQN(DQN):
    """`DQN(policy, env, gamma=...)` whose targets discount each option by gamma^k.

    Args:
        policy: as SB3's DQN ("MlpPolicy", ...).
        env: an OptionWrapper (or a VecEnv of them); its gamma must equal `gamma`.
        gamma: the discount per primitive step.
        replay_buffer_kwargs: passed to OptionReplayBuffer (its gamma is this one).
        **kwargs: SB3 DQN's other arguments.
    """

    def __init__(
        self,
        policy: Any,
        env: Any,
        gamma: float = 0.99,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        buffer_kwargs = dict(replay_buffer_kwargs or {})
        if buffer_kwargs.get("gamma", gamma) != gamma:
            raise ValueError(
                f"OptionDQN: replay_buffer_kwargs gamma={buffer_kwargs['gamma']!r} differs from gamma={gamma!r}"
            )
        buffer_kwargs["gamma"] = gamma
        kwargs.setdefault("replay_buffer_class", OptionReplayBuffer)
        buffer_class = kwargs["replay_buffer_class"]
        if not isinstance(buffer_class, type) or not issubclass(buffer_class, OptionReplayBuffer):
            raise ValueError("OptionDQN: replay_buffer_class must be an OptionReplayBuffer (it records the durations)")
        if issubclass(buffer_class, PrioritizedOptionReplayBuffer):
            raise ValueError(
                "OptionDQN: replay_buffer_class=PrioritizedOptionReplayBuffer is the selectors' prioritized replay "
                "(SelectorConfig(replay='prioritized')); SB3's DQN neither weights its samples nor updates their "
                "priorities, so it is refused here: use OptionReplayBuffer"
            )
        super().__init__(policy, env, gamma=gamma, replay_buffer_kwargs=buffer_kwargs, **kwargs)
        wrapper_gammas = (
            set(self.env.get_attr("gamma")) if self.env is not None and self.env.has_attr("gamma") else set()
        )
        if wrapper_gammas and wrapper_gammas != {gamma}:
            raise ValueError(
                f"OptionDQN: gamma={gamma!r}, but the option wrapper discounts inside options by {sorted(wrapper_gammas)}: "
                "give both the same gamma"
            )
