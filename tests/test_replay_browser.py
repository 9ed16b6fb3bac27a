"""The saved replay page renders in a real (headless) browser, with the load below the quad.

A synthetic replay (quad drifting at altitude 2 m, load swinging under it) is saved with
``save_replay_html``, opened in headless Chromium with software WebGL, and the screenshot is
checked: the page is not blank, the load's orange and the rotors' blue are on screen, and the
load is drawn below the rotors (altitude up). The same check on an empty Meshcat page must find
neither colour, so the colour test cannot pass on background alone.

Without a Chromium binary the test is skipped, unless the environment variable CI is "true":
then a missing browser is a failure (the CI script installs it).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image

from slung_drake.params import LoadParams, SceneStyle
from slung_drake.report.replay import record_replay, save_replay_html
from slung_drake.simulation.record import FlightRecord
from slung_drake.view.scene import start_meshcat

WIDTH, HEIGHT = 800, 600
# Flags measured to work on the project's machines: software WebGL (SwiftShader; there is no
# GPU), and the background-networking flags, without which Chromium keeps retrying the closed
# network. No --virtual-time-budget: with Debian's Chromium 156.0.8078.149 virtual time never
# advances on a Meshcat page (this one, and the same page written by older versions of the
# package, which rendered under 156.0.8078.73): every start hung until killed. Without it the
# screenshot is taken once the page has loaded and painted, which includes the viewer's first
# WebGL frame (measured: six starts in a row, each 5-7 s, each with the scene drawn).
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    f"--window-size={WIDTH},{HEIGHT}",
)
ATTEMPTS = 3
ATTEMPT_TIMEOUT_S = 90
# Enough pixels to be a drawn object rather than anti-aliasing noise: the load sphere
# (radius 0.2 m at ~4 m) and the four rotor discs cover hundreds of pixels each at 800x600.
MIN_OBJECT_PIXELS = 30


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    if os.environ.get("CI") == "true":
        pytest.fail("CI=true but no chromium binary on PATH (the CI script must install it)")
    pytest.skip("no chromium binary on PATH; install it with `apt-get install -y chromium`")


def _screenshot(browser: str, page: Path, tmp_path: Path,
                painted: Callable[[np.ndarray], bool] = lambda rgb: True) -> np.ndarray:
    """RGB floats in [0, 1], shape (HEIGHT, WIDTH, 3), of ``page`` rendered headless.

    A headless browser can hang (seen with virtual time, above). So each attempt runs in its
    own process group with its own profile, a hung one is killed with all its children, and
    the browser is started again, up to ``ATTEMPTS`` times. The timeout is a hang guard, not a
    speed check: a start takes 5-7 s on a quiet machine, and one took > 35 s under load on 2
    shared cores. A screenshot for which ``painted`` is false (taken, on a loaded machine,
    before the viewer's first frame) is taken again too; the last one is returned whatever it
    shows, for the caller's checks to judge.
    """
    shot = tmp_path / f"{page.stem}.png"
    errors = []
    rgb = None
    for attempt in range(ATTEMPTS):
        command = [browser, *CHROMIUM_FLAGS,
                   f"--user-data-dir={tmp_path / f'profile-{page.stem}-{attempt}'}",
                   f"--screenshot={shot}", page.as_uri()]
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                   text=True, start_new_session=True)
        try:
            _, stderr = process.communicate(timeout=ATTEMPT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            errors.append(f"attempt {attempt + 1}: no exit within {ATTEMPT_TIMEOUT_S} s")
            continue
        if process.returncode == 0 and shot.exists():
            rgb = image.imread(shot)[:, :, :3]
            if painted(rgb):
                return rgb
            continue
        errors.append(f"attempt {attempt + 1}: exit {process.returncode}: {stderr[-1000:]}")
    if rgb is not None:
        return rgb
    pytest.fail("headless Chromium gave no screenshot: " + "; ".join(errors))


def _distinct_colours(rgb: np.ndarray) -> int:
    return len(np.unique((rgb * 255).round().reshape(-1, 3), axis=0))


def _load_mask(rgb: np.ndarray) -> np.ndarray:
    """Shaded versions of the load's orange (1, 0.5, 0): red high, green about half, no blue."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 0.5) & (g > 0.25 * r) & (g < 0.75 * r) & (b < 0.3 * r)


def _rotor_mask(rgb: np.ndarray) -> np.ndarray:
    """Shaded versions of the rotors' blue (0.1, 0.3, 0.95): blue dominant."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (b > 0.4) & (b > 2.0 * r) & (b > 1.5 * g)


def _meshcat_without_axes():
    """A Meshcat on a free port with its world triad hidden (its blue z axis is rotor-blue)."""
    meshcat = start_meshcat(0)
    meshcat.SetProperty("/Axes", "visible", False)
    return meshcat


def _swinging_load_replay() -> tuple[FlightRecord, np.ndarray]:
    """The flight and its reference path."""
    t = np.linspace(0.0, 4.0, 201)
    l = LoadParams().cable_length
    quad = np.stack([0.25 * t, 0.0 * t, -2.0 + 0.0 * t], axis=1)
    swing = 0.4 * np.cos(2.8 * t)  # rad, near the hover pendulum frequency
    load = quad + np.stack([l * np.sin(swing), 0.0 * t, l * np.cos(swing)], axis=1)
    euler = np.stack([0.0 * t, -0.1 * np.sin(2.8 * t), 0.0 * t], axis=1)
    return FlightRecord(t, quad, load, quad_euler=euler), quad[::20]


def test_replay_page_renders_quad_and_load_in_chromium(tmp_path):
    browser = _chromium()
    meshcat = _meshcat_without_axes()
    flight, reference_path = _swinging_load_replay()
    record_replay(meshcat, flight, fps=30.0, style=SceneStyle(load_radius=0.2),
                  reference_path=reference_path)
    page = save_replay_html(meshcat, tmp_path / "replay.html")
    rgb = _screenshot(browser, page, tmp_path, painted=lambda shot: min(
        _load_mask(shot).sum(), _rotor_mask(shot).sum()) >= MIN_OBJECT_PIXELS)

    empty = save_replay_html(_meshcat_without_axes(), tmp_path / "empty.html")
    blank = _screenshot(browser, empty, tmp_path)

    assert rgb.shape == (HEIGHT, WIDTH, 3)
    # Not blank: a page that failed to render is one flat colour (std 0); the scene's shaded
    # objects add many colours to the empty page's background gradient (measured: about 4200
    # distinct colours against 440 for the empty page).
    assert rgb.std() > 0.05
    assert _distinct_colours(rgb) > 2 * _distinct_colours(blank)
    load, rotors = _load_mask(rgb), _rotor_mask(rgb)
    assert load.sum() >= MIN_OBJECT_PIXELS and rotors.sum() >= MIN_OBJECT_PIXELS
    # Altitude up on screen: the load (1.5 m below the quad) is drawn lower (larger row index)
    # than the rotors, by far more than the sphere's own size.
    load_row = np.nonzero(load)[0].mean()
    rotor_row = np.nonzero(rotors)[0].mean()
    assert load_row - rotor_row > 20.0

    # Neither object colour appears on the empty page.
    assert _load_mask(blank).sum() == 0 and _rotor_mask(blank).sum() == 0
