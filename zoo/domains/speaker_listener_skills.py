"""The option libraries of the speaker-listener domain (mpe2 simple_speaker_listener_v4), one
per role: the speaker's say_<w> (say word w) and the listener's to_landmark_<k> (drive to
landmark k), all scripted and 5 primitive steps long, so that both roles decide 5 times in a
25-step episode. Which word means which landmark is left to the selectors to agree on.

    options-rl train skills --env mpe2.simple_speaker_listener_v4:parallel_env
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces

from options_rl.envs.speaker_listener.controllers import N_LANDMARKS, N_WORDS, GoTo, Say
from options_rl.options import Option, OptionLibrary
from options_rl.wrappers import AgentGroups

OPTION_STEPS = 5


def build_skills(spec: Any, seed: int = 0, progress: bool = True) -> tuple[dict[str, OptionLibrary], str]:
    """({"speaker": library, "listener": library}, summary line); seed and progress are unused
    (the options are scripted)."""
    groups = AgentGroups.of_env(spec.make_parallel())
    if groups.names != ("speaker", "listener") or not isinstance(groups.action_spaces[1], spaces.Discrete):
        raise ValueError(
            f"the speaker-listener skills need the discrete speaker and listener roles, got {groups.describe()} "
            f"acting in {groups.action_spaces} (give --env-kwargs continuous_actions:false)"
        )
    options = {
        "speaker": [Option(Say(w), name=f"say_{w}", max_steps=OPTION_STEPS) for w in range(N_WORDS)],
        "listener": [Option(GoTo(k), name=f"to_landmark_{k}", max_steps=OPTION_STEPS) for k in range(N_LANDMARKS)],
    }
    libraries = {
        name: OptionLibrary(
            options[name],
            observation_space=groups.observation_spaces[g],
            action_space=groups.action_spaces[g],
            env_config=dict(spec.env_kwargs),
            training={"scripted": True, "seed": seed},
        )
        for g, name in enumerate(groups.names)
    }
    return (
        libraries,
        f"{N_WORDS} scripted say_<w> options for the speaker, {N_LANDMARKS} to_landmark_<k> for the listener",
    )
