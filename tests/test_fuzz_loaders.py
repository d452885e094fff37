"""Fuzzing the file loaders: any input loads into a valid object or fails with the
product's own DataFormatError, never a bare traceback from deep inside."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from learning import ConceptLibrary, GoalLearner, TaskGoal
from learning.synthetic import make_demonstrations
from perception.files import DataFormatError
from perception.state import Dataset

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            yield from _paths(v, prefix + (i,))


@st.composite
def mutated(draw, document):
    doc = json.loads(json.dumps(document))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[path[-1]] = draw(json_values)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=6))] = draw(json_values)
        else:
            parent.append(draw(json_values))
    return doc


def _dataset_doc():
    return Dataset(tuple(make_demonstrations("T1", n=1, teachers=2, seed=0))).to_json()


def _library_and_goal_docs():
    library = ConceptLibrary()
    learner = GoalLearner().fit(make_demonstrations("T2", n=2, teachers=2, seed=0))
    learner.ground(library)
    return library.to_json(), learner.goal_.to_json()


DATASET = _dataset_doc()
LIBRARY, GOAL = _library_and_goal_docs()
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _load(tmp_path, doc, loader):
    path = tmp_path / "f.json"
    path.write_text(json.dumps(doc))
    try:
        return loader(path)
    except DataFormatError as err:
        assert str(path) in str(err)
        return None


@FUZZ
@given(doc=mutated(DATASET))
def test_dataset_loader(tmp_path, doc):
    ds = _load(tmp_path, doc, Dataset.load)
    if ds is not None:
        for d in ds.demonstrations:
            for b in d.start.beliefs + d.end.beliefs:
                assert all(np.all(np.isfinite(v)) and v.shape == (ds.percepts[n].dim,) for n, v in b.values.items())


@FUZZ
@given(doc=mutated(LIBRARY))
def test_library_loader(tmp_path, doc):
    lib = _load(tmp_path, doc, ConceptLibrary.load)
    if lib is not None:
        for c in lib:
            assert np.all(c.model.tau_ > 0) and c.base_percept in lib.percepts
            c.evaluate(c.model.mean_)


@FUZZ
@given(doc=mutated(GOAL))
def test_goal_loader(tmp_path, doc):
    goal = _load(tmp_path, doc, TaskGoal.load)
    if goal is not None:
        for t in goal.criteria + goal.expectations:
            t.model.evaluate(t.model.mean_)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200) | st.binary(max_size=100).map(lambda b: b.decode("latin-1")))
def test_arbitrary_text_is_a_clear_error(tmp_path, text):
    path = tmp_path / "f.json"
    path.write_text(text, encoding="utf-8")
    for loader in (Dataset.load, ConceptLibrary.load, TaskGoal.load):
        # No text of this kind is a valid file: each loader refuses it with an error that
        # names the file and what is wrong in it (never another exception, never success).
        with pytest.raises(DataFormatError) as caught:
            loader(path)
        message = str(caught.value)
        assert message.startswith(f"{path}: ") and caught.value.field and len(caught.value.problem) > 10, message


SCENARIO_TEXT = (Path(__file__).resolve().parents[1] / "scenarios" / "default.scenario.yaml").read_text()
SCENARIO_LINES = SCENARIO_TEXT.splitlines()
line_edits = st.lists(
    st.tuples(
        st.integers(0, len(SCENARIO_LINES) - 1),
        st.sampled_from(["delete", "duplicate", "garble_value", "misspell_key", "dedent", "insert"]),
        st.text(alphabet="abc:{}[]-!# 0123456789.,'\"", max_size=8),
    ),
    min_size=1,
    max_size=3,
)


def _edit_scenario(edits) -> str:
    lines = list(SCENARIO_LINES)
    for index, action, junk in edits:
        index %= len(lines)
        line = lines[index]
        if action == "delete":
            del lines[index]
        elif action == "duplicate":
            lines.insert(index, line)
        elif action == "garble_value" and ":" in line:
            key, _, _ = line.partition(":")
            lines[index] = f"{key}: {junk}"
        elif action == "misspell_key" and ":" in line:
            key, sep, rest = line.partition(":")
            lines[index] = key + junk.replace(":", "") + sep + rest
        elif action == "dedent":
            lines[index] = line.lstrip()
        else:
            lines.insert(index, junk)
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=line_edits)
def test_scenario_loader(tmp_path, edits):
    from executor.world.typed_yaml import ScenarioError
    from executor.world.scenario import load_scenario

    path = tmp_path / "edited.scenario.yaml"
    path.write_text(_edit_scenario(edits))
    try:
        scenario = load_scenario(path)
    except ScenarioError as err:
        assert str(path) in str(err)
        return
    assert scenario.table.top_z > 0 and scenario.plant_config.time_step > 0
    for obj in scenario.objects:
        assert obj.kind in scenario.kinds and obj.colour in scenario.colours


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=120))
def test_teachers_loader(tmp_path, text):
    from executor.world.typed_yaml import ScenarioError
    from executor.teaching.teachers import load_teachers

    path = tmp_path / "teachers.yaml"
    path.write_text(text)
    try:
        load_teachers(path)
    except ScenarioError as err:
        assert str(path) in str(err)
