# Search spaces for `python -m zoo.optimize`, one per learner preset (the hyperparameter yml it
# starts from). Keys are dotted paths into that yml's entry; each names a distribution:
#   {type: float, low, high, log?}  {type: int, low, high, log?}  {type: categorical, choices}
selector_coordinated:
  selector.learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  selector.batch_size: {type: categorical, choices: [32, 64, 128, 256]}
  selector.updates_per_episode: {type: float, low: 0.5, high: 4.0}
  selector.hysteretic_weight: {type: float, low: 0.005, high: 1.0, log: true}  # the shipped 0.01 inside it
  selector.committed_exploration: {type: float, low: 0.0, high: 0.9}
  selector.team_exploration: {type: float, low: 0.0, high: 0.7}
  selector.exploration_initial_eps: {type: float, low: 0.05, high: 0.5}
  selector.exploration_fraction: {type: float, low: 0.2, high: 0.9}
  selector.mixer_embed: {type: categorical, choices: [16, 32, 64]}
  decision_mode: {type: categorical, choices: [fixed, termination]}
selector:
  selector.learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  selector.batch_size: {type: categorical, choices: [32, 64, 128, 256]}
  selector.updates_per_episode: {type: float, low: 0.5, high: 4.0}
  selector.hysteretic_weight: {type: float, low: 0.005, high: 1.0, log: true}  # the coordinated preset's range
  selector.committed_exploration: {type: float, low: 0.0, high: 0.9}
  selector.exploration_initial_eps: {type: float, low: 0.05, high: 0.5}
  selector.exploration_fraction: {type: float, low: 0.2, high: 0.9}
  decision_mode: {type: categorical, choices: [fixed, termination]}
