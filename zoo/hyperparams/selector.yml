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
# exploration (an exploring agent holds one landmark's option, 0.6 -> 0 over the first 1,500
# episodes: it tries fixed assignments) and hysteresis 0.2 (a team-mate's exploration does not
# drag an agent's value down); 6,000 episodes with keep_best (the tests and model.zip are the
# networks of the best validation). Once exploration ends most seeds' validation falls from its
# peak (docs/results-pages/presets.md), while slow seeds peak only after 3,000 episodes: keeping
# the best-validated networks lets those train on without losing the others. Screened on
# training seeds 0-4 (0.809 -> 0.865 normalised; docs/results-pages/presets.md),
# confirmed on fresh seeds 520-529: normalised
# IQM 0.880 [0.739, 0.956] against 0.826 for the 3,000-episode preset before
# (docs/results-pages/presets.md; that preset: 0.894 on seeds 500-509, 0.826 on 510-519);
# on its twenty fresh seeds 520-539, 0.918 [0.833, 0.961] (docs/results/particle_preset_20_seeds.md).
# Hysteresis 0.5 screened better on seeds 0-4 (0.937 against 0.865) and level on 530-539
# (0.937 against 0.935; docs/results-pages/presets.md): not adopted.
mpe2.simple_spread_v3:parallel_env:
  env_kwargs: {N: 3, max_cycles: 25, continuous_actions: false}
  n_episodes: 6000
  decision_mode: fixed
  eval_every: 250
  n_eval_episodes: 200
  checkpoint_every: 1000
  keep_best: true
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
    exploration_fraction: 0.25      # epsilon 0.3 -> 0.02 and the committed exploration over the first 1,500 episodes
    n_parallel_episodes: 50
    updates_per_episode: 1
    learning_starts: 100
    committed_exploration: 0.6
    committed_exploration_final: 0.0
    hysteretic_weight: 0.2

# The speaker-listener domain (mpe2's simple_speaker_listener_v4): two roles with different
# spaces, one library each (`train skills --env mpe2.simple_speaker_listener_v4:parallel_env`
# writes both; --skills speaker=PATH,listener=PATH), independent per-agent selectors. The
# settings are the particle-spread preset's before its committed exploration, not tuned here.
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
