"""Order: the work nearest to a shoulder first, and after the first pass, the objects that
found no spot or grasp again while other objects have moved since they failed."""

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from executor.execution.state import Outcome
from executor.execution.tracks import Track

FloatArray = npt.NDArray[np.float64]

# After the first pass over the work, the objects that found no spot or grasp are tried
# again, at most this many more times, each while other objects moved since they failed.
RETRY_PASSES = 2


def nearest_first(work: list[Track], shoulders: dict[str, FloatArray]) -> list[Track]:
    """The work by the distance of each object from the nearer shoulder (stable)."""
    return sorted(work, key=lambda t: min(float(np.hypot(*(t.expected_xy - s))) for s in shoulders.values()))


def retry_queue(work: Sequence[Track], outcomes: dict[str, Outcome], runs: int) -> list[Track]:
    """The objects to try again: those that found no spot ("place") or grasp ("ik"), when
    plans have run since they failed (moving other objects may have made room)."""
    return [t for t in work if outcomes[t.id].stage in ("place", "ik") and outcomes[t.id].failed_after < runs]
