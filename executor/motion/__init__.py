"""Motion: the planning scene, key-pose IK, grasps, placements, paths and their timing.

Above the world (`executor.world`), below execution; it imports no room above it
(`tests/test_layering.py`).
"""
