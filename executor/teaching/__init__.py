"""Teaching: the simulated teachers, recording their demonstrations through the camera and
perception, learning a goal from them, the labels of grounded concepts, and the robot's
questions to its teacher (`asking`).

On the world (`executor.world`), beside execution: it imports neither execution nor motion
(`tests/test_layering.py`).
"""
