"""The world: the scenario, its tasks and layouts, the Drake diagram and its camera.

The lowest room of the executor: it imports no other room (`tests/test_layering.py`).
"""
