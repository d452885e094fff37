"""Teaching: the simulated teachers, recording their demonstrations through the camera and
perception, learning a goal from them, and the labels of grounded concepts.

On the world (`executor.world`), beside execution: it imports neither execution nor motion
(`tests/test_layering.py`).
"""
