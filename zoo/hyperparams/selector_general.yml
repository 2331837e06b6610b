# The general selector preset: one configuration for every env of the standard suite (the
# rovers, Level-Based Foraging, mpe2's cooperative navigation and speaker-listener). Each env
# gives only its own budget (n_episodes), its env kwargs and how often it is tested; everything
# else is the `default` entry. It is the coordinated rover preset's recipe (QMIX on Monte Carlo
# team returns, an optimistic team value, committed and team exploration, above-median replay)
# with wider Q-networks, and the time limit taken as the task: an episode cut at the limit ends
# its returns, so an undecided team that runs out the clock is paid what it collected
# (bootstrapping through the limit, a phantom tail, hid that cost on LBF: 0.280 -> 0.468).
# A team that meets the observations of its last decision again changes one choice (the stall
# convention: on LBF a greedy team otherwise waits at two foods to the limit). Where the agents
# have at most 32 joint options (LBF, speaker-listener), one selector chooses for the whole team
# among them (team_choice: auto; centralised execution: it reads every agent's observation).
# Screened on training seed 0 of four envs against three other candidates, the stall
# convention and LBF 10x10's budget on LBF's seeds 0-1 (docs/results-pages/presets.md); checked
# on fresh seeds 10-14, LBF's on 20-24, LBF 10x10's budget on 30-34, team choice on 40-44
# (docs/results-pages/suite.md).
default:
  env_kwargs: {}
  n_episodes: 3000
  decision_mode: termination     # options end by their own termination (and the domain's events)
  break_stalls: true             # the stall convention (a no-op where observations hold the time)
  team_choice: auto              # jointly where there are at most 32 combinations, else per agent
  eval_every: 250
  n_eval_episodes: 200
  checkpoint_every: 1000
  test_every: 250                # tests on the held-out starts: the env steps to a score are read from them
  selector:
    hidden_sizes: [64]
    learning_rate: 0.0005
    loss: mse
    buffer_size: 50000
    batch_size: 64
    gamma: 1.0
    target: mc
    bootstrap_truncation: false  # the time limit is the task
    exploration_initial_eps: 0.05
    exploration_final_eps: 0.05
    exploration_fraction: 0.15   # the span of the committed and team exploration's halving
    n_parallel_episodes: 50
    updates_per_episode: 2
    learning_starts: 100
    replay: uniform
    mixer: qmix
    hysteretic_weight: 0.01
    above_median_replay: 0.25
    committed_exploration: 0.6
    committed_exploration_final: 0.3
    team_exploration: 0.3
    team_exploration_final: 0.15

MultiRover-v0:
  env_kwargs: {time_feature: true}
  n_episodes: 5000
  test_every: 500

Foraging-8x8-2p-2f-coop-v3:
  n_episodes: 3000

Foraging-10x10-3p-3f-v3:
  n_episodes: 9000               # three agents: its validation return climbs past 0.30 only after 5,000

mpe2.simple_spread_v3:parallel_env:
  env_kwargs: {N: 3, max_cycles: 25, continuous_actions: false}
  n_episodes: 3000
  test_every: 500

mpe2.simple_speaker_listener_v4:parallel_env:
  env_kwargs: {max_cycles: 25, continuous_actions: false}
  n_episodes: 6000
  test_every: 1000
