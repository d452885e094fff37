"""The executor: the simulated world in Drake, the teachers, execution, and the CLI.

Poses follow Drake's monogram notation: `X_AB` is the pose of frame B in frame A,
`p_AB` the position of B's origin in A, `R_AB` the rotation. Frames used throughout:
W the world, which is the robot frame (origin on the floor under the humanoid's torso,
x forward towards the table, y to the robot's left, z up); T the table top; S the shelf
top; O an object; G a gripper's tool frame; C the overhead camera.

This is the only layer that imports pydrake.
"""

from pathlib import Path

__version__ = "0.1.0"

# The repository: models/, scenarios/ and the dataset cache sit next to executor/.
PROJECT_ROOT = Path(__file__).resolve().parent.parent
