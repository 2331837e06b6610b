# The coordinated selector (coord_fast_small_halving of zoo/hyperparams/ablation.yml, chosen
# on training seeds 0-4 among the sample-efficiency levers): termination-based decisions,
# QMIX over the global state with a hysteretic MC loss, committed and team-coordinated
# exploration that halve as epsilon falls (over the first 15% of training), and a replay of
# the last 20,000 team decisions. It was qmix_term_team (the same without the schedule and
# with a 100,000 replay) until the sample-efficiency round.
# Execution stays per rover, on its own Q-network.
MultiRover-v0:
  env_kwargs: {}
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
    exploration_initial_eps: 0.2
    exploration_final_eps: 0.05
    exploration_fraction: 0.15
    n_parallel_episodes: 50
    updates_per_episode: 2
    learning_starts: 100
    replay: uniform
    mixer: qmix
    hysteretic_weight: 0.2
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
    exploration_initial_eps: 0.3
    exploration_final_eps: 0.02
    exploration_fraction: 0.5
    n_parallel_episodes: 50
    updates_per_episode: 2
    learning_starts: 100
    mixer: qmix
