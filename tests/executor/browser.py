"""Opening a replay in headless Chromium (Debian's `chromium`) and checking what it drew."""

import re
import subprocess
import tempfile
from pathlib import Path

import cv2
import numpy as np


def screenshot(html: Path, *, size: tuple[int, int] = (800, 600)) -> tuple[np.ndarray, str]:
    """The page rendered headless (BGR image) and Chromium's log (console messages)."""
    with tempfile.TemporaryDirectory() as profile:
        shot = Path(profile) / "shot.png"
        result = subprocess.run(
            ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--enable-unsafe-swiftshader", "--enable-logging=stderr", "--v=0",
             f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=5000", f"--screenshot={shot}",
             Path(html).resolve().as_uri()],
            capture_output=True, text=True, timeout=120,
        )
        assert shot.is_file(), result.stderr[-2000:]
        image = cv2.imread(str(shot))
    assert image is not None, "Chromium wrote an unreadable screenshot"
    return image, result.stderr


def assert_scene_drawn(html: Path) -> np.ndarray:
    """The replay opens with no uncaught script error and draws the scene: a varied picture
    (robot, table, objects), with the objects' saturated colours in it."""
    image, log = screenshot(html)
    assert not re.search(r"INFO:CONSOLE.*Uncaught", log), log[-2000:]
    assert image.shape[:2] == (600, 800)
    assert float(image.std()) > 20.0
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 500
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    assert np.count_nonzero(hsv[..., 1] > 120) > 200
    return image
