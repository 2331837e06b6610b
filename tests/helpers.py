"""What several test modules share: tiny zoo budgets, model and training-state comparison, a
stop at an episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from options_rl.learners import OptionSelectors

# Overrides that make a selector run take a second or two.
TINY_SETS = [
    "--set",
    "n_eval_episodes=20",
    "--set",
    "n_test_episodes=40",
    "--set",
    "selector.n_parallel_episodes=25",
    "--set",
    "selector.learning_starts=25",
]
TINY = ["--n-episodes", "100", "--set", "eval_every=50", "--set", "checkpoint_every=50", *TINY_SETS, "--no-progress"]


def same_models(a: Path, b: Path) -> None:
    """Assert that the model.zip of run folders a and b hold identical parameters."""
    _, pa = OptionSelectors.read_model(Path(a) / "model.zip")
    _, pb = OptionSelectors.read_model(Path(b) / "model.zip")
    assert pa.keys() == pb.keys()
    for key in pa:
        for name in pa[key]:
            np.testing.assert_array_equal(pa[key][name].numpy(), pb[key][name].numpy())


def signal_at(monkeypatch, episodes: int, signum: int) -> None:
    """Make every SelectorRun act as if `signum` arrived right after its evaluation at `episodes`."""
    from options_rl.zoo.training.selector_training import SelectorRun

    evaluate_now = SelectorRun.evaluate_now

    def evaluate_then_signal(self):
        result = evaluate_now(self)
        if self.model.episodes_done == episodes:
            self._request_stop(signum, None)  # what the SIGINT / SIGTERM handler does
        return result

    monkeypatch.setattr(SelectorRun, "evaluate_now", evaluate_then_signal)


def assert_same_training(a: OptionSelectors, b: OptionSelectors) -> None:
    """Assert that two models are in the same training state: counters, training rewards,
    parameters, targets, Adam state, every buffer field and the generator."""
    assert a.episode_rewards == b.episode_rewards
    assert (a.episodes_done, a.batches_done, a.updates_done) == (b.episodes_done, b.batches_done, b.updates_done)
    for pa, pb in zip(a.learner.parameters, b.learner.parameters):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    for pa, pb in zip(a.q_target.parameters(), b.q_target.parameters()):
        torch.testing.assert_close(pa, pb, rtol=0, atol=0)
    sa, sb = a.optimizer.state_dict()["state"], b.optimizer.state_dict()["state"]
    assert sa.keys() == sb.keys() and sa
    for k in sa:
        for name in ("step", "exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(sa[k][name], sb[k][name], rtol=0, atol=0)
    arrays_a, arrays_b = a.learner.buffer_arrays(), b.learner.buffer_arrays()
    assert arrays_a.keys() == arrays_b.keys()
    for k in arrays_a:
        np.testing.assert_array_equal(arrays_a[k], arrays_b[k])
    assert a.rng.bit_generator.state == b.rng.bit_generator.state


# The shipped coordinated selector's replay and optimism on QMIX: the variant the seed-batch and
# compact-checkpoint bit-identity tables share.
QMIX_ABOVE_MEDIAN = {
    "mixer": "qmix",
    "hysteretic_weight": 0.01,
    "committed_exploration": 0.6,
    "above_median_replay": 0.25,
}


def child_processes(pid: int) -> list[int]:
    """The live processes whose parent is `pid` (Linux's /proc)."""
    import os

    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:  # the process ended meanwhile
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out
