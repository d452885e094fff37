"""`grounded render` writes the overhead images and the layout of a seeded random scene."""

import json

import cv2
import numpy as np

from executor.cli import build_parser, main
from executor.world.scenario import SCENARIOS_DIR


def test_render_writes_images_depth_and_layout(tmp_path, capsys):
    out = tmp_path / "render"
    code = main(["render", "--scenario", str(SCENARIOS_DIR / "test_small.scenario.yaml"), "--seed", "3",
                 "--task", "T2", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / n) for n in ("overhead.png", "depth.png", "depth.npy", "layout.json")]
    colour = cv2.imread(str(out / "overhead.png"))
    assert colour.shape == (480, 640, 3) and colour.std() > 20
    depth = np.load(out / "depth.npy")
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    # The table top is 1 m below the camera.
    assert abs(float(np.median(depth[200:280, 40:120])) - 1.0) < 0.03
    document = json.loads((out / "layout.json").read_text())
    assert document["seed"] == 3 and document["task"] == "T2" and document["settled"] is True
    assert set(document["layout"]["objects"]) == set(document["object_poses"])
    # Same seed, same picture.
    again = tmp_path / "again"
    main(["render", "--scenario", str(SCENARIOS_DIR / "test_small.scenario.yaml"), "--seed", "3",
          "--task", "T2", "--out", str(again)])
    assert np.array_equal(cv2.imread(str(again / "overhead.png")), colour)


def test_render_defaults_to_the_default_scenario_and_reports_bad_input(tmp_path, capsys):
    args = build_parser().parse_args(["render", "--out", str(tmp_path)])
    assert args.scenario is None and args.seed == 0
    assert main(["render", "--scenario", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2
    assert "no such scenario file" in capsys.readouterr().err
    assert main(["render", "--task", "T9", "--out", str(tmp_path)]) == 2
    assert "unknown task 'T9'" in capsys.readouterr().err
