"""The semi-MDP targets on the paths the rover domain never takes, against hand computations:
masks at terminal states (no option may start there), plain and double Q."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from options_rl.learners import SelectorConfig
from options_rl.learners.algorithms.independent import td_targets


class FixedQ(torch.nn.Module):
    """Q-values that do not depend on the observation: [G, M, D] -> [G, M, K]."""

    def __init__(self, values: list[float]) -> None:
        super().__init__()
        self.values = torch.tensor(values)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.values.expand(*x.shape[:-1], len(self.values))


def mask_from_first_entry(obs: np.ndarray) -> np.ndarray:
    """Option k may start where obs[..., 0] > k (obs[..., 0] = 0: none may, as at a terminal)."""
    return obs[..., :1] > np.arange(3)


@pytest.mark.parametrize("double_q", [False, True])
def test_a_masked_target_is_finite_where_no_option_may_start(double_q):
    # Four transitions of one agent: terminal with no allowed option, non-terminal with options
    # 0 and 1 allowed, one where all three are (gamma^k = 0.25, 0.5, 0.9), and a non-terminal one
    # where none may start (an agent that has left: nothing to bootstrap from, as PyMARL's zeros).
    batch = {
        "rewards": torch.tensor([[1.0, 0.5, 0.0, 0.2]]),
        "dones": torch.tensor([[1.0, 0.0, 0.0, 0.0]]),
        "discounts": torch.tensor([[0.25, 0.5, 0.9, 0.5]]),
        "next_observations": torch.tensor([[[0.0], [2.0], [3.0], [0.0]]]),
    }
    q_target = FixedQ([1.0, 3.0, 5.0])
    q_online = FixedQ([4.0, 2.0, 9.0]) if double_q else q_target
    config = SelectorConfig(target="smdp", double_q=double_q)
    got = td_targets(q_online, q_target, batch, config, mask_from_first_entry).numpy()
    # terminal: the reward alone; then the best allowed option (by the online net under double Q)
    best_second = 1.0 if double_q else 3.0  # online prefers option 0 among {0, 1}; target value 1
    expected = [1.0, 0.5 + 0.5 * best_second, 0.0 + 0.9 * 5.0, 0.2]
    np.testing.assert_allclose(got[0], expected)
    assert np.isfinite(got).all()


@pytest.mark.parametrize("batched", [False, True])
def test_committed_exploration_runs_with_epsilon_zero(library, batched):
    from options_rl.learners import OptionSelectors
    from options_rl.learners.seed_batch import SeedBatch
    from options_rl.options import OptionLibrary
    from options_rl.zoo.domains.registry import EnvSpec
    from options_rl.zoo.training.selector_settings import make_runner

    config = SelectorConfig(
        n_parallel_episodes=4,
        learning_starts=4,
        exploration_initial_eps=0.0,
        exploration_final_eps=0.0,
        committed_exploration=1.0,
    )
    runner = make_runner(EnvSpec("MultiRover-v0"), OptionLibrary.load(library), "fixed", 4)
    model = OptionSelectors(runner, config=config, seed=0)
    plans = []
    original = model.schedule.exploration_plan

    def spy(*args, **kwargs):
        plans.append(original(*args, **kwargs))
        return plans[-1]

    model.schedule.exploration_plan = spy  # type: ignore[method-assign]
    if batched:
        fused = make_runner(EnvSpec("MultiRover-v0"), OptionLibrary.load(library), "fixed", 4)
        SeedBatch([model], fused).learn(8)
    else:
        model.learn(8)
    assert len(plans) == 2 and all(p is not None for p in plans)


def test_predict_never_chooses_an_option_whose_initiation_set_excludes_the_state():
    from options_rl.learners import OptionSelectors
    from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
    from tests.tiny_parallel_envs import LineWorld, line_options

    runner = BatchedOptionRunner(VectorParallelEnv([lambda: LineWorld(starts=[0, 2])]), line_options())
    model = OptionSelectors(runner, config=SelectorConfig(n_parallel_episodes=1, learning_starts=1), seed=0)
    with torch.no_grad():  # make "left" (option 2) every agent's greedy favourite
        model.q_net.biases[-1][..., 2] += 100.0
    point = runner.reset(seed=0)
    chosen = model.predict(point.obs)
    allowed = runner.action_mask(point.obs)
    assert allowed[0, 0].tolist() == [True, True, False]  # agent 0 is at the start: "left" may not start
    assert chosen[0, 0] != 2 and chosen[0, 1] == 2
    runner.step(chosen)  # accepted by the runner
