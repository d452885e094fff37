# Five simulated teachers, each with habits, as the paper's five subjects (Chao, Cakmak &
# Thomaz 2011, section III). bias: preferred spot in the target region's own frame
# scaled to [-1, 1] (first: depth, + = far from the robot; second: width, + = robot's left);
# spread: m; choice: which object they move; turn: how they set it down.
demonstrations_per_task: 8
satisfied_share: 0.3
teachers:
  # Like the paper's T2 teachers: moves the object that is farthest from the goal, neatly.
  - {name: ann, bias: [0.35, -0.25], spread: 0.045, choice: farthest, turn: square, yaw_noise_deg: 5.0, care: 0.03}
  # Grabs whichever qualifying object comes first, drops it roughly in the middle.
  - {name: ben, bias: [-0.2, 0.4], spread: 0.06, choice: random, turn: any, yaw_noise_deg: 30.0, care: 0.02}
  # Takes the object nearest the robot and keeps its orientation; likes the far side.
  - {name: cat, bias: [0.6, 0.1], spread: 0.05, choice: nearest, turn: keep, yaw_noise_deg: 10.0, care: 0.025}
  # Careful and central.
  - {name: dan, bias: [0.0, 0.0], spread: 0.05, choice: farthest, turn: keep, yaw_noise_deg: 8.0, care: 0.03}
  # Sloppy: wide spread, towards the near side, anywhere it fits.
  - {name: eve, bias: [-0.5, -0.4], spread: 0.07, choice: random, turn: any, yaw_noise_deg: 45.0, care: 0.01}
