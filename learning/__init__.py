"""The paper's goal learner (Chao, Cakmak & Thomaz 2011), in plain numpy/scipy.

- `learning.model.PerceptModel`: the PCA percept model (eq. 1-4).
- `learning.demonstration.analyse_demonstration`: B_delta, the C and E sets.
- `learning.goal.TaskGoal`: hC and hE.
- `learning.concepts.ConceptLibrary`: grounded concepts, their hierarchy and informativeness.
- `learning.learner.GoalLearner`: learning a goal, with a library or without (`paper=True`: eq. 5).
- `learning.choice`: the one model choice per percept and role (size principle, prequential).
- `learning.metrics`: coverage (Table I) and learning curves (Fig. 5).

It reads world states from any source and imports neither Drake nor OpenCV.
"""

from learning.concepts import Concept, ConceptLibrary
from learning.demonstration import DemonstrationAnalysis, analyse_demonstration, analyse_demonstrations
from learning.goal import CRITERION, EXPECTATION, GoalEvaluation, GoalTerm, TaskGoal
from learning.learner import CandidateScore, GoalLearner, NoUsableDemonstrationsError, Selection
from learning.metrics import LearningCurve, coverage, learning_curve, learning_curves_by_teacher
from learning.model import PerceptModel

__all__ = [
    "CRITERION",
    "EXPECTATION",
    "CandidateScore",
    "Concept",
    "ConceptLibrary",
    "DemonstrationAnalysis",
    "GoalEvaluation",
    "GoalLearner",
    "GoalTerm",
    "LearningCurve",
    "NoUsableDemonstrationsError",
    "PerceptModel",
    "Selection",
    "TaskGoal",
    "analyse_demonstration",
    "analyse_demonstrations",
    "coverage",
    "learning_curve",
    "learning_curves_by_teacher",
]
