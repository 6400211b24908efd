import os

import numpy as np
import pytest
from hypothesis import settings

from morphquad.model.presets import get_preset

# Property tests draw the same examples on every run (a CI result does not depend on luck);
# MORPHQUAD_HYPOTHESIS=explore draws new ones each run, to hunt for cases.
settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile(os.environ.get("MORPHQUAD_HYPOTHESIS", "repeatable"))


@pytest.fixture
def morphing():
    return get_preset("morphing")


@pytest.fixture
def codecs(morphing):
    """The vehicle-side and the companion-side MAVLink codecs of the morphing preset."""
    from morphquad.link.messages import ActuatorScaling, MavlinkCodec

    sc = ActuatorScaling.for_vehicle(morphing)
    return MavlinkCodec(sc, vehicle_side=True), MavlinkCodec(sc, vehicle_side=False)


@pytest.fixture
def cpc():
    return get_preset("cpc")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


HOLE_MAP = """\
name = "hole"
[map]
start = [0.6, 1.5, 1.5]
goal = [5.4, 1.5, 1.5]
bounds_m = [[0, 0, 0], [6, 3, 3]]
voxel_m = 0.04
spacing_m = 0.02
[[map.obstacles]]
kind = "wall"
center = [3.0, 1.5, 1.5]
size = [0.1, 3.0, 3.0]
windows = [{ shape = "circle", center = [0.0, 0.0], radius = 0.17 }]
"""
"""A 6 x 3 x 3 m room split by a wall with one round hole of radius 0.17 m: the contracted
morphing frame (0.11 m + 0.02 m clearance) passes it, the rigid 0.20 m frame cannot."""
TILT_36 = "[limits]\nmax_tilt_deg = 36.0\n"


@pytest.fixture(scope="session")
def hole_map_toml() -> str:
    """The hole map's scenario text, without limits (add waypoints or ``[limits]`` after it)."""
    return HOLE_MAP


@pytest.fixture(scope="session")
def hole_file(tmp_path_factory):
    """The hole map as a scenario file, the controller's 36 deg tilt bound in its ``[limits]``."""
    path = tmp_path_factory.mktemp("hole-map") / "hole.toml"
    path.write_text(HOLE_MAP + TILT_36)
    return path


@pytest.fixture
def offline_page(tmp_path):
    """Load an HTML document from a file in Debian's chromium (driven by playwright), wait for
    plotly's canvas and evaluate JavaScript expressions: ``load(html, *expressions)`` gives
    ``(values, errors, requests, screenshot_png)``.  Skips without playwright or chromium."""
    from pathlib import Path

    pw = pytest.importorskip("playwright.sync_api")
    chromium = Path("/usr/bin/chromium")
    if not chromium.exists():
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")

    def load(html: str, *expressions: str):
        page_file = tmp_path / "interactive_3d.html"
        page_file.write_text(html, encoding="utf-8")
        with pw.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(chromium), args=["--no-sandbox"])
            page = browser.new_page()
            requests, errors = [], []
            page.on("request", lambda r: requests.append(r.url))
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_file.as_uri())
            page.wait_for_selector("#morphquad-3d canvas", timeout=60_000)
            values = [page.evaluate(e) for e in expressions]
            shot = page.screenshot()
            browser.close()
        return values, errors, requests, shot

    return load
