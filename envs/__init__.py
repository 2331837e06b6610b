"""Domains for options-rl. Knows nothing of `options_rl` or `zoo`."""
