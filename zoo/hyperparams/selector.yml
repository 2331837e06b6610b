# Option selectors (thesis Algorithm 2), one top-level key per env id (rl-baselines3-zoo style).
# Zoo-only keys: env_kwargs, n_episodes, decision_mode, eval_every, n_eval_episodes, checkpoint_every;
# `selector` holds options_rl.learners.SelectorConfig. These are the thesis' settings.
MultiRover-v0:
  env_kwargs: {}
  n_episodes: 15000
  decision_mode: fixed           # fixed: all rovers choose every 10 steps; termination: on arrival/advance
  eval_every: 500                # episodes between greedy evaluations
  n_eval_episodes: 200
  checkpoint_every: 2500         # episodes between resumable checkpoints
  selector:
    hidden_sizes: [15]
    learning_rate: 0.001
    loss: mse
    buffer_size: 100000
    batch_size: 64
    gamma: 1.0
    target: mc
    exploration_initial_eps: 0.2
    exploration_final_eps: 0.05
    exploration_fraction: 0.5
    n_parallel_episodes: 50
    updates_per_episode: 1
    learning_starts: 100
    replay: uniform

# The particle-spread domain (mpe2's cooperative navigation): independent per-agent selectors
# over the library of `zoo.train skills --env mpe2.simple_spread_v3:parallel_env`, with committed
# exploration (an exploring agent holds one landmark's option, 0.6 -> 0 over the first half:
# it tries fixed assignments) and hysteresis 0.2 (a team-mate's exploration does not drag an
# agent's value down). Screened on training seeds 0-4 (0.45 -> about 0.81 normalised), confirmed
# on fresh seeds 500-509: normalised IQM 0.894 [0.805, 0.940] against 0.732 [0.539, 0.921]
# without them (docs/results/particle_committed.md); 0.826 at 3,000 on seeds 510-519, where
# training on to 6,000 episodes fell to 0.593 (docs/results/particle_budget.md): keep the budget.
mpe2.simple_spread_v3:parallel_env:
  env_kwargs: {N: 3, max_cycles: 25, continuous_actions: false}
  n_episodes: 3000
  decision_mode: fixed
  eval_every: 250
  n_eval_episodes: 200
  checkpoint_every: 1000
  selector:
    hidden_sizes: [64]
    learning_rate: 0.0003          # chosen on training seeds 0-1 (validation starts) among 1e-3, 3e-4
    buffer_size: 50000
    batch_size: 64
    gamma: 1.0
    target: mc
    bootstrap_truncation: false   # the 25 steps are the task (no time in the obs, gamma 1): a cut episode ends it
    exploration_initial_eps: 0.3
    exploration_final_eps: 0.02
    exploration_fraction: 0.5
    n_parallel_episodes: 50
    updates_per_episode: 1
    learning_starts: 100
    committed_exploration: 0.6
    committed_exploration_final: 0.0
    hysteretic_weight: 0.2

# The speaker-listener domain (mpe2's simple_speaker_listener_v4): two roles with different
# spaces, one library each (`train skills --env mpe2.simple_speaker_listener_v4:parallel_env`
# writes both; --skills speaker=PATH,listener=PATH), independent per-agent selectors. The
# settings are the particle-spread preset's, not tuned here.
mpe2.simple_speaker_listener_v4:parallel_env:
  env_kwargs: {max_cycles: 25, continuous_actions: false}
  n_episodes: 3000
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
    updates_per_episode: 1
    learning_starts: 100
