"""Percept specifications: what a percept is called, its dimension and its noise threshold.

A percept p_j has an m_j-dimensional value and an activation in [0, 1] (docs/design.md §2). Base
percepts are continuous with activation 1; grounded percepts (binary value, graded
activation) are created by learning and refer back to the base percept they came from.
"""

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

CONTINUOUS = "continuous"
GROUNDED = "grounded"
_KINDS = (CONTINUOUS, GROUNDED)


@dataclasses.dataclass(frozen=True)
class PerceptSpec:
    """One percept's name, value dimension and noise threshold.

    Attributes:
        name: identifier used in world states and concept libraries.
        dim: the value's dimension m_j.
        eps: noise threshold eps_j: a value changed when ||v(tE) - v(tS)|| > eps (same units
            as the value).
        kind: "continuous" for base percepts, "grounded" for learned ones.
        description: what the value means, for people.
    """

    name: str
    dim: int
    eps: float
    kind: str = CONTINUOUS
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f"percept name={self.name!r} must be a non-empty string")
        if not isinstance(self.dim, int) or isinstance(self.dim, bool) or self.dim < 1:
            raise ValueError(f"percept {self.name!r}: dim={self.dim!r} must be an integer >= 1")
        if not (isinstance(self.eps, (int, float)) and math.isfinite(self.eps) and self.eps > 0):
            raise ValueError(f"percept {self.name!r}: eps={self.eps!r} must be a finite number > 0")
        if self.kind not in _KINDS:
            raise ValueError(f"percept {self.name!r}: kind={self.kind!r} must be one of {_KINDS}")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class PerceptSet(Mapping[str, PerceptSpec]):
    """An ordered, immutable set of percept specifications, looked up by name."""

    def __init__(self, specs: Iterable[PerceptSpec]) -> None:
        self._specs: dict[str, PerceptSpec] = {}
        for spec in specs:
            if spec.name in self._specs:
                raise ValueError(f"percept {spec.name!r} is defined twice")
            self._specs[spec.name] = spec
        if not self._specs:
            raise ValueError("a percept set needs at least one percept")

    def __getitem__(self, name: str) -> PerceptSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(
                f"unknown percept {name!r}; known percepts: {', '.join(self._specs)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PerceptSet) and list(self._specs.values()) == list(
            other._specs.values()
        )

    def __hash__(self) -> int:
        return hash(tuple(self._specs.values()))

    def __repr__(self) -> str:
        inner = ", ".join(f"{s.name}[{s.dim}]" for s in self._specs.values())
        return f"PerceptSet({inner})"

    @property
    def fingerprint(self) -> str:
        """A short digest of names, dimensions and thresholds: files made with another
        percept set are recognised by it."""
        text = json.dumps(self.to_json(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def to_json(self) -> list[dict[str, Any]]:
        return [spec.to_json() for spec in self._specs.values()]

    @classmethod
    def from_json(cls, data: Any, *, where: str = "percepts") -> "PerceptSet":
        from perception.files import DataFormatError  # local: files imports this module

        if not isinstance(data, list) or not data:
            raise DataFormatError(where, f"expected a non-empty list of percepts, got {data!r:.80}")
        specs = []
        for i, item in enumerate(data):
            if not isinstance(item, dict):
                raise DataFormatError(f"{where}[{i}]", f"expected an object, got {item!r:.80}")
            unknown = set(item) - {f.name for f in dataclasses.fields(PerceptSpec)}
            if unknown:
                raise DataFormatError(f"{where}[{i}]", f"unknown keys {sorted(unknown)}")
            for key in ("name", "dim", "eps"):
                if key not in item:
                    raise DataFormatError(f"{where}[{i}].{key}", "missing field")
            try:
                specs.append(PerceptSpec(**item))
            except (TypeError, ValueError) as err:
                raise DataFormatError(f"{where}[{i}]", str(err)) from None
        try:
            return cls(specs)
        except ValueError as err:
            raise DataFormatError(where, str(err)) from None


HUE_BINS = 16

# The seven base percepts of the tabletop experiment (docs/design.md §2). The thresholds are the
# perception noise measured on rendered scenes (`grounded perception-report`, with camera
# noise), with headroom: a value that moves by less than eps is noise, not a change. An
# unmoved pill bottle's corner count moved by 2 under camera noise; a marker's area by up
# to 6 cm^2 from pose to pose.
BASE_PERCEPTS = PerceptSet(
    [
        PerceptSpec("width", 1, 0.008, description="minor axis of the blob's best-fitting ellipse (m)"),
        PerceptSpec("height", 1, 0.008, description="major axis of the blob's best-fitting ellipse (m)"),
        PerceptSpec("corners", 1, 2.0, description="vertex count of the simplified polygon contour"),
        PerceptSpec("area", 1, 0.001, description="area of the simplified polygon (m^2)"),
        PerceptSpec("hue", HUE_BINS, 0.2, description=f"normalised {HUE_BINS}-bin hue histogram of the blob"),
        PerceptSpec("location", 2, 0.02, description="(x, y) on the table plane, robot frame (m)"),
        PerceptSpec("shelf_location", 2, 0.02, description="(x, y) in the shelf's frame (m)"),
    ]
)
