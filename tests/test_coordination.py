"""Cooperative-game learners: hysteresis, leniency, VDN/QMIX mixing, coordinated exploration."""

import numpy as np
import pytest
import torch

from options_rl.envs.multi_rover import BatchedRoverCore, RoverConfig
from options_rl.learners import OptionSelectors, SelectorConfig
from options_rl.learners.algorithms.leniency import LeniencyTable
from options_rl.learners.networks.mixers import QMixer, VDNMixer, weighted_agent_sum
from options_rl.wrappers import BatchedOptionRunner
from tests.test_wrappers import rover_skills
from tests.tiny_envs import MatrixGame, index_options

# The climbing game (Claus & Boutilier 1998), scaled to [-1, 0.37]: the optimum (0, 0) sits beside
# the largest penalties, so averaging learners settle on a safe but poor joint action.
CLIMBING = np.array([[11.0, -30.0, 0.0], [-30.0, 7.0, 6.0], [0.0, 0.0, 5.0]]) / 30.0
GREEDY_OBS = np.ones((1, 2, 2), np.float32)


class StateMatrixGame(MatrixGame):
    """MatrixGame with a (constant) global state, for QMIX."""

    def state(self):
        return np.ones((self.n_envs, 3), dtype=np.float32)


def climbing(seed: int = 0, **overrides) -> OptionSelectors:
    runner = BatchedOptionRunner(StateMatrixGame(CLIMBING, n_envs=16), index_options(3))
    config = dict(
        n_parallel_episodes=16,
        learning_starts=16,
        batch_size=32,
        buffer_size=4000,
        exploration_initial_eps=1.0,
        exploration_final_eps=0.05,
        exploration_fraction=0.8,
        learning_rate=3e-3,
        updates_per_episode=0.5,
    )
    return OptionSelectors(runner, config=SelectorConfig(**{**config, **overrides}), seed=seed).learn(2000)


@pytest.mark.slow
def test_plain_independent_learners_miss_the_climbing_optimum():
    for seed in (0, 1, 2):  # a negative claim, so over several seeds
        assert climbing(seed).predict(GREEDY_OBS).tolist() != [[0, 0]]


@pytest.mark.parametrize(
    "variant",
    [
        pytest.param({"hysteretic_weight": 0.1}, marks=pytest.mark.slow),
        pytest.param({"lenient": True, "leniency_k": 3.0, "leniency_decay": 0.999}, marks=pytest.mark.slow),
        pytest.param({"mixer": "qmix", "hysteretic_weight": 0.05}, marks=pytest.mark.slow),
    ],
)
def test_cooperative_learners_find_the_climbing_optimum(variant):
    assert climbing(**variant).predict(GREEDY_OBS).tolist() == [[0, 0]]


def test_qmix_is_monotonic_in_every_agents_q():
    mixer = QMixer(n_agents=4, state_dim=5, embed_dim=8)
    state = torch.randn(64, 5)
    w1, w2 = mixer.mixing_weights(state)
    assert (w1 >= 0).all() and (w2 >= 0).all()
    q = torch.randn(64, 4, requires_grad=True)
    mixer(q, state).sum().backward()
    assert (q.grad >= 0).all()
    assert torch.allclose(VDNMixer()(q.detach(), None), q.detach().sum(dim=-1))


@pytest.mark.parametrize("n_agents, embed", [(8, 32), (3, 5), (12, 16), (12, 32), (20, 64)])
def test_weighted_agent_sum_gives_bmms_values_and_gradients_bit_for_bit(n_agents, embed):
    gen = torch.Generator().manual_seed(n_agents)
    q = torch.randn(300, n_agents, generator=gen)
    w1 = torch.rand(300, n_agents, embed, generator=gen)
    grad = torch.randn(300, embed, generator=gen)
    ours = [t.clone().requires_grad_() for t in (q, w1)]
    weighted_agent_sum(*ours).backward(grad)
    reference = [t.clone().requires_grad_() for t in (q, w1)]
    out = torch.bmm(reference[0].unsqueeze(1), reference[1]).squeeze(1)
    out.backward(grad)
    assert torch.equal(weighted_agent_sum(q, w1), out.detach())
    for mine, theirs in zip(ours, reference):
        assert torch.equal(mine.grad, theirs.grad)


def test_leniency_by_hand():
    table = LeniencyTable(n_agents=1, n_options=2, obs_dim=3, k=2.0, decay=0.5)
    obs = np.array([[0.1, 0.2, 0.3]])
    agents, options = np.array([0]), np.array([1])
    assert table.leniency(agents, obs, options)[0] == pytest.approx(1 - np.exp(-2.0))
    table.visit(agents, obs, options)
    table.visit(agents, obs, options)
    assert table.leniency(agents, obs, options)[0] == pytest.approx(1 - np.exp(-2.0 * 0.25))
    assert table.leniency(agents, obs, np.array([0]))[0] == pytest.approx(1 - np.exp(-2.0))  # other option untouched
    assert table.keys(obs + 0.01)[0] == table.keys(obs)[0]  # same bin


def test_lenient_loss_ignores_forgiven_negative_errors():
    runner = BatchedOptionRunner(MatrixGame([[0, 1], [1, 0]]), index_options(2))
    model = OptionSelectors(runner, config=SelectorConfig(lenient=True, leniency_k=50.0), seed=0)
    batch = {
        "observations": torch.ones(2, 2, 2),
        "actions": torch.zeros(2, 2, dtype=torch.int64),
        "rewards": torch.tensor([[10.0, -10.0], [10.0, -10.0]]),
        "weights": torch.ones(2, 2),
    }
    q = model.q_net(batch["observations"])[..., 0].detach()
    expected = ((batch["rewards"][:, 0] - q[:, 0]) ** 2 / 2).sum()  # the -10 targets are forgiven (leniency ~1)
    loss, _ = model.loss(batch)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)


def test_team_exploration_holds_one_option_across_a_group():
    runner = BatchedOptionRunner(BatchedRoverCore(RoverConfig(), n_envs=200), rover_skills())
    model = OptionSelectors(runner, config=SelectorConfig(team_exploration=1.0), seed=0)
    plan = model.schedule.exploration_plan(model.rng, (200, 8))
    for b in range(200):
        group = plan.explorer[b]
        assert group.sum() >= 2
        assert len(set(plan.option[b][group])) == 1 and len(set(plan.start[b][group])) == 1


def test_team_exploration_at_joint_decisions_draws_a_group_where_all_agents_decide():
    from options_rl.learners.acting.exploration import committed_plan, epsilon_greedy

    rng = np.random.default_rng(0)
    plan = committed_plan(rng, (300, 8), 4, 60, 0.0, 1.0, "joint_decisions")
    assert not plan.explorer.any()  # nothing is drawn before the episode runs
    q = np.zeros((300, 8, 4))
    q[..., 0] = 1.0  # greedy: option 0
    all_decide = np.ones((300, 8), dtype=bool)
    first = epsilon_greedy(q, 0.0, rng, plan, 0, None, all_decide)
    group, option = plan.team_group.copy(), plan.team_option.copy()
    assert (group.sum(axis=1) >= 2).all()  # p_team = 1: a group of 2..8 in every env
    assert (first == np.where(group, option[:, None], 0)).all()
    # Where only some agents decide, the group keeps holding its option.
    some = np.zeros((300, 8), dtype=bool)
    some[:, :3] = True
    again = epsilon_greedy(q, 0.0, rng, plan, 5, None, some)
    assert (plan.team_group == group).all() and (again == first).all()
    # The next point where all decide draws new groups.
    epsilon_greedy(q, 0.0, rng, plan, 9, None, all_decide)
    assert (plan.team_group != group).any()
    with pytest.raises(ValueError, match="deciding agents"):
        plan.holds(10)
    with pytest.raises(ValueError, match="team_exploration_timing='sometimes'"):
        SelectorConfig(team_exploration_timing="sometimes")


def test_shared_option_group_is_the_leaders_sub_team_by_hand():
    from options_rl.learners.acting.exploration import shared_option_group

    last = np.array([[0, 0, 1, 1, 1, 2, 2, 2], [3, 3, 3, 3, 3, 3, 3, 0], [0, 1, 2, 3, 0, 1, 2, 3]])
    group = shared_option_group(last, np.array([3, 7, 5]))
    assert group.astype(int).tolist() == [
        [0, 0, 1, 1, 1, 0, 0, 0],  # the leader ran option 1, with agents 2 and 4
        [0, 0, 0, 0, 0, 0, 0, 1],  # a sub-team of one
        [0, 1, 0, 0, 0, 1, 0, 0],
    ]


def test_sub_team_exploration_moves_agents_that_shared_an_option():
    from options_rl.learners.acting.exploration import committed_plan, epsilon_greedy

    rng = np.random.default_rng(3)
    plan = committed_plan(rng, (400, 8), 4, 60, 0.0, 0.0, "window", p_sub_team=1.0)
    q = np.zeros((400, 8, 4))
    q[:, :3, 1] = 1.0  # greedy: agents 0-2 choose option 1, the others option 0
    q[:, 3:, 0] = 1.0
    q[:200, 3:5, 2] = 2.0  # in half the envs agents 3-4 choose option 2
    all_decide = np.ones((400, 8), dtype=bool)
    first = epsilon_greedy(q, 0.0, rng, plan, 0, None, all_decide)
    assert not plan.team_group.any() and (first == q.argmax(-1)).all()  # nobody has chosen before the start
    chosen = epsilon_greedy(q, 0.0, rng, plan, 10, None, all_decide)
    group = plan.team_group
    for b in range(400):  # p = 1: every group is exactly the agents that had run one option together
        ran = first[b][group[b]]
        assert len(set(ran)) == 1 and (group[b] == (first[b] == ran[0])).all()
        assert (chosen[b][group[b]] == plan.team_option[b]).all()
        assert (chosen[b][~group[b]] == first[b][~group[b]]).all()
    sizes = set(group.sum(axis=1).tolist())
    assert sizes == {2, 3, 5}  # the three sub-teams of the first half, and 3 + 5 in the second half
    # Where only some agents decide, the sub-team keeps its option and no new one is drawn.
    some = np.zeros((400, 8), dtype=bool)
    some[:, :2] = True
    again = epsilon_greedy(q, 0.0, rng, plan, 13, None, some)
    assert (plan.team_group == group).all() and (again[some] == chosen[some]).all()


def test_sub_team_exploration_refuses_a_second_team_at_the_same_points():
    from options_rl.learners.acting.exploration import committed_plan

    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="p_sub_team=0.5 with team_timing='joint_decisions'"):
        committed_plan(rng, (4, 8), 4, 60, 0.0, 0.3, "joint_decisions", p_sub_team=0.5)
    with pytest.raises(ValueError, match="SelectorConfig.sub_team_exploration=0.3: .*joint_decisions"):
        SelectorConfig(team_exploration=0.3, team_exploration_timing="joint_decisions", sub_team_exploration=0.3)
    with pytest.raises(ValueError, match="sub_team_exploration_final"):
        SelectorConfig(sub_team_exploration_final=1.5)
    assert SelectorConfig(sub_team_exploration=0.3).needs_horizon
    assert committed_plan(rng, (4, 8), 4, 60, 0.0, 0.0, "window", p_sub_team=0.0) is None


def test_team_exploration_at_joint_decisions_draws_nothing_at_p_zero():
    from options_rl.learners.acting.exploration import committed_plan

    rng = np.random.default_rng(1)
    plan = committed_plan(rng, (50, 8), 4, 60, 0.5, 0.0, "joint_decisions")
    forced, option = plan.holds(3, np.ones((50, 8), dtype=bool), rng)
    assert (forced == plan.forced(3)).all() and (option == plan.option).all()


def test_mixers_train_and_save_on_the_rover_domain(tmp_path):
    for mixer in ("vdn", "qmix"):
        runner = BatchedOptionRunner(
            BatchedRoverCore(RoverConfig(), n_envs=8), rover_skills(), decision_mode="termination"
        )
        model = OptionSelectors(
            runner, config=SelectorConfig(mixer=mixer, n_parallel_episodes=8, learning_starts=8, batch_size=16), seed=0
        ).learn(24)
        assert model.updates_done > 0 and model.joint_buffer.size() > 24
        loaded = OptionSelectors.load(model.save(tmp_path / f"{mixer}.zip"), runner)
        state = torch.as_tensor(runner.env.state())
        q = torch.randn(8, 8)
        assert torch.allclose(model.mixer(q, state), loaded.mixer(q, state))


def test_mixers_refuse_lambda_targets_and_prioritized_replay():
    with pytest.raises(ValueError, match="mixer='qmix'.*target: mc or smdp"):
        SelectorConfig(mixer="qmix", target="lambda")
    with pytest.raises(ValueError, match="mixer='vdn'.*replay: uniform"):
        SelectorConfig(mixer="vdn", replay="prioritized")


def test_building_a_qmix_mixer_leaves_the_global_torch_rng_alone():
    from options_rl.learners.networks.mixers import QMixer

    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    a = QMixer(4, 5, generator=torch.Generator().manual_seed(0))
    assert torch.equal(torch.rand(3), expected)
    b = QMixer(4, 5, generator=torch.Generator().manual_seed(0))
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
