"""Single-agent classics of the options literature, each an env, a list of options written as
plain functions of the observation, and a study of OptionDQN against flat DQN and random option
choice at equal env steps (`options-rl classics`)."""
