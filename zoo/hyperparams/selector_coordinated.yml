# The coordinated selector (coord_above_median of zoo/hyperparams/ablation.yml): termination-
# based decisions, QMIX over the global state with an optimistic hysteretic MC loss (errors
# where the team value over-estimates its return weigh 0.01: the value keeps the best outcome
# a joint choice has led to, so one group's rare success is not averaged away by the tries
# where a team-mate left), a quarter of each batch drawn from the team decisions whose return
# beats the replay's median (so those rare successes are replayed often enough to be learned
# before the ring drops them), committed and team-coordinated exploration that halve over the
# first 15% of training, a replay of the last 20,000 team decisions, and epsilon 0.05
# throughout (the structured exploration explores; more epsilon noise delays the split).
# Execution stays per rover, on its own Q-network. Each rover also observes the fraction of
# the episode left (time_feature; the skills do not read it).
# above_median_replay 0.25 was screened on short_time's training seeds 0-19, where it took the
# IQM at 5,000 episodes from 0.818 to 0.961 (0.5: 0.919), and checked on training seeds 0-4 of
# the other tasks (docs/results/screen_above_median*.md); fresh seeds:
# docs/results-pages/task-suite.md. Hysteresis 0.01 (it was 0.2) was screened the same way
# (docs/results/screen_optimism*.md). The earlier files: qmix_term_team (no schedules, a
# 100,000 replay), coord_fast_small_halving, coord_halving_eps005, coord_halving_eps005_time
# (hysteresis 0.2) and coord_optimistic (no above-median replay), all in ablation.yml.
MultiRover-v0:
  env_kwargs: {time_feature: true}
  n_episodes: 15000
  decision_mode: termination
  eval_every: 500
  n_eval_episodes: 200
  checkpoint_every: 2500
  selector:
    hidden_sizes: [15]
    learning_rate: 0.001
    loss: mse
    buffer_size: 20000
    batch_size: 64
    gamma: 1.0
    target: mc
    exploration_initial_eps: 0.05
    exploration_final_eps: 0.05
    exploration_fraction: 0.15     # the span of the committed and team exploration's halving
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

# The particle-spread domain: QMIX over mpe2's global state, per-agent execution.
mpe2.simple_spread_v3:parallel_env:
  env_kwargs: {N: 3, max_cycles: 25, continuous_actions: false}
  n_episodes: 3000
  decision_mode: fixed
  eval_every: 250
  n_eval_episodes: 200
  checkpoint_every: 1000
  selector:
    hidden_sizes: [64]
    learning_rate: 0.0003          # chosen on training seed 0 among 5 QMIX variants (lr, updates, hysteresis, embed)
    buffer_size: 50000
    batch_size: 64
    gamma: 1.0
    target: mc
    bootstrap_truncation: false   # the 25 steps are the task (no time in the obs, gamma 1): a cut episode ends it
    exploration_initial_eps: 0.3
    exploration_final_eps: 0.02
    exploration_fraction: 0.5
    n_parallel_episodes: 50
    updates_per_episode: 2
    learning_starts: 100
    mixer: qmix

# The speaker-listener domain: QMIX over mpe2's global state (both roles' observations), one
# library per role; the particle-spread preset's settings but 9,000 episodes (on training seeds
# 0-1 and their validation starts it went on improving from 3,000 to 9,000).
mpe2.simple_speaker_listener_v4:parallel_env:
  env_kwargs: {max_cycles: 25, continuous_actions: false}
  n_episodes: 9000
  decision_mode: fixed
  eval_every: 250
  n_eval_episodes: 200
  checkpoint_every: 1000
  selector:
    hidden_sizes: [64]
    learning_rate: 0.0003
    buffer_size: 50000
    batch_size: 64
    gamma: 1.0
    target: mc
    bootstrap_truncation: false   # the 25 steps are the task (no time in the obs, gamma 1)
    exploration_initial_eps: 0.3
    exploration_final_eps: 0.02
    exploration_fraction: 0.5
    n_parallel_episodes: 50
    updates_per_episode: 2
    learning_starts: 100
    mixer: qmix
