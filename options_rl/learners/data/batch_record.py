"""BatchRecord: the raw records of one batch of episodes as the collector runs it (the options
each agent runs, every decision point that ended options, every team decision point, the
segments between points and the truncations the team's return bootstraps from), before
SemiMDPCollector turns them into typed transitions."""

from __future__ import annotations

import numpy as np

from options_rl.wrappers.decision_points import DecisionPoint


class BatchRecord:
    """The raw records of one batch of [B, N] agents (the runner's envs, or one block of them):
    the options the agents run (chosen where and when), per decision point that ended options
    (b, i, obs, option, return, duration, next obs, terminal), per team decision point (envs,
    joint obs, joint options, states), the team return [B] and primitive steps of the
    segment between two decision points, and the choices made at each point (`chosen`)."""

    def __init__(
        self, shape: tuple[int, int], obs_dim: int, gamma: float, team: bool, bootstrap_truncation: bool = True
    ) -> None:
        self.shape, self.gamma, self.team = shape, gamma, team
        self.bootstrap_truncation = bootstrap_truncation
        self.pending_obs = np.zeros((*shape, obs_dim), dtype=np.float32)
        self.pending_act = np.zeros(shape, dtype=np.int64)
        self.decisions: list[tuple[np.ndarray, ...]] = []
        self.team_points: list[tuple[np.ndarray, ...]] = []
        self.segments: list[tuple[np.ndarray, int]] = []
        self.chosen: list[np.ndarray] = []
        # Envs truncated at the end of a segment: (segment, envs [E], obs [E, N, D], the agents
        # still in the episode until then [E, N], states [E, S]): the team's return bootstraps there.
        self.truncations: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._truncated = np.zeros(shape[0], dtype=bool)
        self._open: tuple[np.ndarray, int] | None = None  # the segment since the last decision point

    def choose(
        self,
        obs: np.ndarray,
        needs_decision: np.ndarray,
        choices: np.ndarray,
        states: np.ndarray | None,
        alive: np.ndarray | None = None,
    ) -> None:
        """At a decision point: the agents that need one start choices [B, N] at obs [B, N, D]
        (a team point, with the envs' states [B, S] or None, and which agents are still in
        their episodes, alive [B, N] or None for all, where a mixer wants it)."""
        nd = needs_decision
        self.pending_obs[nd] = obs[nd]
        self.pending_act[nd] = choices[nd]
        self.chosen.append(choices[nd])
        if self.team:
            envs = np.flatnonzero(nd.any(axis=1))
            state = states[envs] if states is not None else np.zeros((len(envs), 1))
            here = np.ones((len(envs), nd.shape[1]), dtype=bool) if alive is None else alive[envs]
            self.team_points.append(
                (envs, self.pending_obs[envs].copy(), self.pending_act[envs].copy(), state, here, nd[envs].copy())
            )

    def advance(self, point: DecisionPoint, block: slice = slice(None), final_states: np.ndarray | None = None) -> bool:
        """Record the runner's step to `point` for this batch's envs (`block` of the runner's;
        `final_states` [B, S]: their global states at this step, where an env was truncated and
        a QMIX mixer needs them); returns whether options of these envs ended there, which makes
        it their decision point (else the step is part of a longer segment: another block's
        agents decided)."""
        ret = point.team_return[block]
        seg = self._open
        self._open = (ret, point.steps) if seg is None else (seg[0] + self.gamma ** seg[1] * ret, seg[1] + point.steps)
        ended = point.ended[block]
        if not ended.any() and not np.asarray(point.done[block]).all():
            return False
        # (the envs can also end after all their agents have left: the segment closes there)
        self.segments.append(self._open)
        self._open = None
        if self.team and self.bootstrap_truncation:
            self._note_truncations(point, block, ended, final_states)
        if not ended.any():
            return False
        b, i = np.nonzero(ended)
        terminal = point.agent_terminal[block][b, i]
        if not self.bootstrap_truncation:  # an agent that leaves here, by either end, bootstraps from nothing
            leaving = ~np.asarray(point.alive[block]) | np.asarray(point.done[block])[:, None]
            terminal = terminal | leaving[b, i]
        self.decisions.append(
            (
                b,
                i,
                self.pending_obs[b, i],
                self.pending_act[b, i],
                point.option_return[block][b, i],
                point.option_duration[block][b, i],
                point.next_obs[block][b, i],
                terminal,
            )
        )
        return True

    def _note_truncations(
        self, point: DecisionPoint, block: slice, ended: np.ndarray, final_states: np.ndarray | None
    ) -> None:
        """Keep what the team's bootstrap needs for envs truncated at this step: their final
        observations, the agents whose options the truncation ended, and their states."""
        newly = np.asarray(point.truncated[block]) & ~self._truncated
        if not newly.any():
            return
        self._truncated |= newly
        envs = np.flatnonzero(newly)
        staying = ended[envs] & ~np.asarray(point.agent_terminal[block])[envs]
        states = np.zeros((len(envs), 1)) if final_states is None else np.asarray(final_states)[envs]
        obs = np.asarray(point.next_obs[block])[envs]
        self.truncations.append((len(self.segments) - 1, envs, obs, staying, states))
