"""State types: JSON round trips, validation that names the field and the file, atomic writes."""

import json
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning.synthetic import make_demonstrations
from perception.files import DataFormatError, write_json_atomic, write_text_atomic
from perception.percepts import BASE_PERCEPTS, PerceptSet, PerceptSpec
from perception.state import Belief, Dataset, Demonstration, WorldState


def _dataset() -> Dataset:
    return Dataset(tuple(make_demonstrations("T2", n=2, teachers=2, seed=3)), meta={"seed": 3})


def _equal_states(a: WorldState, b: WorldState) -> bool:
    return a.to_json() == b.to_json()


def test_dataset_round_trip_through_a_file(tmp_path):
    ds = _dataset()
    path = ds.save(tmp_path / "demos.json")
    again = Dataset.load(path)
    assert again.to_json() == ds.to_json()
    assert again.percepts == BASE_PERCEPTS and again.meta == {"seed": 3}
    assert np.array_equal(again.demonstrations[0].start.beliefs[0]["hue"], ds.demonstrations[0].start.beliefs[0]["hue"])


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(
    values=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=5),
    merged=st.booleans(),
    angle=st.none() | finite,
)
def test_world_state_round_trip_is_identity(values, merged, angle):
    percepts = PerceptSet([PerceptSpec("width", 1, 0.01), PerceptSpec("location", 2, 0.02)])
    beliefs = tuple(
        Belief(f"b{i}", {"width": [w], "location": [x, y]}, merged=merged, axis_angle=angle, grounded={"c1": (1, 0.5)})
        for i, (w, x, y) in enumerate(values)
    )
    state = WorldState(beliefs, time=1.5, issues=("x",), landmarks={"shelf": (0.4, 0.0, 0.1)})
    again = WorldState.from_json(json.loads(json.dumps(state.to_json())), percepts)
    assert _equal_states(state, again)


def _broken(path, edit) -> str:
    data = _dataset().to_json()
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(DataFormatError) as info:
        Dataset.load(path)
    message = str(info.value)
    assert str(path) in message
    return message


def test_wrong_dimension_names_the_field_and_file(tmp_path):
    def edit(d):
        d["demonstrations"][1]["end"]["beliefs"][2]["values"]["hue"] = [0.1] * 15

    message = _broken(tmp_path / "d.json", edit)
    assert "demonstrations[1].end.beliefs[2].values.hue" in message and "expected 16 values, got 15" in message


def test_nan_and_inf_are_refused(tmp_path):
    def edit(d):
        d["demonstrations"][0]["start"]["beliefs"][0]["values"]["location"] = [0.1, float("inf")]

    path = tmp_path / "d.json"
    data = _dataset().to_json()
    edit(data)
    path.write_text(json.dumps(data))  # json writes Infinity
    with pytest.raises(DataFormatError, match=r"values\.location: values must be finite"):
        Dataset.load(path)


def test_unknown_percept_and_missing_field(tmp_path):
    def unknown(d):
        d["demonstrations"][0]["start"]["beliefs"][0]["values"]["colour"] = [1.0]

    assert "unknown percept" in _broken(tmp_path / "a.json", unknown)

    def missing(d):
        del d["demonstrations"][0]["end"]

    assert "demonstrations[0].end: missing field" in _broken(tmp_path / "b.json", missing)

    def unknown_key(d):
        d["demonstrations"][0]["start"]["beliefs"][0]["colour"] = "red"

    assert "unknown keys ['colour']" in _broken(tmp_path / "c.json", unknown_key)


def test_format_version_and_garbage(tmp_path):
    def version(d):
        d["version"] = 99

    assert "version 99" in _broken(tmp_path / "v.json", version)
    path = tmp_path / "g.json"
    path.write_text('{"format": "grounded-goals.dataset", "vers')
    with pytest.raises(DataFormatError, match="not valid JSON.*corrupt or truncated"):
        Dataset.load(path)
    with pytest.raises(DataFormatError, match="no such dataset file"):
        Dataset.load(tmp_path / "missing.json")


def test_percept_specs_validate_quoting_the_value():
    with pytest.raises(ValueError, match="dim=0"):
        PerceptSpec("x", 0, 0.1)
    with pytest.raises(ValueError, match="eps=-1"):
        PerceptSpec("x", 1, -1)
    with pytest.raises(ValueError, match="defined twice"):
        PerceptSet([PerceptSpec("x", 1, 0.1), PerceptSpec("x", 2, 0.1)])
    with pytest.raises(KeyError, match="unknown percept 'colour'"):
        BASE_PERCEPTS["colour"]


def test_duplicate_belief_ids_are_refused():
    with pytest.raises(ValueError, match="unique"):
        WorldState((Belief("b0", {}), Belief("b0", {})))


def test_belief_values_are_read_only():
    b = Belief("b0", {"width": [0.1]})
    with pytest.raises(ValueError):
        b["width"][0] = 3.0
    with pytest.raises(TypeError):
        b.values["width"] = np.zeros(1)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "lib.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(ValueError):
        write_json_atomic(path, {"a": float("nan")})  # refused before anything is written
    with pytest.raises(TypeError):
        write_json_atomic(path, {"a": object()})
    assert json.loads(path.read_text()) == {"a": 1}
    assert sorted(os.listdir(tmp_path)) == ["lib.json"]  # no temporary file left behind
    write_text_atomic(path, "{}")
    assert path.read_text() == "{}"


def test_demonstration_from_a_real_robot_loads_the_same_way(tmp_path):
    # A hand-written file with two percepts, as another lab's robot might produce.
    doc = {
        "format": "grounded-goals.dataset",
        "version": 1,
        "percepts": [{"name": "location", "dim": 2, "eps": 0.02}, {"name": "hue", "dim": 3, "eps": 0.1}],
        "demonstrations": [
            {
                "id": "d1",
                "task": "tidy",
                "teacher": "ann",
                "start": {"beliefs": [{"id": "cup", "values": {"location": [0.1, 0.2], "hue": [1, 0, 0]}}]},
                "end": {"beliefs": [{"id": "cup", "values": {"location": [0.5, 0.2], "hue": [1, 0, 0]}}]},
            }
        ],
    }
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(doc))
    ds = Dataset.load(path)
    assert list(ds.percepts) == ["location", "hue"]
    assert isinstance(ds.demonstrations[0], Demonstration) and ds.demonstrations[0].teacher == "ann"
