"""Concept library: grounding, exact containment, hierarchy, informativeness, files."""

import json

import numpy as np
import pytest

from learning.concepts import ConceptLibrary, region_contains
from learning.model import PerceptModel
from perception.files import DataFormatError
from perception.percepts import BASE_PERCEPTS, PerceptSet, PerceptSpec
from perception.state import Belief, WorldState

LOC = PerceptSet([PerceptSpec("location", 2, 0.02)])


def _box(centre, half, angle=0.0, n=400, seed=0):
    """A model fitted to points spread uniformly over a rotated rectangle."""
    rng = np.random.default_rng(seed)
    P = rng.uniform(-1, 1, (n, 2)) * half
    c, s = np.cos(angle), np.sin(angle)
    return PerceptModel(sigma_floor=1e-3).fit(P @ np.array([[c, -s], [s, c]]).T + centre)


def test_exact_containment_of_boxes():
    big = _box([0.0, 0.0], [0.4, 0.2])
    small = _box([0.1, 0.05], [0.05, 0.05], angle=0.7)
    far = _box([0.7, 0.0], [0.05, 0.05])  # model regions reach 1.44 half-widths (2.5 sigma)
    assert region_contains(big, small) and not region_contains(small, big)
    assert not region_contains(big, far)
    assert region_contains(big, big)
    # Brute force agrees: every sampled point of a contained region is inside the outer one.
    rng = np.random.default_rng(1)
    pts = small.mean_ + (rng.uniform(-1, 1, (2000, 2)) * small.tau_ * 0.999) @ small.components_
    assert np.all(big.membership(pts))


def test_hierarchy_and_tree():
    lib = ConceptLibrary(LOC)
    table = lib.add("location", _box([0.4, 0.0], [0.3, 0.4]), task="A", role="criterion", n_demonstrations=40)
    right = lib.add("location", _box([0.4, -0.2], [0.2, 0.1]), task="B", role="expectation", n_demonstrations=40)
    corner = lib.add("location", _box([0.4, -0.25], [0.03, 0.03]), task="C", role="expectation", n_demonstrations=5)
    assert [p.id for p in lib.parents(corner)] == [right.id]
    assert [p.id for p in lib.parents(right)] == [table.id]
    assert lib.parents(table) == []
    assert lib.hierarchy() == {table.id: [], right.id: [table.id], corner.id: [right.id]}
    lines = lib.tree_lines()
    assert lines[0] == "location" and lines[1].startswith("  - c1") and lines[3].startswith("      - c3")


def test_informativeness_flags_anywhere_concepts():
    lib = ConceptLibrary(LOC)
    rng = np.random.default_rng(0)
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"location": rng.uniform([0.1, -0.4], [0.7, 0.4])}) for i in range(200)))])
    anywhere = lib.add("location", _box([0.4, 0.0], [0.32, 0.42]), task="A", role="criterion", n_demonstrations=40)
    right = lib.add("location", _box([0.4, -0.2], [0.3, 0.2]), task="B", role="expectation", n_demonstrations=40)
    assert lib.informativeness(anywhere) < 0.1
    assert 0.4 < lib.informativeness(right) < 0.8
    assert lib.uninformative() == [anywhere]
    assert lib.prune() == [anywhere] and len(lib) == 1


def test_start_and_end_values_are_kept_apart_and_survive_the_file(tmp_path):
    lib = ConceptLibrary(LOC)
    start = WorldState((Belief("b0", {"location": [0.1, 0.2]}), Belief("b1", {"location": [0.3, -0.2]})))
    end = WorldState((Belief("b0", {"location": [0.5, 0.0]}), Belief("b1", {"location": [0.3, -0.2]})))
    lib.observe([start], [end])
    np.testing.assert_allclose(lib.start_reference["location"], [[0.1, 0.2], [0.3, -0.2]])
    assert len(lib.reference["location"]) == 4
    np.testing.assert_allclose(lib.reference_for("expectation", "location"), lib.start_reference["location"])
    np.testing.assert_allclose(lib.reference_for("criterion", "location"), lib.reference["location"])
    again = ConceptLibrary.load(lib.save(tmp_path / "lib.json"), percepts=LOC)
    assert again.to_json() == lib.to_json()
    # A file written before start values were kept apart measures expectations on everything
    # it observed, and the start values observed later join those.
    data = lib.to_json()
    del data["start_reference"]
    old = ConceptLibrary.from_json(data, percepts=LOC)
    np.testing.assert_allclose(old.reference_for("expectation", "location"), lib.reference["location"])
    old.observe([start])
    assert len(old.reference_for("expectation", "location")) == 4 + 2
    data["start_reference"] = {"location": [[0.1]]}
    with pytest.raises(DataFormatError, match=r"start_reference\.location\[0\]"):
        ConceptLibrary.from_json(data, percepts=LOC)


def test_save_load_round_trip(tmp_path):
    lib = ConceptLibrary(LOC)
    c = lib.add("location", _box([0.4, 0.0], [0.1, 0.1]), task="A", role="criterion", n_demonstrations=3, teachers=["t2", "t1"])
    lib.label(c.id, "middle")
    lib.observe([WorldState((Belief("b0", {"location": [0.1, 0.2]}),))])
    path = lib.save(tmp_path / "lib.json")
    again = ConceptLibrary.load(path, percepts=LOC)
    assert again.to_json() == lib.to_json()
    assert again[c.id].name == "middle" and again[c.id].teachers == ("t1", "t2")
    # New ids continue after the stored ones, also after a removal.
    again.remove(c.id)
    assert again.add("location", _box([0, 0], [0.1, 0.1]), task="B", role="criterion", n_demonstrations=2).id == "c2"


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(format="something"), "not a concept library"),
        (lambda d: d["concepts"][0]["model"].update(sigma=[0.1]), "expected 2 values, got 1"),
        (lambda d: d["concepts"][0]["model"]["components"].__setitem__(0, [1.0, 1.0]), "not orthonormal"),
        (lambda d: d["concepts"][0].update(base_percept="colour"), "unknown percept 'colour'"),
        (lambda d: d["concepts"].append(dict(d["concepts"][0])), "appears twice"),
        (lambda d: d["concepts"][0].update(role="target"), "expected one of"),
        (lambda d: d.update(percepts_fingerprint="0" * 16), "edited or is corrupt"),
    ],
)
def test_corrupt_libraries_fail_clearly(tmp_path, edit, message):
    lib = ConceptLibrary(LOC)
    lib.add("location", _box([0.4, 0.0], [0.1, 0.1]), task="A", role="criterion", n_demonstrations=3)
    data = lib.to_json()
    edit(data)
    path = tmp_path / "lib.json"
    path.write_text(json.dumps(data))
    with pytest.raises(DataFormatError, match=message) as info:
        ConceptLibrary.load(path, percepts=LOC)
    assert str(path) in str(info.value)


def test_a_library_of_another_percept_set_is_refused(tmp_path):
    lib = ConceptLibrary(LOC)
    path = lib.save(tmp_path / "lib.json")
    with pytest.raises(DataFormatError, match="another percept set.*re-teach"):
        ConceptLibrary.load(path, percepts=BASE_PERCEPTS)


def test_truncated_library_file(tmp_path):
    path = tmp_path / "lib.json"
    path.write_text(json.dumps(ConceptLibrary(LOC).to_json())[:40])
    with pytest.raises(DataFormatError, match="corrupt or truncated"):
        ConceptLibrary.load(path, percepts=LOC)


def test_add_validates_its_arguments():
    lib = ConceptLibrary(LOC)
    with pytest.raises(ValueError, match="unknown base percept 'hue'"):
        lib.add("hue", _box([0, 0], [1, 1]), task="A", role="criterion", n_demonstrations=1)
    with pytest.raises(ValueError, match="dimension 1"):
        lib.add("location", PerceptModel().fit([[0.0], [1.0]]), task="A", role="criterion", n_demonstrations=1)
    with pytest.raises(ValueError, match="role='goal'"):
        lib.add("location", _box([0, 0], [1, 1]), task="A", role="goal", n_demonstrations=1)
