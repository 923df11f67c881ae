"""report.html in headless Chromium: loads offline with no JavaScript error and no network request,
and draws the structure.

The page is driven over the Chrome DevTools Protocol (``_cdp_client``: a stdlib-only
websocket client, since neither websocket-client nor websockets is installed):
Network.requestWillBeSent gives every request the page makes, Runtime/Log events
every exception and error, Page.captureScreenshot the pictures (1400 x 900).
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from _cdp_client import CHROMIUM, Browser
from missionplan.report import REPORT_FILE

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not Path(CHROMIUM).exists(),
                       reason=f"{CHROMIUM} is absent (apt-get install -y chromium)"),
]

ALLOWED_SCHEMES = ("file:", "data:", "blob:", "about:")


def _rgb(png: bytes) -> np.ndarray:
    return (mpimg.imread(io.BytesIO(png), format="png")[:, :, :3] * 255).astype(np.int32)


def _pack(rgb: np.ndarray) -> np.ndarray:
    return (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]


@pytest.fixture(scope="module")
def page_run(small_report: Path):
    """Open the report once; screenshots with and without the structure layers."""
    with Browser(1400, 900) as b:
        run = b.open(small_report / REPORT_FILE, settle_s=4.0, evaluations={
            "n_traces": "document.getElementById('scene3d').data.length",
            "canvases": "document.querySelectorAll('#scene3d canvas').length",
            "title": "document.title",
            "imgs": "Array.from(document.images).filter(i => i.complete && i.naturalWidth === 1600).length",
            "scroll": "document.getElementById('scene3d').scrollIntoView(); window.scrollY",
        })
        b.pump(1.5)
        with_structure = b.screenshot()
        b.evaluate("Plotly.restyle('scene3d', {visible: false}, [0, 1]).then(() => 1)", await_promise=True)
        b.pump(2.0)
        without_structure = b.screenshot()
    return run, with_structure, without_structure


def test_browser__loads_without_errors(page_run) -> None:
    run, _, _ = page_run
    assert run.loaded, "load event never fired"
    assert run.exceptions == [], run.exceptions
    assert run.console_errors == [], run.console_errors
    assert run.log_errors == [], run.log_errors
    assert run.evaluations["n_traces"] >= 10
    assert run.evaluations["canvases"] >= 1
    assert run.evaluations["imgs"] == 4
    assert run.evaluations["title"].startswith("Inspection plan: synthetic box-girder bridge")


def test_browser__no_network_request(page_run) -> None:
    run, _, _ = page_run
    assert run.requests, "no request recorded at all: the Network domain did not report"
    foreign = [u[:100] for u in run.requests if not u.startswith(ALLOWED_SCHEMES)]
    assert foreign == [], f"the page fetched {foreign}"


def test_browser__screenshot_shows_the_structure(page_run) -> None:
    _, with_png, without_png = page_run
    a, b = _rgb(with_png), _rgb(without_png)
    assert a.shape == (900, 1400, 3)
    assert len(np.unique(_pack(a))) > 500, "screenshot has few colours: blank or not rendered"
    changed = np.any(np.abs(a - b) > 30, axis=2)
    assert changed.mean() > 0.02, "hiding the structure layers changed almost nothing: not drawn"
    px = a[changed]
    # the structure's colours: pose-count scale (yellow .. green .. blue-teal) and magenta (no pose)
    lo = np.minimum(px[:, 0], px[:, 2])
    magenta = (lo > 90) & (px[:, 1] < 0.45 * lo) & (np.abs(px[:, 0] - px[:, 2]) < 60)
    scale = (px[:, 1] > 80) & (px[:, 1] >= px[:, 0] - 20) & (px[:, 2] < px[:, 1]) & (np.ptp(px, axis=1) > 50)
    assert magenta.sum() > 300, f"only {magenta.sum()} magenta (never-seen) pixels"
    assert scale.sum() > 1000, f"only {scale.sum()} pose-count coloured pixels"

