"""options-rl: hierarchical multi-agent RL with options.

options      Option (initiation, policy, termination), MLPPolicy, OptionLibrary (safe files)
wrappers     OptionWrapper (Gymnasium), ParallelOptionWrapper (PettingZoo), BatchedOptionRunner
evolution    neuroevolution of MLP populations, CCEA
learners     per-agent option selectors from SB3 parts (replay, PER, MC/SMDP, VDN/QMIX)
explain      decision boundaries, rerun rollout logging

This package imports no domain: a user brings an env (Gymnasium, PettingZoo, or the batched
protocol reset(seed) -> obs [B, N, D], step(actions [B, N, A]) -> obs, reward, terminated,
truncated, info) and a list of options.
"""

__version__ = "0.1.0"
