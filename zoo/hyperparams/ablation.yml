# Selector ablations: each variant is a set of overrides on zoo/hyperparams/selector.yml
# (the thesis' settings). Run with: python -m zoo.ablation --skills LIB --seeds 0-14
MultiRover-v0:
  thesis: {}
  thesis_term: {decision_mode: termination}
  prioritized: {selector: {replay: prioritized}}
  smdp_double: {selector: {target: smdp, double_q: true, gamma: 1.0}}
  time_feature: {env_kwargs: {time_feature: true}}
  hysteretic_committed: {selector: {hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2}}
  hysteretic_committed_term:
    decision_mode: termination
    selector: {hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2}
  hysteretic_committed_period5:
    decision_period: 5
    selector: {hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2}
  lenient: {selector: {lenient: true, leniency_k: 3.0, leniency_decay: 0.999, committed_exploration: 0.6, updates_per_episode: 2}}
  lenient_term:
    decision_mode: termination
    selector: {lenient: true, leniency_k: 3.0, leniency_decay: 0.999, committed_exploration: 0.6, updates_per_episode: 2}
  vdn: {selector: {mixer: vdn, hysteretic_weight: 0.2, updates_per_episode: 2}}
  vdn_term:
    decision_mode: termination
    selector: {mixer: vdn, hysteretic_weight: 0.2, updates_per_episode: 2}
  qmix: {selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2}}
  qmix_term:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2}
  vdn_term_team:
    decision_mode: termination
    selector: {mixer: vdn, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2}
  qmix_term_team:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2}
  # sample-efficiency levers on top of qmix_term_team (the coordinated selector), each alone
  coord_shared:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, parameter_sharing: full}
  coord_trunk:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, parameter_sharing: trunk}
  coord_fading:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, committed_exploration_final: 0.0, team_exploration_final: 0.0}
  coord_batch256:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, batch_size: 256}
  coord_updates4:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 4}
  coord_parallel25:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, n_parallel_episodes: 25}
  coord_eps_fast:  # epsilon reaches its final 0.05 at 15% of training (2,250 of 15k episodes), not 50%
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15}
  coord_buffer20k:  # a replay of the last 20,000 team decisions (about 1,100 episodes), not 100,000 (5,500)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, buffer_size: 20000}
  coord_lr3e-3:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, learning_rate: 0.003}
  coord_hysteretic01:  # more optimistic: errors where Q over-estimates weigh 0.1, not 0.2
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.1, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2}
  # the two that moved the jump from the 0.75 plateau earlier (coord_eps_fast, coord_buffer20k), together and pushed further
  coord_fast_small:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000}
  coord_faster_smaller:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.1, buffer_size: 10000}
  coord_fast_small_hysteretic01:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.1, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000}
  coord_fast_small_team05:  # more team-coordinated exploration (p 0.5): the split is what the plateau lacks
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.5, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000}
  coord_fast_small_halving:  # committed and team exploration halve (0.6 -> 0.3, 0.3 -> 0.15) with epsilon
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  # around coord_fast_small_halving, the best of the two above (5k IQM 0.950 on seeds 0-4)
  coord_halving_hysteretic01:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.1, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_quartering:  # committed and team exploration fall to a quarter (0.15, 0.075)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.15, team_exploration_final: 0.075}
  coord_halving_buffer10k:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 10000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_halving_eps10:  # epsilon and the exploration halving over 10% of training (1,500 episodes)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.1, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_halving_eps25:  # over 25% (3,750 episodes)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.25, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  # around coord_fast_small_halving: the replay ratio and batch (updates cost most of a seed's seconds), stronger early exploration
  coord_halving_u1_b128:  # one update per episode on batches of 128: the same decisions sampled, half the updates
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 1, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, batch_size: 128}
  coord_halving_u1:  # one update per episode, batches of 64
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 1, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_halving_team05:  # team exploration 0.5 -> 0.15
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.5, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_halving_eps03:  # epsilon 0.3 -> 0.05
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.3}
  coord_halving_hidden64:  # Q-networks with 64 hidden units (PyMARL's size), not the thesis' 15
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, hidden_sizes: [64]}
  coord_halving_u1_hidden64:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 1, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, hidden_sizes: [64]}
  coord_halving_u1_eps10:  # one update per episode, schedules over 10% of training
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 1, exploration_fraction: 0.1, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15}
  coord_halving_embed16:  # QMIX mixing embedding 16, not 32 (its hypernetworks cost most of an update)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, mixer_embed: 16}
  # team exploration timed by the decisions: a group draws its option where all rovers decide (the start, each advance of the sequence), and holds it to the next such point
  coord_halving_joint:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, team_exploration_timing: joint_decisions}
  coord_halving_u1_joint:
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 1, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, team_exploration_timing: joint_decisions}
  coord_halving_eps01:  # epsilon 0.1 -> 0.05: less unstructured noise (epsilon from 0.3 was worse)
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.1}
  coord_halving_eps005:  # epsilon 0.05 throughout: committed and team exploration alone explore
    decision_mode: termination
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05}
  coord_halving_eps005_time:  # and the fraction of the episode left observed (the fourth selector_coordinated.yml)
    decision_mode: termination
    env_kwargs: {time_feature: true}
    selector: {mixer: qmix, hysteretic_weight: 0.2, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05}
  coord_optimistic:  # and hysteresis 0.01, not 0.2: a team value that keeps the best joint outcome seen (the fifth selector_coordinated.yml)
    decision_mode: termination
    env_kwargs: {time_feature: true}
    selector: {mixer: qmix, hysteretic_weight: 0.01, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05}
  coord_above_median:  # and a quarter of each batch from the team decisions whose return beats the replay's median (= selector_coordinated.yml)
    decision_mode: termination
    env_kwargs: {time_feature: true}
    selector: {mixer: qmix, hysteretic_weight: 0.01, above_median_replay: 0.25, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05}
  coord_sub_team:  # and sub-team exploration: where every rover decides, the rovers that ran one option together hold a new one (screened, not adopted: docs/results-pages/task-suite.md)
    decision_mode: termination
    env_kwargs: {time_feature: true}
    selector: {mixer: qmix, hysteretic_weight: 0.01, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05, sub_team_exploration: 0.3, sub_team_exploration_final: 0.15}
  coord_optimistic_max20:  # and options that run up to 20 steps, not 10: a group reaches the next POI before it chooses again (screened, not adopted: docs/results-pages/task-suite.md)
    decision_mode: termination
    option_max_steps: 20
    env_kwargs: {time_feature: true}
    selector: {mixer: qmix, hysteretic_weight: 0.01, committed_exploration: 0.6, team_exploration: 0.3, updates_per_episode: 2, exploration_fraction: 0.15, buffer_size: 20000, committed_exploration_final: 0.3, team_exploration_final: 0.15, exploration_initial_eps: 0.05}
  # lambda-returns over option decisions, on the best independent learner
  hysteretic_committed_term_lambda:
    decision_mode: termination
    selector: {hysteretic_weight: 0.2, committed_exploration: 0.6, updates_per_episode: 2, target: lambda, td_lambda: 0.8}
