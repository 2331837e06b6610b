"""Property test: on random tiny semi-MDPs (options of random lengths, initiation sets, agents
that leave early by termination or truncation, episodes that end either way, several envs of
different lengths), the collector's and the learners' targets equal a plain-Python reference
written here from the definitions:

- SMDP row: r = sum_j gamma^j r_{t+j} over the option's k steps, discount gamma^k, terminal
  where the agent's task ended there; target r + (1 - terminal) gamma^k max_{o' allowed} Q(s', o');
- MC return: sum_j gamma^j r_{t+j} to the agent's end, + gamma^(T - t) V(s_T) where it was truncated;
- lambda-return: r + gamma^k ((1 - lam) V(s') + lam G'), G' the agent's next decision's, V(s')
  alone after its last decision where truncated, nothing where terminal;
- team return: sum_j gamma^j R_{t+j} (R the mean reward over the N agents) from every team
  decision point to the env's end, + gamma^(H - t) V_team(s_H, the agents still there) where
  truncated; the agents alive at the point, and the options then running.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from options_rl.learners import SelectorConfig
from options_rl.learners.acting.controller import MultiAgentController
from options_rl.learners.algorithms.independent import td_targets
from options_rl.learners.data.collector import SemiMDPCollector
from options_rl.options import Option, batched
from options_rl.wrappers import BatchedOptionRunner

T_MAX = 8


@dataclass
class Episodes:
    """Everything of B episodes fixed in advance (the actions change nothing): rewards [B, T, N],
    features [B, T + 1, N], env ends H [B] (terminated or truncated), each agent's last step
    leave [B, N] <= H (terminated or truncated where < H)."""

    rewards: np.ndarray
    features: np.ndarray
    horizon: np.ndarray
    end_terminated: np.ndarray
    leave: np.ndarray
    leave_terminated: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, n_envs: int, n_agents: int) -> Episodes:
        horizon = rng.integers(1, T_MAX + 1, n_envs)
        leave = np.minimum(rng.integers(1, T_MAX + 1, (n_envs, n_agents)), horizon[:, None])
        return cls(
            rewards=rng.choice([-1.0, 0.0, 0.5, 2.0], (n_envs, T_MAX, n_agents)),
            features=rng.random((n_envs, T_MAX + 1, n_agents)),
            horizon=horizon,
            end_terminated=rng.random(n_envs) < 0.5,
            leave=leave,
            leave_terminated=rng.random((n_envs, n_agents)) < 0.5,
        )

    def obs(self, b: int, i: int, s: int) -> np.ndarray:
        return np.array([s / 10, self.features[b, s, i]], np.float32)


class ScriptedEnv:
    """The batched protocol over fixed Episodes; an agent's reward at step s (1-based) is paid
    while it is in the episode (s <= its leave); agents leave after their step `leave`."""

    def __init__(self, episodes: Episodes) -> None:
        self.e = episodes
        self.n_envs, _, self.n_agents = episodes.rewards.shape
        self.obs_dim = 2

    def reset(self, seed=None, **kwargs) -> np.ndarray:
        self.s = 0
        self.alive = np.ones((self.n_envs, self.n_agents), bool)
        return self._obs()

    def _obs(self) -> np.ndarray:
        s = min(self.s, T_MAX)
        feature = self.e.features[:, s]
        return np.stack([np.full(feature.shape, self.s / 10), feature], -1).astype(np.float32)

    def step(self, actions):
        e, t = self.e, self.s
        self.s += 1
        s = self.s
        reward = np.where(self.alive, e.rewards[:, min(t, T_MAX - 1)], 0.0)
        ends = e.horizon == s
        leaving = self.alive & ((e.leave == s) | ends[:, None])
        terminations = leaving & np.where(ends[:, None], e.end_terminated[:, None], e.leave_terminated)
        self.alive = self.alive & ~leaving
        info = {"alive": self.alive.copy(), "terminations": terminations}
        return self._obs(), reward, ends & e.end_terminated, ends & ~e.end_terminated, info


class AtLeast:
    batched = True

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs)[..., 1] >= self.threshold


@batched
def no_op(obs: np.ndarray) -> np.ndarray:
    return np.zeros(len(obs))


def choose(b: int, i: int, s: int, allowed: list[int]) -> int:
    """The scripted choice of agent i of env b deciding at step s, among the allowed options."""
    return allowed[(7 * b + 3 * i + s) % len(allowed)]


def value(i, next_obs):
    """The agents' bootstrap values V_i(s') [M], for agents i [M] at next_obs [M, D]."""
    return 0.5 + np.asarray(i) + 3.0 * np.asarray(next_obs)[:, 1]


def team_value(obs, alive, states):
    """The team's value [E] at obs [E, N, D] with alive [E, N]."""
    return (np.asarray(obs)[..., 1] * alive).sum(axis=1) + 0.25


# ---------------------------------------------------------------------- the reference
def reference(e: Episodes, b: int, thresholds: list[float], max_steps: list[int], gamma: float):
    """Plain-Python bookkeeping of env b from the definitions: every option run (i, start s0,
    option, return, duration, end s1, terminal, last of the agent's), and the team points."""
    n = e.rewards.shape[2]
    horizon = int(e.horizon[b])
    runs = []
    decide_at = {i: [0] for i in range(n)}
    for i in range(n):
        s0 = 0
        end = int(e.leave[b, i])
        while True:
            feature = e.features[b, s0, i]
            allowed = [k for k, th in enumerate(thresholds) if feature >= th]
            k = choose(b, i, s0, allowed)
            s1 = min(s0 + max_steps[k], end)
            ret = sum(gamma ** (t - s0) * e.rewards[b, t, i] for t in range(s0, s1))
            last = s1 == end
            if last:
                terminal = bool(e.end_terminated[b]) if end == horizon else bool(e.leave_terminated[b, i])
            else:
                terminal = False
            runs.append(dict(i=i, s0=s0, option=k, ret=ret, dur=s1 - s0, s1=s1, terminal=terminal, last=last))
            if last:
                break
            s0 = s1
            decide_at[i].append(s0)
    points = sorted({s for times in decide_at.values() for s in times})
    team_reward = [
        np.mean([e.rewards[b, t, i] if t < e.leave[b, i] else 0.0 for i in range(n)]) for t in range(horizon)
    ]
    staying = np.array([e.leave[b, i] == horizon for i in range(n)])
    final_obs = np.stack([e.obs(b, i, horizon) for i in range(n)])
    tail = (
        0.0 if e.end_terminated[b] or not staying.any() else float(team_value(final_obs[None], staying[None], None)[0])
    )
    team = []
    for s in points:
        g = sum(gamma ** (t - s) * team_reward[t] for t in range(s, horizon)) + gamma ** (horizon - s) * tail
        running = [max((r for r in runs if r["i"] == i and r["s0"] <= s), key=lambda r: r["s0"]) for i in range(n)]
        team.append(
            dict(
                s=s,
                ret=g,
                alive=[bool(e.leave[b, i] > s) for i in range(n)],
                options=[r["option"] for r in running],
                obs=np.stack([e.obs(b, i, r["s0"]) for i, r in enumerate(running)]),
                deciding=[s in decide_at[i] for i in range(n)],
            )
        )
    # The step of each team point to the next one (the mixers' TD targets): the team's reward in
    # between, its steps, and the next point; after the last one, the truncated end where every
    # staying agent decides, or nothing (terminal).
    ends = [p["s"] for p in team[1:]] + [horizon]
    for p, s1, nxt in zip(team, ends, team[1:] + [None]):
        p["reward"] = sum(gamma ** (t - p["s"]) * team_reward[t] for t in range(p["s"], s1))
        p["steps"] = s1 - p["s"]
        if nxt is not None:
            p["next"] = dict(obs=nxt["obs"], options=nxt["options"], deciding=nxt["deciding"], alive=nxt["alive"])
        elif not e.end_terminated[b] and staying.any():
            p["next"] = dict(obs=final_obs, options=None, deciding=staying.tolist(), alive=staying.tolist())
        else:
            p["next"] = None
    return runs, team


def agent_returns(runs: list[dict], e: Episodes, b: int, gamma: float, target: str, lam: float) -> list[float]:
    """Each run's MC or lambda-return, from the definitions (runs of one env)."""
    out = []
    for r in runs:
        i, s0 = r["i"], r["s0"]
        mine = sorted((q for q in runs if q["i"] == i and q["s0"] >= s0), key=lambda q: q["s0"])
        if target == "mc":
            end = mine[-1]["s1"]
            g = sum(gamma ** (t - s0) * e.rewards[b, t, i] for t in range(s0, end))
            if not mine[-1]["terminal"]:
                g += gamma ** (end - s0) * float(value([i], e.obs(b, i, end)[None])[0])
            out.append(g)
        else:
            g_next = None
            for q in reversed(mine):
                v = float(value([i], e.obs(b, i, q["s1"])[None])[0])
                cont = 0.0 if q["terminal"] else (v if g_next is None else (1 - lam) * v + lam * g_next)
                g_next = q["ret"] + gamma ** q["dur"] * cont
            out.append(g_next)
    return out


# ---------------------------------------------------------------------- the property
def collect(e: Episodes, thresholds, max_steps, gamma, target, lam, team, monkeypatch):
    options = [
        Option(no_op, name=f"o{k}", max_steps=m, initiation=None if k == 0 else AtLeast(th))
        for k, (m, th) in enumerate(zip(max_steps, thresholds))
    ]
    runner = BatchedOptionRunner(ScriptedEnv(e), options, gamma=gamma, decision_mode="termination")

    def explore(self, obs, epsilon, rng, plan, t, mask, deciding):
        out = np.zeros(obs.shape[:2], np.int64)
        for b, i in zip(*np.nonzero(deciding)):
            allowed = [k for k in range(len(options)) if mask is None or mask[b, i, k]]
            out[b, i] = choose(int(b), int(i), int(t), allowed)
        return out

    monkeypatch.setattr(MultiAgentController, "explore", explore)
    controller = MultiAgentController(torch.nn.Identity())  # never asked for Q-values: explore is scripted
    collector = SemiMDPCollector(runner, gamma, target, team=team, team_state=False, td_lambda=lam)
    return collector.collect(controller, 0.0, np.random.default_rng(0), 0, None, value, team_value), runner


def rows_key(agent, obs, option):
    return (int(agent), round(float(obs[0]), 6), round(float(obs[1]), 9), int(option))


def check_smdp_targets(a, got, expected, e: Episodes, thresholds, gamma: float, runner) -> None:
    """The learner's SMDP target at the collected rows a (got: row index by key; expected: the
    reference's runs by key): r + (1 - terminal) gamma^k max over allowed Q(s', .)."""
    n_options = len(thresholds)
    q_fixed = np.array([1.0, -2.0, 4.0])[:n_options]

    class FixedQ(torch.nn.Module):
        def forward(self, x):
            return torch.as_tensor(q_fixed, dtype=torch.float32).expand(*x.shape[:-1], n_options)

    batch = {
        "rewards": torch.as_tensor(a.returns[None], dtype=torch.float32),
        "dones": torch.as_tensor(a.terminal[None], dtype=torch.float32),
        "discounts": torch.as_tensor((gamma**a.durations)[None], dtype=torch.float32),
        "next_observations": torch.as_tensor(a.next_observations[None]),
    }
    targets = td_targets(FixedQ(), FixedQ(), batch, SelectorConfig(target="smdp"), runner.action_mask).numpy()[0]
    for key, r in expected.items():
        m = got[key]
        feature = e.features[key[0], r["s1"], r["i"]]
        best = max(q for q, th in zip(q_fixed, thresholds) if feature >= th)
        want = r["ret"] + (0.0 if r["terminal"] else gamma ** r["dur"] * best)
        np.testing.assert_allclose(targets[m], want, rtol=1e-5, atol=1e-5)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**32 - 1),
    gamma=st.sampled_from([1.0, 0.9, 0.5]),
    lam=st.sampled_from([0.0, 0.5, 1.0]),
    shape=st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(1, 3)),
)
def test_targets_equal_the_reference_on_random_semi_mdps(monkeypatch, seed, gamma, lam, shape):
    n_envs, n_agents, n_options = shape
    rng = np.random.default_rng(seed)
    e = Episodes.draw(rng, n_envs, n_agents)
    thresholds = [-np.inf] + rng.uniform(0, 0.6, n_options - 1).tolist()  # option 0 may always start
    max_steps = rng.integers(1, 5, n_options).tolist()
    per_env = [reference(e, b, thresholds, max_steps, gamma) for b in range(n_envs)]

    smdp, runner = collect(e, thresholds, max_steps, gamma, "smdp", lam, False, monkeypatch)
    expected = {}
    for b, (runs, _) in enumerate(per_env):
        for r in runs:
            expected[(b,) + rows_key(r["i"], e.obs(b, r["i"], r["s0"]), r["option"])] = r
    assert len(smdp.agents) == len(expected)
    got = {}
    for m in range(len(smdp.agents)):
        a = smdp.agents
        b = int(
            np.argmin(
                [
                    abs(e.features[bb, round(float(a.observations[m][0]) * 10), a.agent[m]] - a.observations[m][1])
                    for bb in range(n_envs)
                ]
            )
        )
        got[(b,) + rows_key(a.agent[m], a.observations[m], a.options[m])] = m
    assert set(got) == set(expected)
    a = smdp.agents
    for key, r in expected.items():
        m = got[key]
        np.testing.assert_allclose(a.returns[m], r["ret"], rtol=1e-9, atol=1e-12)
        assert a.durations[m] == r["dur"] and bool(a.terminal[m]) == r["terminal"]
        np.testing.assert_allclose(a.next_observations[m], e.obs(key[0], r["i"], r["s1"]), rtol=1e-6)

    check_smdp_targets(a, got, expected, e, thresholds, gamma, runner)

    for target in ("mc", "lambda"):
        batch_t, _ = collect(e, thresholds, max_steps, gamma, target, lam, False, monkeypatch)
        want = {}
        for b, (runs, _) in enumerate(per_env):
            for r, g in zip(runs, agent_returns(runs, e, b, gamma, target, lam)):
                want[rows_key(r["i"], e.obs(b, r["i"], r["s0"]), r["option"]) + (b,)] = g
        at = batch_t.agents
        assert len(at) == len(want)
        for m in range(len(at)):
            candidates = [
                g for k, g in want.items() if k[:4] == rows_key(at.agent[m], at.observations[m], at.options[m])
            ]
            assert len(candidates) == 1, "rows of different envs look alike"
            np.testing.assert_allclose(at.returns[m], candidates[0], rtol=1e-9, atol=1e-9)

    team_batch, _ = collect(e, thresholds, max_steps, gamma, "mc", lam, True, monkeypatch)
    team = team_batch.team
    expected_points = [(b, p) for b, (_, points) in enumerate(per_env) for p in points]
    assert len(team) == len(expected_points)
    for b, p in expected_points:
        matches = [m for m in range(len(team)) if np.allclose(team.observations[m], p["obs"])]
        assert matches, f"no team point like env {b} at step {p['s']}"
        m = next(
            m for m in matches if team.alive[m].tolist() == p["alive"] and team.options[m].tolist() == p["options"]
        )
        np.testing.assert_allclose(team.returns[m], p["ret"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(team.rewards[m], p["reward"], rtol=1e-9, atol=1e-9)
        if p["next"] is None:
            assert team.terminal[m]
            continue
        assert not team.terminal[m] and team.durations[m] == p["steps"]
        nxt = p["next"]
        assert team.next_deciding[m].tolist() == nxt["deciding"] and team.next_alive[m].tolist() == nxt["alive"]
        np.testing.assert_allclose(team.next_observations[m], nxt["obs"], rtol=1e-6)
        going_on = ~np.asarray(nxt["deciding"])
        if nxt["options"] is not None:
            assert team.next_options[m][going_on].tolist() == np.asarray(nxt["options"])[going_on].tolist()
    check_team_td_targets(team_batch, expected_points, thresholds, gamma, runner)


def check_team_td_targets(batch, expected_points, thresholds, gamma: float, runner) -> None:
    """A VDN mixer's semi-MDP target at every stored team point: r + (1 - terminal) gamma^k sum
    over the next point's alive agents of max over allowed Q(s', .) for those that decide there,
    Q(s', running option) for those that go on."""
    from gymnasium import spaces

    from options_rl.learners.algorithms.learner_base import LearnerContext
    from options_rl.learners.algorithms.mixing import MixingLearner
    from options_rl.learners.networks.q_networks import StackedQNetwork

    n_options = len(thresholds)
    q_fixed = np.array([1.0, -2.0, 4.0])[:n_options]
    n_agents = batch.team.observations.shape[1]
    net = StackedQNetwork(n_agents, 2, n_options, hidden_sizes=())
    with torch.no_grad():
        net.weights[0].zero_()
        net.biases[0].copy_(torch.as_tensor(q_fixed, dtype=torch.float32).expand_as(net.biases[0]))
    config = SelectorConfig(mixer="vdn", target="smdp", gamma=gamma, buffer_size=1000)
    context = LearnerContext(
        config, net, net, spaces.Box(-np.inf, np.inf, (2,)), 1, np.random.default_rng(0),
        torch.Generator().manual_seed(0), 0, runner.action_mask, torch.device("cpu"),
    )  # fmt: skip
    learner = MixingLearner(context)
    learner.store(batch.agents, batch.team)
    team = batch.team
    targets = learner.team_targets(learner.batch_at(np.arange(len(team)))).numpy()
    for _, p in expected_points:
        m = next(
            m
            for m in range(len(team))
            if np.allclose(team.observations[m], p["obs"])
            and team.alive[m].tolist() == p["alive"]
            and team.options[m].tolist() == p["options"]
        )
        want = p["reward"]
        if p["next"] is not None:
            nxt, total = p["next"], 0.0
            for i in range(n_agents):
                if not nxt["alive"][i]:
                    continue
                if nxt["deciding"][i]:
                    allowed = [q for q, th in zip(q_fixed, thresholds) if nxt["obs"][i][1] >= th]
                    total += max(allowed) if allowed else 0.0
                else:
                    total += q_fixed[nxt["options"][i]]
            want += gamma ** p["steps"] * total
        np.testing.assert_allclose(targets[m], want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1])
def test_the_reference_itself_covers_the_paths(seed):
    # The draws reach what the property is about: truncated and terminated ends, agents that leave early.
    rng = np.random.default_rng(seed)
    draws = [Episodes.draw(rng, 3, 3) for _ in range(30)]
    assert any((d.leave < d.horizon[:, None]).any() for d in draws)
    assert any((~d.end_terminated).any() for d in draws) and any(d.end_terminated.any() for d in draws)
    assert any(((d.leave < d.horizon[:, None]) & ~d.leave_terminated).any() for d in draws)
