"""The learners' shared parts against hand computations: gradient clipping per agent (and per
seed in a SeedBatch), the mixer and learner registries (a toy mixer and a toy learner
registered from this file), and the mixers' semi-MDP TD targets with their target mixer."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.algorithms.independent import IndependentLearner
from options_rl.learners.algorithms.learner_base import clip_grad_norms_
from options_rl.learners.algorithms.registry import LEARNERS, register_learner
from options_rl.learners.networks.mixers import MIXERS, MixerSpec, register_mixer
from options_rl.learners.seed_batch import SeedBatch
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from tests.helpers import assert_same_training
from tests.tiny_parallel_envs import LineWorld, line_options

LINE = dict(learning_starts=0, gamma=0.9, batch_size=8, n_parallel_episodes=2, buffer_size=500)


def line_runner(copies: int, gamma: float = 0.9) -> BatchedOptionRunner:
    fns = [lambda: LineWorld(n_agents=2, length=4, max_cycles=6)] * copies
    return BatchedOptionRunner(VectorParallelEnv(fns), line_options(max_steps=2), gamma=gamma)


# ---------------------------------------------------------------------- clipping
def test_each_group_is_clipped_to_the_norm_on_its_own():
    # Two parameters of 2 groups (rows): group 0's gradient has norm sqrt(9 + 16 + 144) = 13,
    # group 1's sqrt(0.09 + 0.16) = 0.5. With max_norm 1 only group 0 is scaled, by 1 / 13.
    w = torch.zeros(2, 2, requires_grad=True)
    b = torch.zeros(2, 1, requires_grad=True)
    w.grad = torch.tensor([[3.0, 4.0], [0.3, 0.4]])
    b.grad = torch.tensor([[12.0], [0.0]])
    norms = clip_grad_norms_([w, b], 2, 1.0)
    np.testing.assert_allclose(norms.numpy(), [13.0, 0.5])
    np.testing.assert_allclose(w.grad.numpy(), [[3 / 13, 4 / 13], [0.3, 0.4]], rtol=1e-6)
    np.testing.assert_allclose(b.grad.numpy(), [[12 / 13], [0.0]], rtol=1e-6)
    # one group: the norm of everything, as torch's clip_grad_norm_ (and SB3) computes it
    w.grad = torch.tensor([[3.0, 4.0], [0.3, 0.4]])
    b.grad = torch.tensor([[12.0], [0.0]])
    reference = [w.grad.clone(), b.grad.clone()]
    for g in reference:
        g.requires_grad_(False)
    clip_grad_norms_([w, b], 1, 1.0)
    total = float(torch.cat([g.flatten() for g in reference]).norm())
    np.testing.assert_allclose(w.grad.numpy(), reference[0].numpy() / (total + 1e-6), rtol=1e-6)
    # None: nothing computed, nothing clipped
    before = w.grad.clone()
    assert clip_grad_norms_([w, b], 1, None) is None
    assert torch.equal(w.grad, before)
    # a norm near the bound is summed exactly: 0.9995 * 13 is clipped, not left by the fast check
    w.grad = torch.tensor([[3.0, 4.0], [0.3, 0.4]])
    b.grad = torch.tensor([[12.0], [0.0]])
    clip_grad_norms_([w, b], 2, 13.0 * 0.9995)
    np.testing.assert_allclose(float(torch.cat([w.grad[0], b.grad[0]]).norm()), 13.0 * 0.9995, rtol=1e-6)


def test_an_independent_agent_is_clipped_on_its_own_gradient(monkeypatch):
    config = SelectorConfig(**LINE, max_grad_norm=0.05)
    model = OptionSelectors(line_runner(2), config=config, seed=0)
    seen: list[tuple[torch.Tensor, torch.Tensor]] = []
    import options_rl.learners.algorithms.seed_stack as seed_stack

    def recording(parameters, n_groups, max_norm):
        before = clip_grad_norms_(parameters, n_groups, 1e12)  # measured, far from any clipping
        clip_grad_norms_(parameters, n_groups, max_norm)
        seen.append((before, clip_grad_norms_(parameters, n_groups, 1e12)))
        return before

    monkeypatch.setattr(seed_stack, "clip_grad_norms_", recording)
    model.learn(8)
    assert seen, "no update was taken"
    for before, after in seen:
        assert before.shape == (2,)  # one norm per agent
        expected = torch.minimum(before, torch.tensor(0.05, dtype=torch.float64))
        np.testing.assert_allclose(after.numpy(), expected.numpy(), rtol=1e-5)
    assert any(bool((before > 0.05).any()) for before, _ in seen), "the test must clip somewhere"


@pytest.mark.determinism
@pytest.mark.parametrize("mixer", ["none", "qmix"])
def test_seeds_clipped_in_a_seed_batch_train_exactly_as_alone(mixer):
    config = SelectorConfig(**LINE, mixer=mixer, max_grad_norm=0.01)
    seeds = [0, 1, 2]
    alone = [OptionSelectors(line_runner(2), config=config, seed=s).learn(12) for s in seeds]
    batched = [OptionSelectors(line_runner(2), config=config, seed=s) for s in seeds]
    SeedBatch(batched, line_runner(2 * len(seeds))).learn(12)
    for a, b in zip(alone, batched):
        assert_same_training(a, b)
    unclipped = OptionSelectors(line_runner(2), config=SelectorConfig(**LINE, mixer=mixer), seed=0).learn(12)
    assert not torch.equal(unclipped.learner.parameters[0], alone[0].learner.parameters[0])


# ---------------------------------------------------------------------- registries
class WeightedSum(nn.Module):
    """Q_tot = sum_i softplus(w_i) Q_i: monotonic, with one learnable weight per agent."""

    def __init__(self, n_agents: int) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.zeros(n_agents))

    def forward(self, agent_qs: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        return (nn.functional.softplus(self.w) * agent_qs).sum(dim=-1)


@pytest.fixture
def weighted_sum():
    register_mixer("weighted_sum", lambda spec: WeightedSum(spec.n_agents))
    yield "weighted_sum"
    MIXERS.pop("weighted_sum")


@pytest.mark.parametrize("target", ["mc", "smdp"])
def test_a_mixer_registered_here_trains_saves_and_loads(weighted_sum, target, tmp_path):
    config = SelectorConfig(**LINE, mixer=weighted_sum, target=target, target_update_interval=3)
    model = OptionSelectors(line_runner(2), config=config, seed=0)
    assert isinstance(model.mixer, WeightedSum)
    model.learn(10)
    assert model.updates_done > 0 and not torch.equal(model.mixer.w, torch.zeros(2))
    loaded = OptionSelectors.load(model.save(tmp_path / "m.zip"), line_runner(2))
    assert torch.equal(loaded.mixer.w, model.mixer.w)
    with pytest.raises(ValueError, match="already registered"):
        register_mixer(weighted_sum, lambda spec: WeightedSum(spec.n_agents))


def test_an_unknown_mixer_or_learner_is_refused_by_name():
    with pytest.raises(ValueError, match=r"SelectorConfig.mixer='sum_of_squares'.*qmix"):
        SelectorConfig(mixer="sum_of_squares")
    with pytest.raises(ValueError, match=r"learner='mine' is not registered: one of \[.*'independent', 'mixing'"):
        OptionSelectors(line_runner(2), config=SelectorConfig(**LINE, learner="mine"), seed=0)
    with pytest.raises(ValueError, match="other than 'none'"):
        register_mixer("none", lambda spec: WeightedSum(spec.n_agents))
    with pytest.raises(TypeError, match="not a torch.nn.Module"):
        register_mixer("broken", lambda spec: 3)
        try:
            OptionSelectors(line_runner(2), config=SelectorConfig(**LINE, mixer="broken"), seed=0)
        finally:
            MIXERS.pop("broken")


class CountingLearner(IndependentLearner):
    """An independent learner that counts its train calls."""

    def train(self, progress_remaining: float) -> float | None:
        self.calls = getattr(self, "calls", 0) + 1
        return super().train(progress_remaining)


def test_a_learner_registered_here_is_the_one_that_trains():
    register_learner("counting", CountingLearner)
    try:
        model = OptionSelectors(line_runner(2), config=SelectorConfig(**LINE, learner="counting"), seed=0)
        model.learn(6)
        assert isinstance(model.learner, CountingLearner) and model.learner.calls == 6 and model.updates_done > 0
        with pytest.raises(ValueError, match="learner='counting'"):
            SeedBatch([model], line_runner(2))
    finally:
        LEARNERS.pop("counting")
    with pytest.raises(TypeError, match="lacks the Learner methods"):
        register_learner("nothing", object)


# ---------------------------------------------------------------------- TD mixers
def test_the_target_mixer_is_copied_every_target_update_interval():
    config = SelectorConfig(**LINE, mixer="qmix", target="smdp", target_update_interval=3)
    model = OptionSelectors(line_runner(2), config=config, seed=0)
    learner = model.learner
    copies = []
    for _ in range(7):
        model.learn(2, reset_num_episodes=False)
        same = all(torch.equal(a, b) for a, b in zip(learner.mixer.parameters(), learner.target_mixer.parameters()))
        same_q = all(torch.equal(a, b) for a, b in zip(model.q_net.parameters(), model.q_target.parameters()))
        assert same == same_q
        copies.append((model.updates_done, same))
    assert [u % 3 == 0 for u, _ in copies] == [s for _, s in copies]


def test_a_td_mixer_resumes_from_its_checkpoint_bit_identically(tmp_path):
    config = SelectorConfig(**LINE, mixer="qmix", target="smdp", target_update_interval=5, double_q=True)
    straight = OptionSelectors(line_runner(2), config=config, seed=4).learn(20)
    first = OptionSelectors(line_runner(2), config=config, seed=4).learn(10)
    first.save_checkpoint(tmp_path)
    resumed = OptionSelectors(line_runner(2), config=config, seed=4)
    resumed.load_checkpoint(tmp_path)
    resumed.learn(10, reset_num_episodes=False)
    assert_same_training(straight, resumed)
    for a, b in zip(straight.learner.target_mixer.parameters(), resumed.learner.target_mixer.parameters()):
        assert torch.equal(a, b)


def test_a_td_mixer_is_not_batched_over_seeds():
    config = SelectorConfig(**LINE, mixer="vdn", target="smdp")
    models = [OptionSelectors(line_runner(2), config=config, seed=s) for s in (0, 1)]
    with pytest.raises(ValueError, match="mixers with target='smdp' are not batched"):
        SeedBatch(models, line_runner(4))


def test_mixer_spec_carries_the_models_generator():
    seen = {}

    def factory(spec: MixerSpec) -> nn.Module:
        seen["spec"] = spec
        return WeightedSum(spec.n_agents)

    register_mixer("spy", factory)
    try:
        OptionSelectors(line_runner(2), config=SelectorConfig(**LINE, mixer="spy", mixer_embed=7), seed=3)
    finally:
        MIXERS.pop("spy")
    spec = seen["spec"]
    assert (spec.n_agents, spec.state_dim, spec.embed_dim) == (2, 1, 7)
    assert isinstance(spec.generator, torch.Generator)
