"""Execution: carrying out a learned goal in a scene, stage by stage, and what it reports.

On motion (`executor.motion`) and the world, beside teaching: it imports neither teaching
nor the experiments (`tests/test_layering.py`).
"""
