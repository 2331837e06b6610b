"""The speaker-listener domain (mpe2 simple_speaker_listener_v4): two roles, one scripted
library each from `train skills`, the scripted team that names the goal, loaded through
`--skills speaker=...,listener=...`."""

from __future__ import annotations

from options_rl.envs.speaker_listener import DEFAULT_KWARGS, ENV_ID
from options_rl.envs.speaker_listener.controllers import goal_of, word_heard
from options_rl.wrappers import BatchedOptionRunner, VectorParallelEnv
from options_rl.zoo import train
from options_rl.zoo.domains.registry import EnvSpec
from options_rl.zoo.training.baselines import fixed_chooser, play


def test_the_roles_get_their_own_libraries_and_the_named_goal_team_beats_every_fixed_team(tmp_path, capsys):
    run = train.main(["skills", "--env", ENV_ID, "-f", str(tmp_path)])
    skills = capsys.readouterr().out.split("--skills ")[-1].strip()
    assert skills == f"speaker={run / 'speaker.npz'},listener={run / 'listener.npz'}"
    spec = EnvSpec(ENV_ID, DEFAULT_KWARGS)
    library = spec.load_library(skills)
    assert library.names == [f"speaker.say_{w}" for w in range(3)] + [f"listener.to_landmark_{k}" for k in range(3)]
    env = VectorParallelEnv([spec.make_parallel] * 30)
    runner = BatchedOptionRunner(env, library, decision_mode="fixed", period=5)
    point = runner.reset(seed=0)
    assert goal_of(point.obs[:, 0, :3]).shape == (30,) and (word_heard(point.obs[:, 1, :11]) == -1).all()
    _, choose = spec.scripted_teams(library)["named_goal"]
    named = play([runner], choose, seed=0)
    fixed = [play([runner], fixed_chooser([w, 3 + k]), seed=0).mean() for w in range(3) for k in range(3)]
    # a fixed listener reaches the goal on about a third of the starts; told the goal, on all
    assert named.mean() > max(fixed) + 5.0
