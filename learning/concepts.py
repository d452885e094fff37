"""Grounded concepts and the persistent concept library.

After a task is taught, every continuous criteria and expectation model becomes a
grounded percept p': binary value M(v) (eq. 3) and graded activation a'(v) (eq. 4),
pointing back to its base percept, with provenance (task, role, demonstrations,
teachers) and an optional human label (docs/design.md §2).

Concepts on the same base percept form a hierarchy by containment. A model region is a
box in its own PCA frame, {mu + sum_i t_i e_i : |t_i| < tau_i}, so A is contained in B
exactly when, for every component k of B,
    |(mu_A - mu_B) . e_k^B| + sum_i tau_i^A |e_i^A . e_k^B| <= tau_k^B
(the support of box A along e_k^B). Informativeness is the share of the percept's
observed values (every belief the library has seen) that the concept rejects: "anywhere
on the table" or "any colour" accept nearly everything and score near 0. The start states'
values are kept apart too: an expectation's size is measured on them alone, the scenes as
drawn (docs/learner.md, "Sizes").

Above every hierarchy sits a general concept of the percept ("any width", "any colour"):
the box, in the PCA frame of every value the library has observed, just wide enough to
hold them all. It is not stored (the observed values define it) and is not a grounded
task concept: it lets a later task whose objects span several grounded concepts ("objects
of any kind") use "any" instead of a continuous model fitted to its first few values.

Several processes may update one library file at once (teaching tasks side by side, labelling,
pruning). Each update holds the file's lock (`lib.json.lock`, `perception.locking`) while it
re-reads the file, applies its own changes on top of what is there now and writes it back
atomically (`ConceptLibrary.save_merged`, `ConceptLibrary.editing`), so no writer's concepts
are lost and concept ids stay unique.
"""

import contextlib
import dataclasses
import itertools
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from learning.goal import CRITERION, GENERAL_PREFIX, ROLES
from learning.model import PerceptModel
from perception.files import (
    DataFormatError,
    check_keys,
    check_str,
    check_vector,
    read_json,
    remove_stale_temporaries,
    write_json_atomic,
)
from perception.locking import FileLock, lock_path
from perception.percepts import BASE_PERCEPTS, PerceptSet
from perception.state import WorldState

LIBRARY_FORMAT = "grounded-goals.concepts"
LIBRARY_VERSION = 1
# Observed values kept per percept for informativeness: enough for a stable share, small
# enough for the file.
REFERENCE_CAP = 1000
# The library's two populations of observed values (attribute and file key alike).
REFERENCE, START_REFERENCE = "reference", "start_reference"
_Observed = dict[str, npt.NDArray[np.float64]]
DEFAULT_UNINFORMATIVE = 0.2
# General concepts (ids GENERAL_PREFIX + percept): the task they are said to come from,
# and their headroom beyond the farthest observed value (a value seen again with noise is
# still inside).
GENERAL_TASK = "observed"
GENERAL_HEADROOM = 1.1
_GENERAL_NAMES = {"hue": "any colour", "location": "anywhere", "shelf_location": "anywhere near the shelf"}


@dataclasses.dataclass(eq=False)
class Concept:
    """A grounded percept p'.

    Attributes:
        id: identifier within the library ("c1", "c2", ...).
        base_percept: the percept p_j it was derived from.
        model: the PCA model giving M(v) and a'(v).
        task: the task it was grounded from.
        role: "criterion" or "expectation" in that task.
        n_demonstrations: how many demonstrations the model was fitted on.
        teachers: who gave them.
        label: a person's name for it, when one was given.
        auto_label: a name found automatically (e.g. by matching to ground truth).
        used_by: later tasks whose goals use it.
    """

    id: str
    base_percept: str
    model: PerceptModel
    task: str
    role: str
    n_demonstrations: int
    teachers: tuple[str, ...] = ()
    label: str | None = None
    auto_label: str | None = None
    used_by: list[str] = dataclasses.field(default_factory=list)

    @property
    def name(self) -> str:
        """The label to show: the human one, else the automatic one, else the id."""
        return self.label or self.auto_label or self.id

    def evaluate(self, value: npt.ArrayLike) -> tuple[int, float]:
        """(M(v), a'(v)): the grounded percept's binary value and activation."""
        return self.model.evaluate(value)

    def contains(self, other: "Concept", *, tol: float = 1e-12) -> bool:
        """Whether `other`'s region lies inside this concept's (same base percept)."""
        return region_contains(self.model, other.model, tol=tol)

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "base_percept": self.base_percept,
            "task": self.task,
            "role": self.role,
            "n_demonstrations": self.n_demonstrations,
            "teachers": list(self.teachers),
            "label": self.label,
            "auto_label": self.auto_label,
            "used_by": list(self.used_by),
            "model": self.model.to_json(),
        }

    @classmethod
    def from_json(cls, data: Any, percepts: PerceptSet, *, where: str) -> "Concept":
        check_keys(
            data,
            where,
            required=("id", "base_percept", "task", "role", "n_demonstrations", "model"),
            optional=("teachers", "label", "auto_label", "used_by"),
        )
        base = check_str(data["base_percept"], f"{where}.base_percept")
        if base not in percepts:
            raise DataFormatError(f"{where}.base_percept", f"unknown percept {base!r}; known: {', '.join(percepts)}")
        role = check_str(data["role"], f"{where}.role")
        if role not in ROLES:
            raise DataFormatError(f"{where}.role", f"expected one of {ROLES}, got {role!r}")
        n = data["n_demonstrations"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise DataFormatError(f"{where}.n_demonstrations", f"expected an integer >= 1, got {n!r}")
        teachers = data.get("teachers", [])
        used_by = data.get("used_by", [])
        for key, value in (("teachers", teachers), ("used_by", used_by)):
            if not isinstance(value, list) or not all(isinstance(t, str) for t in value):
                raise DataFormatError(f"{where}.{key}", "expected a list of strings")
        label, auto = data.get("label"), data.get("auto_label")
        return cls(
            id=check_str(data["id"], f"{where}.id"),
            base_percept=base,
            model=PerceptModel.from_json(data["model"], where=f"{where}.model", dim=percepts[base].dim),
            task=check_str(data["task"], f"{where}.task"),
            role=role,
            n_demonstrations=n,
            teachers=tuple(teachers),
            label=None if label is None else check_str(label, f"{where}.label"),
            auto_label=None if auto is None else check_str(auto, f"{where}.auto_label"),
            used_by=list(used_by),
        )


def region_contains(outer: PerceptModel, inner: PerceptModel, *, tol: float = 1e-12) -> bool:
    """Exact containment of `inner`'s box region in `outer`'s (see the module docstring)."""
    delta = (inner.mean_ - outer.mean_) @ outer.components_.T
    support = np.abs(delta) + np.abs(outer.components_ @ inner.components_.T) @ inner.tau_
    return bool(np.all(support <= outer.tau_ + tol))


class ConceptLibrary:
    """The persistent set of grounded concepts, over one percept set.

    Attributes:
        percepts: the base percepts every concept refers to.
        reference: observed values per percept (all beliefs the library has seen), the
            yardstick of informativeness.
        start_reference: the values of the start states alone, the scenes as drawn before
            a teacher moved anything: what an expectation's size is measured on (a
            demonstration's end state crowds its target with the objects put there).
    """

    def __init__(self, percepts: PerceptSet = BASE_PERCEPTS) -> None:
        self.percepts = percepts
        self._concepts: dict[str, Concept] = {}
        self.reference: dict[str, npt.NDArray[np.float64]] = {}
        self.start_reference: dict[str, npt.NDArray[np.float64]] = {}
        self._next_id = 1
        # Informativeness by concept id; cleared whenever the reference population changes.
        self._informativeness: dict[str, float | None] = {}
        # General concepts by percept, built from the reference on first use.
        self._general: dict[str, Concept | None] = {}
        # What the library was when last read from or written to a file, and the values
        # observed since: what `save_merged` adds to the file as it is then.
        self._synced = _Synced(None, {})
        self._observed_since_sync: dict[str, _Observed] = {REFERENCE: {}, START_REFERENCE: {}}

    def __len__(self) -> int:
        return len(self._concepts)

    def __iter__(self) -> Iterator[Concept]:
        return iter(self._concepts.values())

    def __contains__(self, concept_id: object) -> bool:
        return concept_id in self._concepts or self._general_by_id(concept_id) is not None

    def __getitem__(self, concept_id: str) -> Concept:
        try:
            return self._concepts[concept_id]
        except KeyError:
            general = self._general_by_id(concept_id)
            if general is not None:
                return general
            known = ", ".join(self._concepts) or "none"
            raise KeyError(f"no concept {concept_id!r} in the library (concepts: {known})") from None

    def general(self, percept: str) -> Concept | None:
        """The general concept of `percept`: it accepts every value the library has observed
        (None before any was). Its informativeness is 0 by construction: as an expectation
        it holds where the objects were before they were moved too, which the learner's
        choice charges for (`learning.choice`)."""
        if percept not in self._general:
            self._general[percept] = self._fit_general(percept)
        return self._general[percept]

    def _general_by_id(self, concept_id: object) -> Concept | None:
        if not isinstance(concept_id, str) or not concept_id.startswith(GENERAL_PREFIX):
            return None
        percept = concept_id[len(GENERAL_PREFIX):]
        return self.general(percept) if percept in self.percepts else None

    def _fit_general(self, percept: str) -> Concept | None:
        ref = self.reference.get(percept)
        if ref is None or len(ref) == 0:
            return None
        eps = self.percepts[percept].eps
        # Fit the frame, then widen every tau by the same factor until the farthest value is
        # inside with headroom (c scales every tau alike; the floor keeps tau >= eps).
        probe = PerceptModel.for_percept(eps).fit(ref)
        c = probe.c * max(1.0, float(np.max(probe.margin(ref)))) * GENERAL_HEADROOM
        model = PerceptModel.for_percept(eps, c=c).fit(ref)
        return Concept(
            id=GENERAL_PREFIX + percept,
            base_percept=percept,
            model=model,
            task=GENERAL_TASK,
            role="criterion",
            n_demonstrations=len(ref),
            auto_label=_GENERAL_NAMES.get(percept, f"any {percept.replace('_', ' ')}"),
        )

    def candidates(self, percept: str) -> list[Concept]:
        """The concepts derived from base percept `percept`, from any task and role."""
        return [c for c in self._concepts.values() if c.base_percept == percept]

    def add(
        self,
        base_percept: str,
        model: PerceptModel,
        *,
        task: str,
        role: str,
        n_demonstrations: int,
        teachers: Sequence[str] = (),
        label: str | None = None,
    ) -> Concept:
        """Ground a fitted model as a new concept and return it."""
        if base_percept not in self.percepts:
            raise ValueError(f"unknown base percept {base_percept!r}; known: {', '.join(self.percepts)}")
        if model.n_features_in_ != self.percepts[base_percept].dim:
            raise ValueError(
                f"a model of dimension {model.n_features_in_} cannot ground percept {base_percept!r} "
                f"of dimension {self.percepts[base_percept].dim}"
            )
        if role not in ROLES:
            raise ValueError(f"role={role!r} must be one of {ROLES}")
        concept = Concept(
            id=f"c{self._next_id}",
            base_percept=base_percept,
            model=model,
            task=task,
            role=role,
            n_demonstrations=n_demonstrations,
            teachers=tuple(sorted(set(teachers))),
            label=label,
        )
        self._next_id += 1
        self._concepts[concept.id] = concept
        return concept

    def remove(self, concept_id: str) -> Concept:
        concept = self[concept_id]
        del self._concepts[concept_id]
        return concept

    def label(self, concept_id: str, name: str) -> Concept:
        if not name.strip():
            raise ValueError("a concept label must not be empty")
        concept = self[concept_id]
        concept.label = name.strip()
        return concept

    def observe(self, starts: Iterable[WorldState], ends: Iterable[WorldState] = ()) -> None:
        """Add the beliefs' values to the observed values: of the start states `starts` (the
        scenes as drawn) to both references, of the end states `ends` (the k-th, the k-th
        start's demonstration's) to `reference`, in the order they were seen."""
        starts, ends = list(starts), list(ends)
        everything = _stacked([s for pair in itertools.zip_longest(starts, ends) for s in pair if s is not None],
                              self.percepts)
        observed = {REFERENCE: everything, START_REFERENCE: _stacked(starts, self.percepts)}
        for which, new in observed.items():
            journal = self._observed_since_sync[which]
            for name, values in new.items():
                # Kept for `save_merged`, thinned as the reference is (it never holds more).
                journal[name] = _thin(values if name not in journal else np.vstack([journal[name], values]))
        self._extend_reference(observed)

    def _extend_reference(self, new: dict[str, _Observed]) -> None:
        for which, observed in new.items():
            held = getattr(self, which)
            for name, values in observed.items():
                held[name] = _thin(np.vstack([held[name], values]) if name in held else values)
        self._informativeness.clear()
        self._general.clear()

    def reference_for(self, role: str, percept: str) -> npt.NDArray[np.float64] | None:
        """The observed values a candidate's size is measured on in `role`: a criterion's,
        everything seen; an expectation's, the start states alone."""
        return (self.reference if role == CRITERION else self.start_reference).get(percept)

    def informativeness(self, concept: Concept) -> float | None:
        """Share of the observed values of the base percept that the concept rejects
        (1 = very specific, 0 = accepts everything); None before anything was observed."""
        if concept.id in self._informativeness and self._concepts.get(concept.id) is concept:
            return self._informativeness[concept.id]
        score = self.rejected_share(concept.base_percept, concept.model)
        if self._concepts.get(concept.id) is concept:
            self._informativeness[concept.id] = score
        return score

    def rejected_share(self, percept: str, model: PerceptModel) -> float | None:
        """Share of the observed values of `percept` that `model` rejects (the
        informativeness of a region that is not, or not yet, a concept)."""
        ref = self.reference.get(percept)
        return None if ref is None or len(ref) == 0 else float(1.0 - np.mean(model.membership(ref)))

    def uninformative(self, threshold: float = DEFAULT_UNINFORMATIVE) -> list[Concept]:
        """Concepts whose informativeness is below `threshold` ("anywhere", "any colour")."""
        out = []
        for c in self._concepts.values():
            score = self.informativeness(c)
            if score is not None and score < threshold:
                out.append(c)
        return out

    def prune(self, threshold: float = DEFAULT_UNINFORMATIVE) -> list[Concept]:
        """Remove the uninformative concepts; returns what was removed."""
        removed = self.uninformative(threshold)
        for c in removed:
            del self._concepts[c.id]
        return removed

    def parents(self, concept: Concept) -> list[Concept]:
        """The most specific concepts that strictly contain `concept` (its direct
        generalisations in the hierarchy)."""
        containing = [
            c
            for c in self.candidates(concept.base_percept)
            if c is not concept and c.contains(concept) and not concept.contains(c)
        ]
        return [c for c in containing if not any(o is not c and c.contains(o) and not o.contains(c) for o in containing)]

    def hierarchy(self) -> dict[str, list[str]]:
        """Concept id -> ids of its direct generalisations."""
        return {c.id: [p.id for p in self.parents(c)] for c in self._concepts.values()}

    def tree_lines(self) -> list[str]:
        """The hierarchy as indented text, one tree per base percept."""
        lines: list[str] = []
        parents = self.hierarchy()
        for percept in self.percepts:
            members = self.candidates(percept)
            if not members:
                continue
            lines.append(f"{percept}")
            children: dict[str | None, list[Concept]] = {}
            for c in members:
                for p in parents[c.id] or [None]:
                    children.setdefault(p, []).append(c)

            def walk(node: str | None, depth: int) -> None:
                for c in children.get(node, []):
                    lines.append(f"{'  ' * depth}- {c.id} {c.name} ({c.task} {c.role})")
                    walk(c.id, depth + 1)

            walk(None, 1)
        return lines

    def to_json(self) -> dict[str, Any]:
        return {
            "format": LIBRARY_FORMAT,
            "version": LIBRARY_VERSION,
            "percepts": self.percepts.to_json(),
            "percepts_fingerprint": self.percepts.fingerprint,
            "next_id": self._next_id,
            "concepts": [c.to_json() for c in self._concepts.values()],
            "reference": {k: v.tolist() for k, v in self.reference.items()},
            "start_reference": {k: v.tolist() for k, v in self.start_reference.items()},
        }

    @classmethod
    def from_json(cls, data: Any, *, percepts: PerceptSet | None = None) -> "ConceptLibrary":
        check_keys(
            data,
            "",
            required=("format", "version", "percepts", "concepts"),
            optional=("percepts_fingerprint", "next_id", REFERENCE, START_REFERENCE),
        )
        if data["format"] != LIBRARY_FORMAT:
            raise DataFormatError("format", f"expected {LIBRARY_FORMAT!r}, got {data['format']!r}: not a concept library")
        if data["version"] != LIBRARY_VERSION:
            raise DataFormatError("version", f"this program reads version {LIBRARY_VERSION}, got {data['version']!r}")
        stored = PerceptSet.from_json(data["percepts"])
        if percepts is not None and stored != percepts:
            raise DataFormatError(
                "percepts",
                f"the library was made with another percept set ({stored!r}, fingerprint "
                f"{stored.fingerprint}) than this program's ({percepts!r}, fingerprint "
                f"{percepts.fingerprint}); re-teach the tasks to build a library for these percepts",
            )
        fingerprint = data.get("percepts_fingerprint")
        if fingerprint is not None and fingerprint != stored.fingerprint:
            raise DataFormatError("percepts_fingerprint", "does not match the percepts listed; the file was edited or is corrupt")
        library = cls(stored)
        if not isinstance(data["concepts"], list):
            raise DataFormatError("concepts", "expected a list")
        highest = 0
        for i, item in enumerate(data["concepts"]):
            concept = Concept.from_json(item, stored, where=f"concepts[{i}]")
            if concept.id in library._concepts:
                raise DataFormatError(f"concepts[{i}].id", f"concept id {concept.id!r} appears twice")
            library._concepts[concept.id] = concept
            if concept.id[1:].isdigit():
                highest = max(highest, int(concept.id[1:]))
        next_id = data.get("next_id", highest + 1)
        if isinstance(next_id, bool) or not isinstance(next_id, int) or next_id <= highest:
            raise DataFormatError("next_id", f"expected an integer above every concept number ({highest}), got {next_id!r}")
        library._next_id = next_id
        library.reference = _read_reference(data.get(REFERENCE, {}), stored, REFERENCE)
        # A file written before start states were kept apart: what it observed is the best
        # estimate of them, and what it observes from now on joins it.
        library.start_reference = (_read_reference(data[START_REFERENCE], stored, START_REFERENCE)
                                   if START_REFERENCE in data else {k: v.copy() for k, v in library.reference.items()})
        return library

    def save(self, path: str | os.PathLike, *, timeout: float | None = None) -> Path:
        """Write the library atomically, replacing what the file holds (a crash never leaves
        a half-written file). To add this library's changes to a file that other processes
        may update too, use `save_merged`.

        Args:
            path: the library file.
            timeout: seconds to wait for the file's lock (None: as long as its holder lives).
        """
        with library_lock(path, timeout=timeout):
            written = self._write(path)
        return written

    def save_merged(self, path: str | os.PathLike, *, timeout: float | None = None) -> "MergeResult":
        """Add this library's changes to the library file as it is now, under its lock.

        The file is re-read while holding its lock, and what changed here since this
        library was loaded from it (or last saved to it) is applied on top: new concepts
        are added with ids numbered from the file's `next_id` (so ids stay unique when
        others added concepts meanwhile), tasks added to a concept's `used_by` and changed
        labels are applied to that concept, removed concepts are removed, and the values
        observed here join the file's. A library read from another file, or new, adds all
        of its concepts and observed values. Then the file is written atomically, and this
        library becomes what the file now holds: its new concepts keep their objects,
        renamed where another writer had taken their ids.

        Args:
            path: the library file (created when it does not exist).
            timeout: seconds to wait for the file's lock (None: as long as its holder lives).

        Returns:
            The ids this library's new concepts got, and what could not be applied.

        Raises:
            DataFormatError: the file is corrupt, or of another percept set.
        """
        with library_lock(path, timeout=timeout):
            current = ConceptLibrary.load_or_new(path, percepts=self.percepts)
            result, new = current._apply_changes(self, path)
            written = current._write(path)
        for concept, new_id in new:
            # The concept objects callers hold (a teaching result's new concepts) are the
            # ones in the library from now on, under the ids the file gave them.
            concept.id = new_id
            current._concepts[new_id] = concept
        self._concepts = current._concepts
        self.reference = current.reference
        self.start_reference = current.start_reference
        self._next_id = current._next_id
        self._informativeness.clear()
        self._general.clear()
        self._mark_synced(written)
        return dataclasses.replace(result, path=written)

    def _apply_changes(
        self, other: "ConceptLibrary", path: str | os.PathLike
    ) -> tuple["MergeResult", list[tuple[Concept, str]]]:
        """Apply to this library (the file as it is now) what changed in `other` since it
        was synced with `path`; returns the result and each new concept of `other` with
        the id it gets (the copies added here carry those ids)."""
        same_file = other._synced.path is not None and other._synced.path == _resolved(path)
        base = other._synced.concepts if same_file else {}
        lost: list[str] = []
        for cid, (used_by, label, auto_label) in base.items():
            mine = other._concepts.get(cid)
            here = self._concepts.get(cid)
            if mine is None:
                if here is not None:
                    del self._concepts[cid]
                continue
            added_tasks = [t for t in mine.used_by if t not in used_by]
            relabelled = mine.label != label or mine.auto_label != auto_label
            if here is None:
                if added_tasks or relabelled:
                    lost.append(cid)
                continue
            here.used_by.extend(t for t in added_tasks if t not in here.used_by)
            if mine.label != label:
                here.label = mine.label
            if mine.auto_label != auto_label:
                here.auto_label = mine.auto_label
        new: list[tuple[Concept, str]] = []
        renamed: dict[str, str] = {}
        for cid, concept in other._concepts.items():
            if cid in base:
                continue
            new_id = f"c{self._next_id}"
            self._next_id += 1
            self._concepts[new_id] = dataclasses.replace(concept, id=new_id, used_by=list(concept.used_by))
            new.append((concept, new_id))
            if new_id != cid:
                renamed[cid] = new_id
        if same_file:
            self._extend_reference(other._observed_since_sync)
        else:
            self._extend_reference({REFERENCE: dict(other.reference), START_REFERENCE: dict(other.start_reference)})
        result = MergeResult(
            path=Path(path), added=tuple(new_id for _, new_id in new), renamed=renamed, lost=tuple(lost)
        )
        return result, new

    @classmethod
    @contextlib.contextmanager
    def editing(
        cls,
        path: str | os.PathLike,
        *,
        percepts: PerceptSet | None = BASE_PERCEPTS,
        timeout: float | None = None,
    ) -> Iterator["ConceptLibrary"]:
        """The library file to change in place (label, prune): read under the file's lock,
        which is held until the block ends, and written back atomically when the block ends
        without an error (after an error the file is left as it was).

        Args:
            path: the library file (it must exist).
            percepts: the percept set it must have (None: any).
            timeout: seconds to wait for the lock (None: as long as its holder lives).
        """
        if not Path(path).is_file():
            # Refused before the lock file is made: a mistyped path leaves nothing behind.
            cls.load(path, percepts=percepts)
        with library_lock(path, timeout=timeout):
            library = cls.load(path, percepts=percepts)
            yield library
            library._write(path)

    def _write(self, path: str | os.PathLike) -> Path:
        """Write the file (the caller holds its lock) and remember it as synced."""
        written = write_json_atomic(path, self.to_json())
        # Only lock holders write the file, so any other temporary file beside it is a
        # killed writer's.
        remove_stale_temporaries(written)
        self._mark_synced(written)
        return written

    def _mark_synced(self, path: str | os.PathLike) -> None:
        self._synced = _Synced(
            _resolved(path), {c.id: (tuple(c.used_by), c.label, c.auto_label) for c in self._concepts.values()}
        )
        self._observed_since_sync = {REFERENCE: {}, START_REFERENCE: {}}

    @classmethod
    def load(cls, path: str | os.PathLike, *, percepts: PerceptSet | None = BASE_PERCEPTS) -> "ConceptLibrary":
        """Read and validate a library; a corrupt file, or one made with another percept
        set, raises DataFormatError naming the file and the problem. Reading takes no lock:
        every write replaces the file whole."""
        data = read_json(path, what="concept library")
        try:
            library = cls.from_json(data, percepts=percepts)
        except DataFormatError as err:
            raise err.with_path(path) from None
        library._mark_synced(path)
        return library

    @classmethod
    def load_or_new(cls, path: str | os.PathLike | None, *, percepts: PerceptSet = BASE_PERCEPTS) -> "ConceptLibrary":
        """The library at `path`, or an empty one when the file does not exist yet."""
        if path is None or not Path(path).exists():
            library = cls(percepts)
            if path is not None:
                library._mark_synced(path)
            return library
        return cls.load(path, percepts=percepts)


@dataclasses.dataclass(frozen=True)
class MergeResult:
    """What `ConceptLibrary.save_merged` did.

    Attributes:
        path: the library file written.
        added: the ids of the concepts this library added, as the file numbers them.
        renamed: old id -> new id of the added concepts whose ids another writer had taken
            meanwhile (empty when nobody else wrote the file).
        lost: concepts whose changes here (a task in `used_by`, a label) could not be
            applied because another writer removed them meanwhile.
    """

    path: Path
    added: tuple[str, ...] = ()
    renamed: dict[str, str] = dataclasses.field(default_factory=dict)
    lost: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class _Synced:
    """A library file as this library last read or wrote it: its resolved path and, per
    concept id, (used_by, label, auto_label)."""

    path: Path | None
    concepts: dict[str, tuple[tuple[str, ...], str | None, str | None]]


def library_lock(path: str | os.PathLike, *, timeout: float | None = None) -> FileLock:
    """The lock that every writer of the library file `path` holds (`lib.json.lock`)."""
    return FileLock(
        lock_path(path),
        timeout=timeout,
        why="it updates the same concept library",
        stale_note=f"{path} holds what the last complete write left (writes are atomic)",
    )


def _resolved(path: str | os.PathLike) -> Path:
    return Path(path).resolve()


def _thin(values: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """At most REFERENCE_CAP of the values: a deterministic thinning that keeps old and new
    values alike."""
    if len(values) <= REFERENCE_CAP:
        return values
    return values[np.linspace(0, len(values) - 1, REFERENCE_CAP).round().astype(int)]


def _stacked(states: Iterable[WorldState], percepts: PerceptSet) -> dict[str, npt.NDArray[np.float64]]:
    """The beliefs' values per percept of `percepts`, stacked."""
    values: dict[str, list[npt.NDArray[np.float64]]] = {}
    for state in states:
        for b in state.beliefs:
            for name, value in b.values.items():
                if name in percepts:
                    values.setdefault(name, []).append(value)
    return {name: np.stack(v) for name, v in values.items()}


def _read_reference(rows_by_percept: Any, percepts: PerceptSet, key: str) -> dict[str, npt.NDArray[np.float64]]:
    """A file's observed values (`reference` or `start_reference`), validated."""
    if not isinstance(rows_by_percept, dict):
        raise DataFormatError(key, "expected an object of value lists")
    out = {}
    for name, rows in rows_by_percept.items():
        if name not in percepts:
            raise DataFormatError(f"{key}.{name}", "unknown percept")
        if not isinstance(rows, list):
            raise DataFormatError(f"{key}.{name}", "expected a list of values")
        dim = percepts[name].dim
        out[name] = np.array([check_vector(r, f"{key}.{name}[{j}]", dim=dim) for j, r in enumerate(rows)]).reshape(-1, dim)
    return out
