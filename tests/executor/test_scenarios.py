"""Every scenario file loads and builds; mistakes in a file are reported by file and key."""

import numpy as np
import pytest

from executor.world.diagram import build_world
from executor.world.layout import LayoutError, sample_layout
from executor.world.scenario import DEFAULT_SCENARIO, SCENARIOS_DIR, load_scenario, validate
from executor.world.typed_yaml import ScenarioError

SCENARIO_FILES = sorted(SCENARIOS_DIR.glob("*.scenario.yaml"))


def test_the_default_and_the_small_scenario_exist():
    names = {p.name for p in SCENARIO_FILES}
    assert {"default.scenario.yaml", "test_small.scenario.yaml"} <= names


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_every_scenario_file_loads_and_builds(path):
    scenario = load_scenario(path)
    world = build_world(scenario)
    context = world.create_context()
    assert len(world.object_names) == len(scenario.objects) >= 1
    # The paper's T1 and T2, which ground every suite's library, and maybe more.
    assert {"T1", "T2"} <= set(scenario.tasks)
    rgb, depth = world.render(context)
    assert rgb.shape == (scenario.camera.height, scenario.camera.width, 3)
    assert np.isfinite(depth).mean() > 0.5


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_every_task_of_every_scenario_file_has_layouts_to_draw(path):
    # An over-full scenario fails here, not as demonstrations and held-out scenes dropped.
    scenario = load_scenario(path)
    for task in scenario.tasks:
        drawn = 0
        for seed in range(5):
            try:
                sample_layout(scenario, np.random.default_rng([seed, 7]), task=task, satisfied_share=0.5)
                drawn += 1
            except LayoutError:
                pass
        assert drawn >= 4, f"{path.name}: only {drawn} of 5 layouts of {task} could be drawn"


def test_default_scenario_matches_the_paper():
    scenario = load_scenario()
    assert scenario.source_path == str(DEFAULT_SCENARIO)
    assert 8 <= len(scenario.objects) <= 12
    assert {o.kind for o in scenario.objects} == {"teabag", "marker", "pill_bottle", "book"}
    assert "green" in {o.colour for o in scenario.objects if o.kind == "teabag"}
    assert scenario.table.top_z == 0.75
    assert scenario.plant_config.discrete_contact_approximation in ("lagged", "sap")
    t = scenario.tasks
    assert (t["T1"].kinds, t["T1"].target) == (["marker"], "shelf_top")
    assert (t["T2"].colours, t["T2"].target) == (["green"], "table_right")
    assert (t["T3"].kinds, t["T3"].colours, t["T3"].target) == (["teabag"], ["green"], "shelf_top")
    assert (t["T4"].kinds, t["T4"].colours, t["T4"].target) == (["teabag"], [], "table_right")
    assert (t["T5"].source, t["T5"].kinds, t["T5"].target) == ("shelf", [], "table_left")


@pytest.mark.parametrize(
    "text, key, suggestion",
    [
        ("tabel: {top_z: 0.7}\n", "tabel", "table"),
        ("table: {top_zz: 0.7}\n", "table.top_zz", "top_z"),
        ("camera: {widht: 320}\n", "camera.widht", "width"),
        ("plant_config: {time_stpe: 0.001}\n", "plant_config.time_stpe", "time_step"),
        ("tasks: {T1: {kind: [marker]}}\n", "tasks.T1.kind", "kinds"),
        ("objects: [{name: a, kind: teabag, colour: red, fle: x.sdf}]\n", "objects[0].fle", "file"),
        ("camera: {X_PB: {rotation: !Rpy {dge: [0, 0, 0]}}}\n", "camera.X_PB.rotation.dge", "deg"),
    ],
)
def test_a_misspelt_key_names_the_file_the_key_and_the_fix(tmp_path, text, key, suggestion):
    path = tmp_path / "bad.scenario.yaml"
    path.write_text(f"base: {DEFAULT_SCENARIO}\n{text}")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert str(path) in message and key in message and repr(suggestion) in message, message


def test_values_of_the_wrong_kind_are_named(tmp_path):
    path = tmp_path / "bad.scenario.yaml"
    path.write_text(f"base: {DEFAULT_SCENARIO}\ntable: {{top_z: high}}\n")
    with pytest.raises(ScenarioError, match=r"bad.scenario.yaml: table.top_z: expected a number"):
        load_scenario(path)
    path.write_text(f"base: {DEFAULT_SCENARIO}\ntasks: {{T1: {{target: shelf}}}}\n")
    with pytest.raises(ScenarioError, match=r"tasks.T1.target: 'shelf' is not one of .*did you mean 'shelf_top'"):
        load_scenario(path)
    path.write_text(f"base: {DEFAULT_SCENARIO}\nplant_config: {{discrete_contact_approximation: tamsi}}\n")
    with pytest.raises(ScenarioError, match="tamsi"):
        load_scenario(path)


def test_missing_malformed_and_cyclic_files(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.yaml")
    bad = tmp_path / "broken.scenario.yaml"
    bad.write_text("table: {top_z: [0.7\n")
    with pytest.raises(ScenarioError, match=r"broken.scenario.yaml: line \d+ column \d+: malformed YAML"):
        load_scenario(bad)
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("base: b.yaml\n")
    b.write_text("base: a.yaml\n")
    with pytest.raises(ScenarioError, match="cycle"):
        load_scenario(a)


def test_overrides_and_validation():
    scenario = load_scenario(overrides="plant_config: {time_step: 0.005}\nname: fast\n")
    assert scenario.plant_config.time_step == 0.005 and scenario.name == "fast"
    with pytest.raises(ScenarioError, match=r"\(overrides\): shelf.hieght: unknown key; did you mean 'height'"):
        load_scenario(overrides="shelf: {hieght: 0.1}")
    scenario.objects[0].kind = "bottle"
    with pytest.raises(ScenarioError, match=r"objects\[0\].kind: 'bottle' is not one of"):
        validate(scenario)


def test_a_model_that_does_not_match_the_scenario_is_refused():
    scenario = load_scenario(overrides="table: {size: [0.5, 0.9]}")
    with pytest.raises(ScenarioError, match="table.size"):
        build_world(scenario)


def test_a_yaml_tag_where_no_variant_is_chosen_is_named(tmp_path):
    # Found by the loader fuzzing: Drake's YAML reader raised its own error for "name: !0".
    bad = tmp_path / "tag.scenario.yaml"
    bad.write_text(DEFAULT_SCENARIO.read_text().replace("name: default", "name: !0", 1))
    with pytest.raises(ScenarioError, match=r"tag.scenario.yaml: line 5 column 7: malformed YAML"):
        load_scenario(bad)
