"""Grading an executed object: "clearly", "barely", "almost" or "failed", twice.

Against the learned goal, by the margin r = max over hE's models and components of
|v'_i| / tau_i: clearly r <= 0.75, barely 0.75 < r < 1, almost 1 <= r < 1.25, failed
r >= 1.25 or the object lost. Against the task's true predicate, by the signed distance d
of the object's footprint centre to the true region's boundary (positive inside):
clearly d >= 2 cm, barely 0 <= d < 2 cm, almost -2 cm < d < 0, failed otherwise.
"""

import dataclasses
import math

CLEARLY = "clearly"
BARELY = "barely"
ALMOST = "almost"
FAILED = "failed"
VERDICTS = (CLEARLY, BARELY, ALMOST, FAILED)
SUCCESSES = (CLEARLY, BARELY)


@dataclasses.dataclass(frozen=True)
class VerdictThresholds:
    """Where the verdicts change.

    Attributes:
        clearly_margin: r at or below which the learned verdict is clearly.
        almost_margin: r below which an object outside the model (r >= 1) is almost.
        clearly_distance: d (m) at or above which the true verdict is clearly.
        almost_distance: how far outside (m) the true verdict is still almost.
    """

    clearly_margin: float = 0.75
    almost_margin: float = 1.25
    clearly_distance: float = 0.02
    almost_distance: float = 0.02

    def __post_init__(self) -> None:
        if not 0.0 < self.clearly_margin < 1.0 < self.almost_margin:
            raise ValueError(
                f"margins must satisfy 0 < clearly_margin < 1 < almost_margin, got "
                f"{self.clearly_margin!r} and {self.almost_margin!r}"
            )
        if not (self.clearly_distance > 0 and self.almost_distance > 0):
            raise ValueError(
                f"distances must be > 0, got {self.clearly_distance!r} and {self.almost_distance!r}"
            )


def learned_verdict(margin: float | None, thresholds: VerdictThresholds = VerdictThresholds()) -> str:
    """The verdict against the learned goal; `margin` None means the object was lost."""
    if margin is None or math.isnan(margin) or margin >= thresholds.almost_margin:
        return FAILED
    if margin >= 1.0:
        return ALMOST
    return CLEARLY if margin <= thresholds.clearly_margin else BARELY


def true_verdict(signed_distance: float | None, thresholds: VerdictThresholds = VerdictThresholds()) -> str:
    """The verdict against the true predicate; `signed_distance` None means lost."""
    if signed_distance is None or math.isnan(signed_distance):
        return FAILED
    if signed_distance >= thresholds.clearly_distance:
        return CLEARLY
    if signed_distance >= 0.0:
        return BARELY
    return ALMOST if signed_distance > -thresholds.almost_distance else FAILED
