# Two simulated teachers unlike the default five (scenarios/teachers.yaml), for the
# generalisation suite: habits no rule of the learner was tuned on. Same keys as the
# default file.
demonstrations_per_task: 8
satisfied_share: 0.3
teachers:
  # Hugs the far left corner of the target, almost always the same spot, neatly squared.
  - {name: hugger, bias: [0.95, 0.95], spread: 0.004, choice: nearest, turn: square, yaw_noise_deg: 1.0, care: 0.005}
  # Anywhere in the target, turned any way: a spread as wide as the region.
  - {name: wide, bias: [0.0, 0.0], spread: 0.30, choice: random, turn: any, yaw_noise_deg: 90.0, care: 0.0}
