"""Experiments: evaluations on seeded scenes, the paper's experiment, the teach-execute
curve, the generalisation suite, the questions experiment, perception against ground
truth, the figures, the bench.

Above execution and teaching, below the commands (`tests/test_layering.py`).
"""
