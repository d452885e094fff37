"""Library files that several writers update: what `save_merged` and `editing` keep.

Two libraries read from one file stand for two processes that read it at the same time;
the writes that interleave in time here are the ones the file's lock serialises."""

import numpy as np
import pytest

from learning.concepts import ConceptLibrary
from learning.model import PerceptModel
from perception.percepts import PerceptSet, PerceptSpec
from perception.state import Belief, WorldState

LOC = PerceptSet([PerceptSpec("location", 2, 0.02)])


def _box(centre, half, seed=0) -> PerceptModel:
    rng = np.random.default_rng(seed)
    return PerceptModel(sigma_floor=1e-3).fit(rng.uniform(-1, 1, (200, 2)) * half + centre)


def _add(lib: ConceptLibrary, task: str, x: float):
    return lib.add("location", _box([x, 0.0], [0.05, 0.05]), task=task, role="expectation", n_demonstrations=5)


def _observe(lib: ConceptLibrary, x: float, n: int = 10) -> None:
    lib.observe([WorldState(tuple(Belief(f"b{i}", {"location": np.array([x, 0.01 * i])}) for i in range(n)))])


@pytest.fixture
def path(tmp_path):
    lib = ConceptLibrary(LOC)
    _add(lib, "T0", 0.1)
    _observe(lib, 0.1)
    return lib.save(tmp_path / "lib.json")


def test_two_writers_from_one_snapshot_keep_both_their_concepts_with_unique_ids(path):
    a = ConceptLibrary.load(path, percepts=LOC)
    b = ConceptLibrary.load(path, percepts=LOC)
    a_new = [_add(a, "A", 0.3), _add(a, "A", 0.35)]
    b_new = [_add(b, "B", 0.5)]
    assert [c.id for c in a_new] == ["c2", "c3"] and b_new[0].id == "c2"

    first = a.save_merged(path)
    second = b.save_merged(path)
    assert first.added == ("c2", "c3") and first.renamed == {}
    assert second.added == ("c4",) and second.renamed == {"c2": "c4"}

    on_disk = ConceptLibrary.load(path, percepts=LOC)
    assert [(c.id, c.task) for c in on_disk] == [("c1", "T0"), ("c2", "A"), ("c3", "A"), ("c4", "B")]
    assert on_disk.to_json()["next_id"] == 5
    # The writer's own objects carry the ids the file gave them, and it now is the file.
    assert b_new[0].id == "c4" and b["c4"] is b_new[0]
    assert [c.id for c in b] == ["c1", "c2", "c3", "c4"]
    np.testing.assert_allclose(on_disk["c4"].model.mean_, b_new[0].model.mean_)


def test_observed_values_of_every_writer_join_the_file(path):
    a = ConceptLibrary.load(path, percepts=LOC)
    b = ConceptLibrary.load(path, percepts=LOC)
    _observe(a, 0.4, n=5)
    _observe(b, 0.6, n=7)
    a.save_merged(path)
    b.save_merged(path)
    xs = ConceptLibrary.load(path, percepts=LOC).reference["location"][:, 0]
    assert sorted(set(np.round(xs, 3))) == [0.1, 0.4, 0.6] and len(xs) == 10 + 5 + 7


def test_start_values_of_every_writer_join_the_files_start_reference(path):
    a = ConceptLibrary.load(path, percepts=LOC)
    b = ConceptLibrary.load(path, percepts=LOC)
    state = lambda x, n: WorldState(tuple(Belief(f"b{i}", {"location": np.array([x, 0.01 * i])}) for i in range(n)))
    a.observe([state(0.4, 5)], [state(0.8, 5)])
    b.observe([state(0.6, 7)])
    a.save_merged(path)
    b.save_merged(path)
    on_disk = ConceptLibrary.load(path, percepts=LOC)
    starts = on_disk.start_reference["location"][:, 0]
    assert sorted(set(np.round(starts, 3))) == [0.1, 0.4, 0.6] and len(starts) == 10 + 5 + 7
    # The end values join only the reference of everything observed.
    assert len(on_disk.reference["location"]) == 10 + 5 + 5 + 7


def test_used_by_and_labels_from_several_writers_all_stay(path):
    teach = ConceptLibrary.load(path, percepts=LOC)
    teach["c1"].used_by.append("T5")
    with ConceptLibrary.editing(path, percepts=LOC) as lib:
        lib.label("c1", "left side")
    teach.save_merged(path)
    c1 = ConceptLibrary.load(path, percepts=LOC)["c1"]
    assert c1.used_by == ["T5"] and c1.label == "left side"


def test_a_change_to_a_concept_another_writer_removed_is_reported_lost(path):
    teach = ConceptLibrary.load(path, percepts=LOC)
    teach["c1"].used_by.append("T5")
    _add(teach, "T5", 0.7)
    with ConceptLibrary.editing(path, percepts=LOC) as lib:
        lib.remove("c1")
    result = teach.save_merged(path)
    assert result.lost == ("c1",) and result.added == ("c2",)
    assert [c.id for c in ConceptLibrary.load(path, percepts=LOC)] == ["c2"]


def test_a_removal_here_removes_it_from_the_file(path):
    lib = ConceptLibrary.load(path, percepts=LOC)
    other = ConceptLibrary.load(path, percepts=LOC)
    _add(other, "B", 0.5)
    other.save_merged(path)
    lib.remove("c1")
    lib.save_merged(path)
    assert [(c.id, c.task) for c in ConceptLibrary.load(path, percepts=LOC)] == [("c2", "B")]


def test_a_new_library_or_one_from_another_file_adds_everything(path, tmp_path):
    fresh = ConceptLibrary(LOC)
    _add(fresh, "N", 0.9)
    _observe(fresh, 0.9, n=3)
    assert fresh.save_merged(path).renamed == {"c1": "c2"}
    elsewhere = ConceptLibrary.load(path, percepts=LOC).save(tmp_path / "copy.json")
    copy = ConceptLibrary.load(elsewhere, percepts=LOC)
    copy.save_merged(path)
    merged = ConceptLibrary.load(path, percepts=LOC)
    assert [c.task for c in merged] == ["T0", "N", "T0", "N"] and len(merged.reference["location"]) == 2 * 13


def test_merging_into_a_file_that_does_not_exist_yet_creates_it(tmp_path):
    lib = ConceptLibrary.load_or_new(tmp_path / "new.json", percepts=LOC)
    _add(lib, "A", 0.2)
    result = lib.save_merged(tmp_path / "new.json")
    assert result.added == ("c1",) and len(ConceptLibrary.load(tmp_path / "new.json", percepts=LOC)) == 1


def test_an_edit_that_fails_leaves_the_file_as_it_was(path):
    before = path.read_bytes()
    with pytest.raises(KeyError), ConceptLibrary.editing(path, percepts=LOC) as lib:
        lib.prune(threshold=1.0)
        lib.label("c99", "nothing")
    assert path.read_bytes() == before


def test_a_file_of_another_percept_set_is_not_merged_into(path):
    other = ConceptLibrary(PerceptSet([PerceptSpec("hue", 3, 0.1)]))
    before = path.read_bytes()
    with pytest.raises(ValueError, match="another percept set"):
        other.save_merged(path)
    assert path.read_bytes() == before


def test_editing_a_library_that_does_not_exist_leaves_nothing_behind(tmp_path):
    with pytest.raises(ValueError, match="no such concept library file"), ConceptLibrary.editing(
        tmp_path / "typo" / "lib.json"
    ):
        pass
    assert list(tmp_path.iterdir()) == []
