"""Simulated teachers: profiles, choices, and demonstrations recorded through the camera."""

import math

import numpy as np
import pytest

from executor.teaching.recording import Recorder, record_dataset
from executor.teaching.teachers import NothingToDemonstrate, TeacherProfile, choose_object, choose_target, load_teachers
from executor.teaching.teaching import teach_task, write_teaching
from executor.world.layout import sample_layout
from executor.world.scenario import SCENARIOS_DIR, load_scenario
from executor.world.tasks import satisfies
from executor.world.typed_yaml import ScenarioError
from learning import ConceptLibrary, TaskGoal

SMALL = SCENARIOS_DIR / "test_small.scenario.yaml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SMALL)


@pytest.fixture(scope="module")
def recorder(scenario):
    return Recorder.for_scenario(scenario)


def test_default_teachers_load():
    teachers = load_teachers()
    assert [t.name for t in teachers.teachers] == ["ann", "ben", "cat", "dan", "eve"]
    assert teachers.demonstrations_per_task == 8
    assert {t.choice for t in teachers.teachers} == {"farthest", "random", "nearest"}


def test_a_misspelt_teacher_key_is_named(tmp_path):
    path = tmp_path / "teachers.yaml"
    path.write_text("teachers:\n  - {name: ann, spred: 0.02}\n")
    with pytest.raises(ScenarioError, match=r"teachers\[0\]\.spred: unknown key; did you mean 'spread'\?") as info:
        load_teachers(path)
    assert str(path) in str(info.value)
    path.write_text("teachers:\n  - {name: ann, choice: closest}\n")
    with pytest.raises(ScenarioError, match=r"teachers\[0\]\.choice: expected one of"):
        load_teachers(path)


def test_farthest_teacher_picks_the_object_farthest_from_the_target(scenario):
    rng = np.random.default_rng(3)
    layout = sample_layout(scenario, rng, task="T4", satisfied_share=0.0)
    objects = layout.truths(scenario)
    ann = TeacherProfile(name="ann", choice="farthest")
    picked = choose_object(objects, "T4", scenario, layout.shelf, ann, rng)
    teabags = [o for o in objects if o.kind == "teabag" and not satisfies(o, scenario.tasks["T4"], scenario, layout.shelf)]
    assert picked.name == max(teabags, key=lambda o: o.X_WO[1, 3]).name  # right side is y < 0: farthest = largest y


def test_target_lands_in_the_region_near_the_preferred_spot(scenario):
    rng = np.random.default_rng(5)
    layout = sample_layout(scenario, rng, task="T2", satisfied_share=0.0)
    objects = layout.truths(scenario)
    moved = next(o for o in objects if o.name == "teabag_green")
    spots = []
    for bias in ([0.8, -0.8], [-0.8, -0.8]):
        profile = TeacherProfile(name="t", bias=bias, spread=0.01, turn="keep", yaw_noise_deg=0.0)
        X = choose_target(moved, [], "T2", scenario, layout.shelf, profile, rng)  # nothing in the way
        assert X[1, 3] < 0 and math.isclose(X[2, 3], scenario.table.top_z + 0.01)
        spots.append(X[:2, 3])
    assert spots[0][0] > spots[1][0] + 0.15  # a far-biased teacher puts it further from the robot
    # Among other objects the spot stays clear of them.
    others = [o for o in objects if o is not moved]
    X = choose_target(moved, others, "T2", scenario, layout.shelf, TeacherProfile(name="t"), rng)
    from executor.world.footprints import convex_distance
    from executor.world.layout import footprint

    outline = footprint(scenario.kinds["teabag"], X[:2, 3], math.atan2(X[1, 0], X[0, 0]))
    for o in others:
        theirs = footprint(scenario.kinds[o.kind], o.X_WO[:2, 3], math.atan2(o.X_WO[1, 0], o.X_WO[0, 0]))
        assert convex_distance(outline, theirs) >= 0.008


def test_nothing_to_demonstrate_is_an_error_not_a_crash(scenario):
    rng = np.random.default_rng(0)
    layout = sample_layout(scenario, rng, task="T3")
    objects = [o for o in layout.truths(scenario) if o.name != "teabag_green"]
    with pytest.raises(NothingToDemonstrate, match="no object of T3"):
        choose_object(objects, "T3", scenario, layout.shelf, TeacherProfile(name="x"), rng)


def test_recorded_demonstrations_are_usable_seeded_and_cached(scenario, recorder, tmp_path):
    ds = record_dataset(scenario, "T1", seed=4, teacher_names=["ann", "cat"], per_teacher=2, recorder=recorder,
                        cache_dir=tmp_path)
    assert len(ds) + len(ds.dropped) == 4 and len(ds) >= 3
    for demo in ds.demonstrations:
        assert demo.task == "T1" and demo.teacher in ("ann", "cat")
        assert len(demo.start) == len(scenario.objects) == len(demo.end)
        assert all(b.truth is not None for b in demo.start.beliefs)
        assert "shelf" in demo.start.landmarks
    # The moved object is the marker, seen on the shelf at the end.
    from learning import analyse_demonstration

    a = analyse_demonstration(ds.demonstrations[0])
    assert a.accepted and a.start_belief.truth == "marker_blue" and "location" in a.changed
    assert a.expectations["location"] == pytest.approx(a.end_belief.values["location"])
    cached = list((tmp_path / "datasets").glob("T1-*.json"))
    assert len(cached) == 1
    again = record_dataset(scenario, "T1", seed=4, teacher_names=["ann", "cat"], per_teacher=2, recorder=None,
                           cache_dir=tmp_path)
    assert again.to_json() == ds.to_json()


def test_the_dataset_cache_keys_on_files_that_exist():
    # A source moved without its glob would leave the cache blind to its changes.
    from executor import PROJECT_ROOT
    from executor.teaching.recording import _SOURCES

    assert all(list(PROJECT_ROOT.glob(pattern)) for pattern in _SOURCES), _SOURCES


def test_teaching_grounds_labelled_concepts(scenario, recorder, tmp_path):
    library = ConceptLibrary()
    result = teach_task("T1", scenario=scenario, seed=1, library=library, transfer=False, teacher_names=["ann"],
                        per_teacher=3, recorder=recorder, cache_dir=None)
    assert result.goal.n_demonstrations >= 2
    # Every term becomes a concept but hE's place in the frame it is not grounded in
    # (docs/learner.md, "One place, one frame") and where the markers start, anywhere on the
    # table, which "any" explains as well in both frames ("What a first task grounds").
    kept = [(t.role, t.percept) for t in (*result.goal.criteria, *result.goal.expectations) if t.concept_id is None]
    assert sorted(kept)[:2] == [("criterion", "location"), ("criterion", "shelf_location")]
    assert len(kept) == 3 and kept[2][0] == "expectation" and kept[2][1] in ("location", "shelf_location")
    assert len(result.new_concepts) == len(result.goal.criteria) + len(result.goal.expectations) - 3
    labels = {(c.base_percept, c.role): c.auto_label for c in result.new_concepts}
    assert labels[("width", "criterion")] == "marker"
    place = next(p for p in ("location", "shelf_location") if (p, "expectation") in labels)
    assert labels[(place, "expectation")] == "on the shelf", labels
    paths = write_teaching(result, tmp_path)
    goal = TaskGoal.load(paths["goal"])
    assert goal.term("expectation", place).label == "on the shelf"
    assert "on the shelf" in paths["summary"].read_text()


def test_a_teacher_with_no_free_spot_first_clears_objects_the_task_does_not_concern():
    from executor.world.tasks import qualifies, rests_in, true_region
    from executor.teaching.teachers import make_room

    scenario = load_scenario(SCENARIOS_DIR / "generalisation.scenario.yaml")
    hugger = next(t for t in load_teachers(SCENARIOS_DIR / "unusual_teachers.yaml").teachers if t.name == "hugger")
    spec = scenario.tasks["T11"]  # the book to the left side, which other objects fill
    rng = np.random.default_rng(3)
    layout = sample_layout(scenario, rng, task="T11", satisfied_share=0.3)
    objects = layout.truths(scenario)
    book = choose_object(objects, "T11", scenario, layout.shelf, hugger, rng)
    others = [o for o in objects if o.name != book.name]
    with pytest.raises(NothingToDemonstrate, match="no free spot"):
        choose_target(book, others, "T11", scenario, layout.shelf, hugger, np.random.default_rng(1))
    moves = make_room(book, objects, "T11", scenario, layout.shelf, hugger, np.random.default_rng(2))
    assert 1 <= len(moves) <= 4
    target = true_region(spec, scenario, layout.shelf)
    by_name = {o.name: o for o in objects}
    for name, X in moves:
        assert not qualifies(by_name[name], spec) and rests_in(by_name[name], target, scenario)
        assert target.signed_distance(X[:2, 3]) < 0  # moved out of the target
    moved = {name: X for name, X in moves}
    cleared = [o if o.name not in moved else type(o)(o.name, o.kind, o.colour, moved[o.name]) for o in others]
    X = choose_target(book, cleared, "T11", scenario, layout.shelf, hugger, np.random.default_rng(3))
    assert target.signed_distance(X[:2, 3]) > 0


def test_a_layout_that_cannot_be_drawn_drops_one_demonstration(scenario, recorder, monkeypatch):
    import executor.teaching.recording as recording
    from executor.world.layout import LayoutError
    from perception.state import DroppedDemonstration

    def undrawable(*args, **kwargs):
        raise LayoutError("no layout of 5 objects found in 50 restarts")

    monkeypatch.setattr(recording, "sample_layout", undrawable)
    result = recorder.demonstrate("T1", TeacherProfile(name="ann"), np.random.default_rng(0), demo_id="T1-ann-1",
                                  satisfied_share=0.3)
    assert isinstance(result, DroppedDemonstration)
    assert result.reason == "the layout could not be drawn: no layout of 5 objects found in 50 restarts"
    assert (result.teacher, result.task) == ("ann", "T1")
