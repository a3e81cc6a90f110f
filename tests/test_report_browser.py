"""report.html opened in a real headless browser, at a phone's width and a laptop's.

A real run's report (handover, two strategies, short episodes) is loaded in Chromium
(tests/browser.py drives it over its DevTools pipe): every figure must be decoded,
nothing may be fetched but the file itself (a report read offline must be whole), and
the page must fit its viewport: no sideways scrolling of the page, no image wider than
the screen (a wide table scrolls in its own box).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from browser import Chromium, find_chromium
from helpers import ROOT

from spo_des.scenario import load_scenario
from spo_des.study.run import run_scenario

CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no headless browser to open report.html in: install Debian's chromium package "
    "(.ci/run does: apt-get install chromium)",
)
OVERRIDES = ["replicates=2", "strategies={blocking: {}, spo: {}}", "report.baselines=[blocking]",
             "control.max_steps=40", "edge.calibration.episodes=1"]  # fmt: skip
VIEWPORTS = {"phone": (390, 844, True), "laptop": (1366, 768, False)}


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "handover"
    scenario = load_scenario(ROOT / "scenarios" / "handover.yaml", OVERRIDES)
    run_scenario(scenario, out, jobs=1, report=True)
    return out / "report" / "report.html"


@pytest.fixture(scope="module")
def browser():
    assert CHROMIUM is not None
    with Chromium(CHROMIUM) as chromium:
        yield chromium


@pytest.mark.parametrize("viewport", sorted(VIEWPORTS))
def test_the_report_renders_whole_and_offline(viewport, report, browser):
    width, height, mobile = VIEWPORTS[viewport]
    page = browser.open_page(report, width, height, mobile=mobile)
    figures = sorted((report.parent / "figures").glob("*.png"))
    assert len(figures) >= 7 and len(page.images) == len(figures)
    for image in page.images:
        assert image["complete"] and image["natural"] > 0, image  # decoded
        assert 0 < image["shown"] <= page.viewport_width, image
    assert page.viewport_width == width
    assert page.page_width <= width  # the page itself never scrolls sideways
    assert page.requests and all(url.startswith(("file://", "data:")) for url in page.requests)
    assert page.requests[0] == report.resolve().as_uri()
    assert page.screenshot.startswith(b"\x89PNG")
