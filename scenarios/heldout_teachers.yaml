# Two simulated teachers for the held-out suite (scenarios/heldout.scenario.yaml), unlike the
# default five (scenarios/teachers.yaml) and the generalisation suite's two
# (scenarios/unusual_teachers.yaml). Measured once; no rule of the learner was chosen on
# them. Same keys as the default file.
demonstrations_per_task: 8
satisfied_share: 0.3
teachers:
  # Sets everything down at the target's near edge, on the robot's right, turned any way.
  - {name: edger, bias: [-0.9, -0.8], spread: 0.02, choice: nearest, turn: any, yaw_noise_deg: 60.0, care: 0.01}
  # Puts each object a little way past the middle of the far side, keeps its turn; takes the farthest first.
  - {name: reacher, bias: [0.7, 0.5], spread: 0.09, choice: farthest, turn: keep, yaw_noise_deg: 3.0, care: 0.04}
