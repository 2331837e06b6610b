# The rover task suite: named layouts, each a set of RoverConfig overrides (env_kwargs).
# `skills: shared` reuses the default task's library (the change is one the skills never see:
# the order of the sequence, the time limit); `skills: own` trains a library for the task.
# Bounds: python -m zoo.task_suite --skills LIB (docs/results/tasks.md).
MultiRover-v0:
  default:
    description: the thesis' layout (8 rovers, coupling 3, types 0-1-2-3, 60 steps)
    skills: shared
    env_kwargs: {}
  reordered:
    description: the sequence 0-2-1-3, so each half of the team must cross the world once
    skills: shared
    env_kwargs: {sequence: [0, 2, 1, 3]}
  short_time:
    description: 45 steps instead of 60, so hand-offs must be quick
    skills: shared
    env_kwargs: {max_cycles: 45}
  twelve_rovers:
    description: 12 rovers with coupling 4 (three groups of four)
    skills: own
    env_kwargs: {n_rovers: 12, coupling: 4}
  five_types:
    description: a fifth POI type (at x = 0, y = +-8) and the sequence 0-1-2-3-4 in 80 steps
    skills: own
    env_kwargs:
      n_poi_types: 5
      poi_positions: [[-8, 4], [-20, -4], [8, 4], [20, -4], [-8, -4], [-20, 4], [8, -4], [20, 4], [0, 8], [0, -8]]
      poi_types: [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
      sequence: [0, 1, 2, 3, 4]
      max_cycles: 80
