# Skill evolution (thesis Algorithm 1), one top-level key per env id (rl-baselines3-zoo style).
# Zoo-only keys: env_kwargs (RoverConfig fields), generations, envs_per_individual, ...
MultiRover-v0:
  env_kwargs: {}
  generations: 1000
  envs_per_individual: 8          # start states per individual per generation (shared by all)
  crowded_fraction: 0.25          # share of starts with the team crowded at a POI of another type
  inputs: own_type                # each skill reads its own type's four sensors (all_sensors: every sensor)
  fitness: nearest_poi            # eq. 8 held to the POI nearest each rover's start: a crowd leaves for one POI
  hidden_sizes: [16]
  option_max_steps: 10            # the selector's decision period
  validate_every: 10              # generations between validations of the elite
  n_validation_envs: 2048         # 512 of them crowded: on 512 (128 crowded) the best of many validations
                                  # passed skills that tested 0.948 from crowded starts
  reach_goal: 0.96                # quality gate: reach of the reachable rovers, whole-world and crowded starts each
                                  # (0.96 for a goal of 0.95: the best of many noisy validations tests lower)
  max_generations: 3000           # a skill under the goal after `generations` evolves on up to this
  restarts: 1                     # still under it: once more from a fresh population, the better attempt kept
  evolution:                      # options_rl.evolution.EvolutionConfig
    population_size: 50
    mutation_prob: 0.1
    mutation_sigma: 0.2
    n_elite: 1
    init_sigma: 2.0                 # large initial weights: the 1/d sensors are small far away
