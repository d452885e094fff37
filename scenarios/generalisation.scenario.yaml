# The generalisation suite: the default world (the paper's humanoid, table, shelf and camera)
# with one more object (a blue pill bottle, so that blue comes in four kinds and pill bottles in two colours), the paper's
# T1-T5, and six new tasks over the same concepts (`grounded experiment generalisation`): the
# suite the learner's choice was chosen on, and every change to it measured on since
# (scenarios/heldout.scenario.yaml is one no rule was chosen on). T1 and T2 ground the
# library; every other task is learned with it. Units: m, rad (degrees
# where a key says so); poses in the robot frame W (x forward, y left, z up).
name: generalisation
description: >-
  Upper-torso humanoid at a 0.38 x 0.90 m table (top at 0.75 m) with a 12 cm shelf,
  four tea bags, three markers, two pill bottles and a book, seen by an overhead camera 1 m above the table.

plant_config:
  time_step: 0.002
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: lagged

floor_file: package://grounded_goals/furniture/floor.sdf

robot:
  file: package://grounded_goals/humanoid/humanoid.sdf
  base_frame: torso
  base_xyz: [0.0, 0.0, 0.0]
  arms: [left, right]
  # Arms hanging slightly behind the torso, fingers half open: out of the camera's view.
  home:
    left_shoulder_pitch: -0.25
    left_shoulder_roll: 0.12
    left_elbow: 0.25
    left_finger_1_joint: 0.02
    left_finger_2_joint: 0.02
    right_shoulder_pitch: -0.25
    right_shoulder_roll: 0.12
    right_elbow: 0.25
    right_finger_1_joint: 0.02
    right_finger_2_joint: 0.02

table:
  file: package://grounded_goals/furniture/table.sdf
  center_xy: [0.34, 0.0]
  top_z: 0.75
  size: [0.38, 0.90]

shelf:
  file: package://grounded_goals/furniture/shelf.sdf
  size: [0.20, 0.30]
  height: 0.12
  marker_center: [0.085, 0.0]
  marker_size: [0.02, 0.08]
  marker_colour: magenta
  x_range: [0.32, 0.36]
  y_range: [-0.05, 0.05]
  yaw_range_deg: [-20.0, 20.0]
  default_pose: [0.34, 0.0, 0.0]

# Straight down from 1 m above the table top: image top = far side (+x), image right =
# the robot's right (-y). 40 degrees vertically (about 52 horizontally) covers the top.
camera:
  name: overhead
  width: 640
  height: 480
  focal: !FovDegrees {y: 40.0}
  clipping_near: 0.05
  clipping_far: 5.0
  z_near: 0.1
  z_far: 3.0
  X_PB:
    base_frame: world
    translation: [0.34, 0.0, 1.75]
    rotation: !Rpy {deg: [180.0, 0.0, -90.0]}
  renderer_name: overhead_vtk
  # Headless VTK (EGL). A light from straight above plus four from 30 degrees above the
  # horizon, summing to 1 on up-facing surfaces (their colours render as specified, no
  # clipping of hue), so that the objects' sides are shaded, not black.
  renderer_class: !RenderEngineVtkParams
    backend: ""
    lights:
      - {type: directional, frame: world, intensity: 0.5, direction: [0.0, 0.0, -1.0]}
      - {type: directional, frame: world, intensity: 0.25, direction: [0.866, 0.0, -0.5]}
      - {type: directional, frame: world, intensity: 0.25, direction: [-0.866, 0.0, -0.5]}
      - {type: directional, frame: world, intensity: 0.25, direction: [0.0, 0.866, -0.5]}
      - {type: directional, frame: world, intensity: 0.25, direction: [0.0, -0.866, -0.5]}
  rgb: true
  depth: true
  label: true

# Saturated colours whose OpenCV hue (0-180) sits at the centre of one of 16 bins.
colours:
  red: [0.850, 0.263, 0.128]
  orange: [0.850, 0.534, 0.128]
  yellow: [0.850, 0.805, 0.128]
  green: [0.128, 0.850, 0.173]
  blue: [0.128, 0.444, 0.850]
  purple: [0.624, 0.128, 0.850]
  magenta: [0.950, 0.095, 0.570]

kinds:
  teabag: {shape: box, size: [0.075, 0.065, 0.02]}
  marker: {shape: cylinder_x, size: [0.135, 0.018, 0.018]}
  pill_bottle: {shape: cylinder_z, size: [0.042, 0.042, 0.075]}
  book: {shape: box, size: [0.13, 0.085, 0.025]}

objects:
  - {name: teabag_green_1, kind: teabag, colour: green, file: package://grounded_goals/objects/teabag_green.sdf}
  - {name: teabag_green_2, kind: teabag, colour: green, file: package://grounded_goals/objects/teabag_green.sdf}
  - {name: teabag_red, kind: teabag, colour: red, file: package://grounded_goals/objects/teabag_red.sdf}
  - {name: teabag_blue, kind: teabag, colour: blue, file: package://grounded_goals/objects/teabag_blue.sdf}
  - {name: marker_red, kind: marker, colour: red, file: package://grounded_goals/objects/marker_red.sdf}
  - {name: marker_blue, kind: marker, colour: blue, file: package://grounded_goals/objects/marker_blue.sdf}
  - {name: marker_green, kind: marker, colour: green, file: package://grounded_goals/objects/marker_green.sdf}
  - {name: pill_bottle_orange, kind: pill_bottle, colour: orange, file: package://grounded_goals/objects/pill_bottle_orange.sdf}
  - {name: book_blue, kind: book, colour: blue, file: package://grounded_goals/objects/book_blue.sdf}
  - {name: pill_bottle_blue, kind: pill_bottle, colour: blue, file: package://grounded_goals/objects/pill_bottle_blue.sdf}

# The paper's tasks. Empty kinds/colours = any. Table regions exclude the shelf's footprint.
tasks:
  T1:
    description: place markers on the shelf
    kinds: [marker]
    source: table
    target: shelf_top
  T2:
    description: place green tea bags on the right side of the table
    kinds: [teabag]
    colours: [green]
    source: table
    target: table_right
  T3:
    description: place green tea bags on the shelf
    kinds: [teabag]
    colours: [green]
    source: table
    target: shelf_top
    transfer_from: [T1, T2]
  T4:
    description: place tea bags on the right side of the table
    kinds: [teabag]
    source: table
    target: table_right
    transfer_from: [T1, T2]
  T5:
    description: place objects from the shelf to the left side of the table
    source: shelf
    target: table_left
    transfer_from: [T1, T2]

  # New tasks. What each tries: a kind no source task moved (T6, T11), a colour no source
  # task selected, over four kinds (T7), a source-target pair no task had (T7, T8, T11), any
  # object from X to Y (T8), two kinds at once (T9), a colour and a kind (T10).
  T6:
    description: place pill bottles on the shelf
    kinds: [pill_bottle]
    source: table
    target: shelf_top
    transfer_from: [T1, T2]
  T7:
    description: place blue objects on the left side of the table
    colours: [blue]
    source: table
    target: table_left
    transfer_from: [T1, T2]
  T8:
    description: place objects from the shelf on the right side of the table
    source: shelf
    target: table_right
    transfer_from: [T1, T2]
  T9:
    description: place markers and pill bottles on the right side of the table
    kinds: [marker, pill_bottle]
    source: table
    target: table_right
    transfer_from: [T1, T2]
  T10:
    description: place green markers on the right side of the table
    kinds: [marker]
    colours: [green]
    source: table
    target: table_right
    transfer_from: [T1, T2]
  T11:
    description: place books on the left side of the table
    kinds: [book]
    source: table
    target: table_left
    transfer_from: [T1, T2]

layout:
  shelf_share: 0.1
  object_clearance: 0.02
  table_margin: 0.02
  shelf_margin: 0.005
  shelf_clearance: 0.06   # the palm, 12 cm across the fingers, clears the shelf when grasping beside it
  region_margin: 0.02
  attempts_per_object: 300
  restarts: 50

# Faults injected on purpose, to see each one's defined outcome (none by default; every key
# is described in FaultSpec, executor/scenario.py). For example:
# faults:
#   pixel_noise: 4.0                    # Gaussian noise on each colour channel (0-255 levels)
#   depth_noise: 0.001                  # ... and on each depth value (m)
#   dropped_frame_rate: 0.1             # each captured frame is lost with this probability
#   dropped_frames: [3]                 # these captures are lost (1: a run's first)
#   finger_friction_scale: 0.0          # the finger pads' friction times this (0: grasps slip)
#   fill_target: true                   # a task's target region packed full of other objects
#   knocked_over: [pill_bottle_orange]  # lies on its side in every layout
