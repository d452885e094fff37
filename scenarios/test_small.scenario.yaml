# A small, fast variant of the default world for tests: one object of each kind plus a
# second tea bag, and a 5 ms time step. Everything else comes from the default scenario.
base: default.scenario.yaml
name: test_small
description: The default world with five objects and a 5 ms time step, for fast checks.

plant_config:
  time_step: 0.005

objects:
  - {name: teabag_green, kind: teabag, colour: green, file: package://grounded_goals/objects/teabag_green.sdf}
  - {name: teabag_red, kind: teabag, colour: red, file: package://grounded_goals/objects/teabag_red.sdf}
  - {name: marker_blue, kind: marker, colour: blue, file: package://grounded_goals/objects/marker_blue.sdf}
  - {name: pill_bottle_orange, kind: pill_bottle, colour: orange, file: package://grounded_goals/objects/pill_bottle_orange.sdf}
  - {name: book_red, kind: book, colour: red, file: package://grounded_goals/objects/book_red.sdf}
