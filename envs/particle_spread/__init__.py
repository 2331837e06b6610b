"""The cooperative navigation task of the maintained `mpe2` package (simple_spread_v3): N agents
must cover N landmarks. This package holds what the options framework needs of it and that
mpe2 does not provide: scripted "go to landmark k" controllers, a single-agent view for
training an SB3 skill, and the scripted assignments used as a reference."""

ENV_ID = "mpe2.simple_spread_v3:parallel_env"
DEFAULT_KWARGS = {"N": 3, "max_cycles": 25, "continuous_actions": False}

__all__ = ["DEFAULT_KWARGS", "ENV_ID"]
