"""Perception: the state types every layer shares, and the overhead-camera pipeline.

The state types (`perception.percepts`, `perception.state`, `perception.files`) are numpy
only, so the learner can use them without OpenCV. The image pipeline (OpenCV) lives in
its own modules and is imported by name where needed.
"""

from perception.files import DataFormatError
from perception.percepts import BASE_PERCEPTS, HUE_BINS, PerceptSet, PerceptSpec
from perception.state import Belief, Dataset, Demonstration, DroppedDemonstration, WorldState

__all__ = [
    "BASE_PERCEPTS",
    "HUE_BINS",
    "Belief",
    "DataFormatError",
    "Dataset",
    "Demonstration",
    "DroppedDemonstration",
    "PerceptSet",
    "PerceptSpec",
    "WorldState",
]
