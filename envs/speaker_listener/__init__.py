"""The speaker-listener task of the maintained `mpe2` package (simple_speaker_listener_v4): two
roles with different spaces. The speaker sees the goal landmark's colour (3 values) and says one
of 3 words (Discrete(3)); the listener hears the word, sees the three landmarks (11 values) and
moves (Discrete(5)); both are paid minus the listener's squared distance to the goal at every
step. This package holds one scripted option library per role (options-rl train skills) and
the scripted team a reader compares with (the speaker names the goal, the listener goes to the
landmark named)."""

ENV_ID = "mpe2.simple_speaker_listener_v4:parallel_env"
DEFAULT_KWARGS = {"max_cycles": 25, "continuous_actions": False}

__all__ = ["DEFAULT_KWARGS", "ENV_ID"]
