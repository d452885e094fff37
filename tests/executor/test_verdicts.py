"""Verdict thresholds: the boundaries of clearly / barely / almost / failed."""

import pytest

from executor.execution.verdicts import VerdictThresholds, learned_verdict, true_verdict


@pytest.mark.parametrize(
    "margin, verdict",
    [(0.0, "clearly"), (0.75, "clearly"), (0.7501, "barely"), (0.999, "barely"), (1.0, "almost"),
     (1.2499, "almost"), (1.25, "failed"), (7.0, "failed"), (None, "failed"), (float("inf"), "failed")],
)
def test_learned_verdict(margin, verdict):
    assert learned_verdict(margin) == verdict


@pytest.mark.parametrize(
    "d, verdict",
    [(0.10, "clearly"), (0.02, "clearly"), (0.0199, "barely"), (0.0, "barely"), (-0.0001, "almost"),
     (-0.0199, "almost"), (-0.02, "failed"), (-1.0, "failed"), (None, "failed")],
)
def test_true_verdict(d, verdict):
    assert true_verdict(d) == verdict


def test_thresholds_are_parameters():
    strict = VerdictThresholds(clearly_margin=0.5, clearly_distance=0.05)
    assert learned_verdict(0.6, strict) == "barely" and true_verdict(0.03, strict) == "barely"
    with pytest.raises(ValueError, match="0 < clearly_margin < 1 < almost_margin"):
        VerdictThresholds(clearly_margin=1.1)
