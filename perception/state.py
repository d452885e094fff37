"""The state types every layer shares: belief, world state, demonstration, dataset.

A belief is one object's activated percepts; a world state W(t) is a snapshot of all
beliefs; a demonstration d_n = {W(tS_n), W(tE_n)} (docs/design.md §2). These types are plain numpy
and know nothing of where the data came from: our simulated camera, or a real robot.

Files use JSON with a format name and version. Loading validates everything and raises
`DataFormatError` naming the file, the field and the problem.
"""

import dataclasses
import os
import types
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from perception.files import (
    DataFormatError,
    check_keys,
    check_number,
    check_str,
    check_vector,
    read_json,
    write_json_atomic,
)
from perception.percepts import BASE_PERCEPTS, PerceptSet

DATASET_FORMAT = "grounded-goals.dataset"
DATASET_VERSION = 1


class GroundedPercept(Protocol):
    """What perception needs of a grounded percept (a learned concept) to evaluate it."""

    id: str
    base_percept: str

    def evaluate(self, value: npt.NDArray[np.float64]) -> tuple[int, float]:
        """Binary value M(v) and graded activation a'(v) of a base-percept value."""
        ...


def _frozen_array(value: Any) -> npt.NDArray[np.float64]:
    arr = np.array(value, dtype=np.float64, copy=True).reshape(-1)
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Belief:
    """One perceived object.

    Attributes:
        id: identifier of the belief within its world state (not a ground-truth name).
        values: base-percept values by percept name, each a read-only float vector.
        grounded: evaluated grounded percepts by concept id: (value M(v), activation a').
        centroid_px: blob centroid in the image (u, v) in pixels, when seen by a camera.
        axis_angle: orientation of the blob's major axis on the table plane, robot frame
            (radians, in (-pi/2, pi/2]); execution grasps across it.
        top_height: height of the object's top above the table plane from depth (m).
        merged: the blob holds objects that touch and could not be split; its percepts are
            not those of one object.
        truth: the simulator's name of the object this belief was matched to. Ground truth
            for evaluation only; the learner never reads it.
    """

    id: str
    values: Mapping[str, npt.NDArray[np.float64]]
    grounded: Mapping[str, tuple[int, float]] = dataclasses.field(default_factory=dict)
    centroid_px: tuple[float, float] | None = None
    axis_angle: float | None = None
    top_height: float | None = None
    merged: bool = False
    truth: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "values", types.MappingProxyType({k: _frozen_array(v) for k, v in self.values.items()})
        )
        object.__setattr__(
            self,
            "grounded",
            types.MappingProxyType({k: (int(v), float(a)) for k, (v, a) in self.grounded.items()}),
        )

    def __getitem__(self, percept: str) -> npt.NDArray[np.float64]:
        return self.values[percept]

    def replace(self, **changes: Any) -> "Belief":
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"id": self.id, "values": {k: v.tolist() for k, v in self.values.items()}}
        if self.grounded:
            out["grounded"] = {k: [v, a] for k, (v, a) in self.grounded.items()}
        for key in ("centroid_px", "axis_angle", "top_height", "truth"):
            value = getattr(self, key)
            if value is not None:
                out[key] = list(value) if key == "centroid_px" else value
        if self.merged:
            out["merged"] = True
        return out

    @classmethod
    def from_json(cls, data: Any, percepts: PerceptSet, *, where: str = "belief") -> "Belief":
        check_keys(
            data,
            where,
            required=("id", "values"),
            optional=("grounded", "centroid_px", "axis_angle", "top_height", "merged", "truth"),
        )
        values_data = data["values"]
        if not isinstance(values_data, dict):
            raise DataFormatError(f"{where}.values", "expected an object of percept values")
        values = {}
        for name, value in values_data.items():
            if name not in percepts:
                raise DataFormatError(
                    f"{where}.values.{name}",
                    f"unknown percept; this file's percepts are {', '.join(percepts)}",
                )
            values[name] = check_vector(value, f"{where}.values.{name}", dim=percepts[name].dim)
        grounded = {}
        grounded_data = data.get("grounded", {})
        if not isinstance(grounded_data, dict):
            raise DataFormatError(f"{where}.grounded", "expected an object of concept id: [value, activation]")
        for cid, pair in grounded_data.items():
            if not (isinstance(pair, list) and len(pair) == 2):
                raise DataFormatError(f"{where}.grounded.{cid}", "expected [value, activation]")
            grounded[cid] = (
                int(check_number(pair[0], f"{where}.grounded.{cid}[0]", lo=0, hi=1)),
                check_number(pair[1], f"{where}.grounded.{cid}[1]", lo=0, hi=1),
            )
        centroid = data.get("centroid_px")
        if centroid is not None:
            centroid = tuple(check_vector(centroid, f"{where}.centroid_px", dim=2).tolist())
        merged = data.get("merged", False)
        if not isinstance(merged, bool):
            raise DataFormatError(f"{where}.merged", f"expected true or false, got {merged!r}")
        return cls(
            id=check_str(data["id"], f"{where}.id"),
            values=values,
            grounded=grounded,
            centroid_px=centroid,
            axis_angle=_optional_number(data, "axis_angle", where),
            top_height=_optional_number(data, "top_height", where),
            merged=merged,
            truth=None if data.get("truth") is None else check_str(data["truth"], f"{where}.truth"),
        )


def _optional_number(data: dict[str, Any], key: str, where: str) -> float | None:
    value = data.get(key)
    return None if value is None else check_number(value, f"{where}.{key}")


@dataclasses.dataclass(frozen=True, eq=False)
class WorldState:
    """A snapshot W(t) of all beliefs.

    Attributes:
        beliefs: the beliefs, in the order perception found them.
        time: when the snapshot was taken (s; any clock).
        issues: what perception noticed and could not fix (an empty frame, a merged blob,
            the shelf marker not found), for people and for dropping demonstrations.
        landmarks: fixtures perception located, by name, as (x, y, yaw) on the table plane
            in the robot frame (e.g. "shelf": the shelf's pose from its marker).
    """

    beliefs: tuple[Belief, ...]
    time: float = 0.0
    issues: tuple[str, ...] = ()
    landmarks: Mapping[str, tuple[float, float, float]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "beliefs", tuple(self.beliefs))
        object.__setattr__(self, "issues", tuple(self.issues))
        object.__setattr__(
            self,
            "landmarks",
            types.MappingProxyType({k: tuple(float(x) for x in v) for k, v in self.landmarks.items()}),
        )
        ids = [b.id for b in self.beliefs]
        if len(set(ids)) != len(ids):
            dupes = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"belief ids must be unique within a world state; repeated: {dupes}")

    def __len__(self) -> int:
        return len(self.beliefs)

    def __iter__(self):
        return iter(self.beliefs)

    def belief(self, belief_id: str) -> Belief:
        for b in self.beliefs:
            if b.id == belief_id:
                return b
        raise KeyError(f"no belief {belief_id!r}; beliefs are {[b.id for b in self.beliefs]}")

    def with_grounded(self, concepts: Iterable[GroundedPercept]) -> "WorldState":
        """A copy in which every belief also holds the given grounded percepts' value and
        activation, evaluated on its base percepts (beliefs lacking the base percept skip
        that concept)."""
        concepts = list(concepts)
        beliefs = []
        for b in self.beliefs:
            grounded = dict(b.grounded)
            for c in concepts:
                if c.base_percept in b.values:
                    grounded[c.id] = c.evaluate(b.values[c.base_percept])
            beliefs.append(b.replace(grounded=grounded))
        return dataclasses.replace(self, beliefs=tuple(beliefs))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"time": self.time, "beliefs": [b.to_json() for b in self.beliefs]}
        if self.issues:
            out["issues"] = list(self.issues)
        if self.landmarks:
            out["landmarks"] = {k: list(v) for k, v in self.landmarks.items()}
        return out

    @classmethod
    def from_json(cls, data: Any, percepts: PerceptSet, *, where: str = "world_state") -> "WorldState":
        check_keys(data, where, required=("beliefs",), optional=("time", "issues", "landmarks"))
        if not isinstance(data["beliefs"], list):
            raise DataFormatError(f"{where}.beliefs", "expected a list of beliefs")
        beliefs = [
            Belief.from_json(b, percepts, where=f"{where}.beliefs[{i}]") for i, b in enumerate(data["beliefs"])
        ]
        issues = data.get("issues", [])
        if not isinstance(issues, list) or not all(isinstance(s, str) for s in issues):
            raise DataFormatError(f"{where}.issues", "expected a list of strings")
        landmarks_data = data.get("landmarks", {})
        if not isinstance(landmarks_data, dict):
            raise DataFormatError(f"{where}.landmarks", "expected an object of name: [x, y, yaw]")
        landmarks = {
            name: tuple(check_vector(v, f"{where}.landmarks.{name}", dim=3).tolist())
            for name, v in landmarks_data.items()
        }
        try:
            return cls(
                beliefs=tuple(beliefs),
                time=check_number(data.get("time", 0.0), f"{where}.time"),
                issues=tuple(issues),
                landmarks=landmarks,
            )
        except ValueError as err:
            raise DataFormatError(f"{where}.beliefs", str(err)) from None


@dataclasses.dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration d_n: the world before and after a person moved an object.

    Attributes:
        start: W(tS_n).
        end: W(tE_n).
        teacher: who demonstrated.
        task: which task was demonstrated.
        id: identifier, unique within a dataset.
    """

    start: WorldState
    end: WorldState
    teacher: str = ""
    task: str = ""
    id: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "task": self.task,
            "teacher": self.teacher,
            "start": self.start.to_json(),
            "end": self.end.to_json(),
        }

    @classmethod
    def from_json(cls, data: Any, percepts: PerceptSet, *, where: str = "demonstration") -> "Demonstration":
        check_keys(data, where, required=("start", "end"), optional=("id", "task", "teacher"))
        return cls(
            start=WorldState.from_json(data["start"], percepts, where=f"{where}.start"),
            end=WorldState.from_json(data["end"], percepts, where=f"{where}.end"),
            teacher=check_str(data.get("teacher", ""), f"{where}.teacher"),
            task=check_str(data.get("task", ""), f"{where}.task"),
            id=check_str(data.get("id", ""), f"{where}.id"),
        )


@dataclasses.dataclass(frozen=True)
class DroppedDemonstration:
    """A demonstration that was recorded but could not be used, and why."""

    id: str
    reason: str
    teacher: str = ""
    task: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """Demonstrations of one or more tasks over one percept set, as stored on disk.

    Attributes:
        demonstrations: the usable demonstrations.
        percepts: the percept set every belief's values follow.
        dropped: demonstrations the recorder could not use, with reasons.
        meta: free-form provenance (generator, scenario, seed, ...), JSON types only.
    """

    demonstrations: tuple[Demonstration, ...]
    percepts: PerceptSet = BASE_PERCEPTS
    dropped: tuple[DroppedDemonstration, ...] = ()
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "demonstrations", tuple(self.demonstrations))
        object.__setattr__(self, "dropped", tuple(self.dropped))
        ids = [d.id for d in self.demonstrations if d.id]
        if len(set(ids)) != len(ids):
            raise ValueError(f"demonstration ids must be unique; repeated: {sorted({i for i in ids if ids.count(i) > 1})}")
        for d in self.demonstrations:
            for state, label in ((d.start, "start"), (d.end, "end")):
                for b in state.beliefs:
                    for name, value in b.values.items():
                        spec = self.percepts[name]
                        if value.shape[0] != spec.dim:
                            raise ValueError(
                                f"demonstration {d.id!r} {label} belief {b.id!r}: percept {name!r} has "
                                f"{value.shape[0]} values, the percept set says {spec.dim}"
                            )

    def __len__(self) -> int:
        return len(self.demonstrations)

    def for_task(self, task: str) -> "Dataset":
        return dataclasses.replace(
            self,
            demonstrations=tuple(d for d in self.demonstrations if d.task == task),
            dropped=tuple(d for d in self.dropped if d.task == task),
        )

    @property
    def tasks(self) -> list[str]:
        return sorted({d.task for d in self.demonstrations} | {d.task for d in self.dropped})

    def to_json(self) -> dict[str, Any]:
        return {
            "format": DATASET_FORMAT,
            "version": DATASET_VERSION,
            "percepts": self.percepts.to_json(),
            "meta": dict(self.meta),
            "demonstrations": [d.to_json() for d in self.demonstrations],
            "dropped": [dataclasses.asdict(d) for d in self.dropped],
        }

    @classmethod
    def from_json(cls, data: Any) -> "Dataset":
        check_keys(data, "", required=("format", "version", "percepts", "demonstrations"),
                   optional=("meta", "dropped"))
        if data["format"] != DATASET_FORMAT:
            raise DataFormatError("format", f"expected {DATASET_FORMAT!r}, got {data['format']!r}")
        if data["version"] != DATASET_VERSION:
            raise DataFormatError(
                "version", f"this is version {data['version']!r}; this program reads version {DATASET_VERSION}"
            )
        percepts = PerceptSet.from_json(data["percepts"])
        if not isinstance(data["demonstrations"], list):
            raise DataFormatError("demonstrations", "expected a list")
        demos = [
            Demonstration.from_json(d, percepts, where=f"demonstrations[{i}]")
            for i, d in enumerate(data["demonstrations"])
        ]
        dropped = []
        for i, item in enumerate(data.get("dropped", [])):
            check_keys(item, f"dropped[{i}]", required=("id", "reason"), optional=("teacher", "task"))
            dropped.append(DroppedDemonstration(**{k: check_str(v, f"dropped[{i}].{k}") for k, v in item.items()}))
        meta = data.get("meta", {})
        if not isinstance(meta, dict):
            raise DataFormatError("meta", "expected an object")
        try:
            return cls(demonstrations=tuple(demos), percepts=percepts, dropped=tuple(dropped), meta=meta)
        except ValueError as err:
            raise DataFormatError("demonstrations", str(err)) from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the dataset atomically as JSON."""
        return write_json_atomic(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Dataset":
        """Read and validate a dataset file; errors name the file and the field."""
        data = read_json(path, what="dataset")
        try:
            return cls.from_json(data)
        except DataFormatError as err:
            raise err.with_path(path) from None


def merge_datasets(datasets: Sequence[Dataset]) -> Dataset:
    """One dataset holding the demonstrations of several (same percept set required)."""
    if not datasets:
        raise ValueError("merge_datasets needs at least one dataset")
    percepts = datasets[0].percepts
    for ds in datasets[1:]:
        if ds.percepts != percepts:
            raise ValueError("cannot merge datasets made with different percept sets")
    return Dataset(
        demonstrations=tuple(d for ds in datasets for d in ds.demonstrations),
        percepts=percepts,
        dropped=tuple(d for ds in datasets for d in ds.dropped),
        meta={"merged_from": [dict(ds.meta) for ds in datasets]},
    )
