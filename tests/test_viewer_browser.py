"""The viewer in a real browser (Debian's chromium, offline): every track and panel drawn, the cursor moves the markers."""

from __future__ import annotations

from pathlib import Path

import pytest

from browser import CHROMIUM, offline_page  # noqa: E402

if CHROMIUM is None:
    pytest.skip("chromium is not installed (apt-get install chromium): browser test not run", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright): browser test not run")

from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.faults import mid_gnss_outage  # noqa: E402
from rtkdr.io.drive import load_drive  # noqa: E402
from rtkdr.replay import run_drive  # noqa: E402
from rtkdr.viewer.html import build_view, write_view  # noqa: E402
from rtkdr.viewer.tracks import default_tracks, run_track  # noqa: E402

TRACKS = ("reference", "GNSS only (single point)", "GNSS+DR", "outage run")

MARKERS_JS = """() => {
  const plan = document.getElementById('plan');
  const out = {};
  plan.data.forEach(t => { if ((t.name || '').startsWith('cursor:')) out[t.name.slice(7)] = [t.x[0], t.y[0]]; });
  return out;
}"""


@pytest.fixture(scope="module")
def view_html(tmp_path_factory) -> Path:
    drive = load_drive(COMMA2K19_DRIVE)
    runs = [run_track(run_drive(drive).track), run_track(run_drive(mid_gnss_outage(drive, 30.0)).track, "outage run", "other")]
    return write_view(tmp_path_factory.mktemp("viewer") / "view.html", drive, build_view(drive, default_tracks(drive, runs)))


def test_viewer_in_chromium(view_html, tmp_path):
    with offline_page("file://", {"width": 1400, "height": 1000}) as (page, errors, attempted):
        page.goto(view_html.as_uri())
        page.wait_for_function("document.getElementById('rtkdr-viewer').dataset.ready === '1'", timeout=30_000)

        counts = page.evaluate("['plan', 'lateral', 'internals'].map(id => document.getElementById(id).data.length)")
        assert counts[0] >= 2 * len(TRACKS) and counts[1] == len(TRACKS) - 1 and counts[2] >= 12, counts
        names = page.evaluate("document.getElementById('plan').data.map(t => t.name)")
        for name in TRACKS:
            assert name in names and f"cursor:{name}" in names
        # every track and panel is really rendered (SVG paths in each plot, not just data)
        for panel in ("plan", "lateral", "internals"):
            assert page.locator(f"#{panel} .main-svg .scatterlayer .trace").count() >= counts[("plan", "lateral", "internals").index(panel)]
        assert page.evaluate("document.getElementById('lateral').data.every(t => t.x.length > 100)")

        # move the cursor with the slider: every marker moves, the time line follows
        slider = page.locator("input#cursor")
        slider.evaluate("(el) => { el.value = 10; el.dispatchEvent(new Event('input')); }")
        before = page.evaluate(MARKERS_JS)
        slider.evaluate("(el) => { el.value = 50; el.dispatchEvent(new Event('input')); }")
        after = page.evaluate(MARKERS_JS)
        assert set(before) == set(after) == set(TRACKS)
        for name in TRACKS:
            assert None not in before[name] + after[name], (name, before[name], after[name])
            moved = ((after[name][0] - before[name][0]) ** 2 + (after[name][1] - before[name][1]) ** 2) ** 0.5
            assert moved > 100.0, (name, moved)  # 40 s at ~18 m/s
        line = page.evaluate("(() => { const s = document.getElementById('internals').layout.shapes; return s[s.length - 1].x0; })()")
        assert line == pytest.approx(50.0)
        assert "50.00 s" in page.locator("#cursor-time").inner_text()
        assert "GNSS+DR" in page.locator("#readout").inner_text()

        shot = tmp_path / "viewer.png"
        page.screenshot(path=str(shot), full_page=True)
        assert shot.stat().st_size > 50_000
    assert attempted == [], f"the page tried to fetch: {attempted}"
    assert errors == [], errors
