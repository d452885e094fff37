"""Coverage (Table I) on a hand-computed case; learning curves are seeded and shaped right."""

import numpy as np
import pytest

from learning import GoalLearner, coverage, learning_curve
from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
from learning.model import PerceptModel
from learning.synthetic import make_demonstrations
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, Demonstration, WorldState

PERCEPTS = PerceptSet([PerceptSpec("size", 1, 0.01), PerceptSpec("location", 1, 0.01)])


def _demo(size, x0, x1, i):
    other = Belief("o", {"size": [0.5], "location": [0.9]})
    start = WorldState((Belief("m", {"size": [size], "location": [x0]}), other))
    end = WorldState((Belief("m", {"size": [size], "location": [x1]}), other))
    return Demonstration(start, end, id=f"d{i}", task="T")


def test_coverage_hand_computed():
    # hC: size in (0.1 - 0.05, 0.1 + 0.05); hE: location in (0.5 - 0.25, 0.5 + 0.25).
    size = PerceptModel().fit([[0.08], [0.12]])  # mean 0.1, sigma 0.02, tau 0.05
    where = PerceptModel().fit([[0.4], [0.6]])  # mean 0.5, sigma 0.1, tau 0.25
    goal = TaskGoal("T", (GoalTerm("size", CRITERION, size),), (GoalTerm("location", EXPECTATION, where),))
    demos = [
        _demo(0.10, 0.0, 0.5, 0),  # both hold
        _demo(0.14, 0.0, 0.7, 1),  # both hold (0.04 < 0.05, 0.2 < 0.25)
        _demo(0.16, 0.0, 0.5, 2),  # the object does not meet hC
        _demo(0.10, 0.0, 0.76, 3),  # it ends outside hE
    ]
    learner = GoalLearner(percepts=PERCEPTS)
    assert coverage(goal, demos, learner=learner) == pytest.approx(0.5)
    still = Demonstration(demos[0].start, demos[0].start, id="still")
    assert coverage(goal, demos + [still], learner=learner) == pytest.approx(0.5)  # rejected: not counted


def test_learning_curve_is_seeded_and_shaped():
    demos = make_demonstrations("T2", n=4, teachers=3, seed=5)
    a = learning_curve(demos, orderings=6, seed=3)
    b = learning_curve(demos, orderings=6, seed=3)
    c = learning_curve(demos, orderings=6, seed=4)
    assert np.array_equal(a.per_ordering, b.per_ordering)
    assert not np.array_equal(a.per_ordering, c.per_ordering)
    assert a.n.tolist() == list(range(1, 13)) and a.per_ordering.shape == (6, 12)
    assert np.all((a.coverage >= 0) & (a.coverage <= 1))
    # Learning from all the data covers exactly what the full fit covers, whatever the order.
    full = coverage(GoalLearner().fit(demos).goal_, demos)
    assert np.allclose(a.per_ordering[:, -1], full)
    assert a.to_json()["n"] == a.n.tolist()
    picked = learning_curve(demos, orderings=2, n_values=[1, 5, 12])
    assert picked.n.tolist() == [1, 5, 12]
    with pytest.raises(ValueError, match=r"n_values must lie in \[1, 12\]"):
        learning_curve(demos, n_values=[0, 13])
    with pytest.raises(ValueError, match="orderings=0"):
        learning_curve(demos, orderings=0)
