"""The speaker-listener domain's hooks for the zoo: the scripted team of `options-rl baselines`."""

from __future__ import annotations

from typing import Any

import numpy as np

from options_rl.envs.speaker_listener.controllers import goal_of, word_heard


class SpeakerListenerHooks:
    def scripted_teams(self, spec: Any, library: Any) -> dict[str, tuple[str, Any]]:
        """ "named_goal": the speaker says the goal's index, the listener goes to the landmark
        named (landmark 0 until it has heard a word), on the libraries of `train skills`
        (options speaker.say_<w> and listener.to_landmark_<k>)."""
        names = list(library.names)
        wanted = [f"speaker.say_{w}" for w in range(3)] + [f"listener.to_landmark_{k}" for k in range(3)]
        if not set(wanted) <= set(names):
            return {}
        say = np.array([names.index(f"speaker.say_{w}") for w in range(3)])
        go = np.array([names.index(f"listener.to_landmark_{k}") for k in range(3)])

        def choose(point: Any, runner: Any) -> np.ndarray:
            groups = runner.env.groups
            speaker = groups.group_index == groups.names.index("speaker")  # [N]
            obs = np.asarray(point.obs)
            named = go[np.maximum(word_heard(obs[..., :11]), 0)]
            return np.where(speaker, say[goal_of(obs[..., :3])], named).astype(np.int64)

        return {"named_goal": ("scripted: the speaker names the goal, the listener goes to the landmark named", choose)}


HOOKS = SpeakerListenerHooks()
