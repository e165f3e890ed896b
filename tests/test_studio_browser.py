"""rtkdr studio in a real browser (Debian's chromium, headless, loopback only): edit, run, look; epoch replay; video sync."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from browser import CHROMIUM, offline_page

if CHROMIUM is None:
    pytest.skip("chromium is not installed (apt-get install chromium): browser test not run", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install playwright): browser test not run")
uvicorn = pytest.importorskip("uvicorn", reason="the studio needs uvicorn: pip install 'rtkdr[studio]'")

from test_studio_api import VIDEO_OFFSET_S, drive_with_video

from rtkdr.studio.app import create_app
from rtkdr.studio.server import allowed_hosts
from rtkdr.studio.state import Studio

AUTOPLAY = ("--autoplay-policy=no-user-gesture-required",)  # the video test plays without a click

PLAN_TRACE_X = ("(name) => { const t = document.getElementById('plan').data.find(d => d.name === name); "
                "return t ? Array.from(t.x, (v) => (v === null || Number.isNaN(v)) ? null : v) : null; }")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = drive_with_video(tmp_path_factory.mktemp("studio-browser") / "rav4-video")
    st = Studio([folder])
    port = free_port()
    app = create_app(st, allowed_hosts("127.0.0.1", False))  # helper C (27.1): the page needs the start's token (below)
    st.page_query = "/?token=" + app.state.token
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    t_end = time.monotonic() + 20
    while not srv.started:
        assert th.is_alive() and time.monotonic() < t_end, "the studio server did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", st
    srv.should_exit = True
    th.join(10)


def set_param(page, key: str, value: str) -> None:
    page.evaluate("([k, v]) => { const el = document.querySelector(`#params [data-key=\"${k}\"]`); el.value = v; "
                  "el.dispatchEvent(new Event('change')); }", [key, value])


def run_and_wait(page) -> int:
    before = int(page.evaluate("document.body.dataset.viewRun || 0"))
    page.click("#run")
    page.wait_for_function(f"parseInt(document.body.dataset.viewRun || 0) > {before}", timeout=30_000)
    return int(page.evaluate("document.body.dataset.viewRun"))


def test_studio_in_chromium(server):
    base, st = server
    with offline_page(base, {"width": 1500, "height": 1000}, AUTOPLAY) as (page, errors, outside):
        page.goto(base + st.page_query)
        page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
        n_inputs = page.locator("#params [data-key]").count()
        # a choice parameter is a dropdown of its choices (the valid range the parameter table gives)
        assert page.evaluate("""[...document.querySelectorAll('#params select[data-key="fusion.method"] option')].map(o => o.value)""") \
            == ["ekf", "paper", "graph"]
        assert n_inputs == len(__import__("rtkdr.core", fromlist=["Params"]).Params().rows())

        # 1. paper fusion, run; then a strict validation.max_error_m, run: the current track and the metrics move
        set_param(page, "fusion.method", "paper")
        run_and_wait(page)
        first_x = page.evaluate(PLAN_TRACE_X, "current run")
        first_lat = page.locator('#metrics tr[data-metric="lat_rms_m"] td.cur').inner_text()
        set_param(page, "validation.max_error_m", "0.15")
        page.wait_for_function("document.getElementById('diff').textContent.includes('validation.max_error_m')")
        run_and_wait(page)
        cur_x = page.evaluate(PLAN_TRACE_X, "current run")
        prev_x = page.evaluate(PLAN_TRACE_X, "previous run")
        assert prev_x == first_x and cur_x != first_x
        lat_row = page.locator('#metrics tr[data-metric="lat_rms_m"]')
        assert lat_row.locator("td.cur").inner_text() != first_lat
        assert lat_row.locator("td.worse").count() == 1  # the change, coloured worse
        assert page.locator("#plan .scatterlayer .trace").count() >= 8
        cycle_s = page.evaluate("window.rtkdrStudio.lastCycleS")
        print(f"\nchange-run-look cycle in the browser: {cycle_s:.2f} s")

        # an invalid edit is refused on the page, naming the key
        set_param(page, "validation.max_error_m", "-3")
        page.wait_for_function("document.getElementById('param-error').textContent.includes('validation.max_error_m')")
        assert page.locator('#params input[data-key="validation.max_error_m"].invalid').count() == 1
        set_param(page, "validation.max_error_m", "0.15")
        page.wait_for_function("document.getElementById('param-error').textContent === ''")
        assert errors == ["Failed to load resource: the server responded with a status of 400 (Bad Request)"]  # the refused check
        errors.clear()

        # the internal variables are drawn when their panel is opened
        page.click("#internals-box summary")
        page.wait_for_function("(document.getElementById('internals').data || []).length >= 12", timeout=10_000)

        # zoomed in, the plan holds the window at full resolution (level of detail): more of the run's samples in it
        page.evaluate("""() => { const gd = document.getElementById('plan'), t = gd.data.find(d => d.name === 'current run');
          const k = Math.floor(t.x.length / 2); window._mid = [t.x[k], t.y[k]]; window.rtkdrStudio.detailShown = 0;
          return Plotly.relayout(gd, {'xaxis.range': [t.x[k] - 15, t.x[k] + 15], 'yaxis.range': [t.y[k] - 15, t.y[k] + 15]}); }""")
        page.wait_for_function("window.rtkdrStudio.detailShown > 0", timeout=10_000)
        inside = """(w) => { const gd = document.getElementById('plan'), i = gd.data.findIndex(t => t.name === 'current run');
          const X = w ? window.rtkdrStudio.overview[i].x : gd.data[i].x, Y = w ? window.rtkdrStudio.overview[i].y : gd.data[i].y;
          let n = 0; for (let k = 0; k < X.length; k++) if (Math.abs(X[k] - window._mid[0]) < 15 && Math.abs(Y[k] - window._mid[1]) < 15) n++;
          return n; }"""
        n_detail, n_overview = page.evaluate(inside, False), page.evaluate(inside, True)
        assert n_detail > n_overview > 0, (n_detail, n_overview)

        # 2. click a GNSS fix on the plan: its interval-DR replay is drawn
        # zoomed in on a fix (as a user would, so no other track is within a pixel of it), then clicked
        page.evaluate("""() => {
          const gd = document.getElementById('plan');
          const tr = gd.data.find(t => (t.name || '').startsWith('GNSS fix'));
          const k = Math.floor(tr.x.length * 0.6);
          window._fix = [tr.x[k], tr.y[k]];
          return Plotly.relayout(gd, {'xaxis.range': [tr.x[k] - 4, tr.x[k] + 4], 'yaxis.range': [tr.y[k] - 4, tr.y[k] + 4]});
        }""")
        page.evaluate("window.scrollTo(0, 0)")  # opening the internals scrolled the page down
        target = page.evaluate("""() => {
          const gd = document.getElementById('plan'), L = gd._fullLayout, box = gd.getBoundingClientRect();
          return {x: box.left + L._size.l + L.xaxis.l2p(window._fix[0]), y: box.top + L._size.t + L.yaxis.l2p(window._fix[1])};
        }""")
        page.mouse.move(target["x"], target["y"])
        page.mouse.click(target["x"], target["y"])
        page.wait_for_function("document.getElementById('plan').data.some(t => t.name === 'interval DR' && t.x.length >= 3)", timeout=10_000)
        info = page.locator("#epoch-info").inner_text()
        # the engine's own record: the label says what happened, then the base, the error against its threshold, the gate
        first = info.splitlines()[0]
        assert first.startswith(("applied", "interval DR disagrees at this epoch", "not yet validated", "not validated")), info
        assert "base: GPS heading" in info and "-fix fit" in info and " vs threshold " in info and "decision:" in info, info
        assert "5-fix fit" in info  # the paper fusion's window, said as it is
        n_overlay = page.evaluate("document.getElementById('plan').data.filter(t => (t.name || '').startsWith('interval DR')).length")
        assert n_overlay == 5
        # the trust window: one row per epoch (validation.consecutive_epochs), each error against its own threshold
        assert page.locator("#epoch-window tr td").count() >= 4

        # the table of the not-applied fixes: sorted by a header, a row clicked debugs that fix
        n_rows = page.locator("#fix-table tbody tr").count()
        assert n_rows == len(st.slots[0].replayer(st.slots[0].current).rejected())
        page.click('#fix-table th[data-key="error_m"]')
        errs = page.evaluate("[...document.querySelectorAll('#fix-table tbody tr td:nth-child(3)')].map(td => td.textContent)")
        finite = [float(e) for e in errs if e != "-"]
        assert finite == sorted(finite) and finite, errs
        row = page.locator("#fix-table tbody tr").first
        idx = row.get_attribute("data-index")
        row.click()
        page.wait_for_function(f"document.getElementById('epoch').dataset.index === '{idx}'")
        assert page.locator("#fix-table tr.sel").get_attribute("data-index") == idx

        # step through the rejected fixes: each one's replay in turn, the overlay replaced, not stacked
        page.select_option("#reject-reason", "validation: interval DR disagrees")
        page.click("#reject-next")
        page.wait_for_function("document.getElementById('reject-count').textContent.startsWith('1 of')")
        page.wait_for_function("document.getElementById('epoch-info').textContent.includes('not applied: validation: interval DR disagrees')")
        i1 = page.evaluate("document.getElementById('epoch').dataset.index")
        page.click("#reject-next")
        page.wait_for_function(f"document.getElementById('epoch').dataset.index !== '{i1}'")
        assert page.evaluate("document.getElementById('plan').data.filter(t => (t.name || '').startsWith('interval DR')).length") == 5

        # the time cursor: drawn over the plan (no redraw), where the current run's own trace was at that time
        page.evaluate("Plotly.relayout('plan', {'xaxis.autorange': true, 'yaxis.autorange': true})")
        page.wait_for_function("window.rtkdrStudio.detailShown === 0", timeout=10_000)  # zoomed out: the overview is back
        page.evaluate("() => { const s = document.getElementById('cursor'); s.value = 30; s.dispatchEvent(new Event('input')); }")
        got = page.evaluate("""() => {
          const gd = document.getElementById('plan'), L = gd._fullLayout;
          const c = gd.querySelector('svg.rtkdr-cursor circle[data-name="current run"]');
          const tr = gd._fullData.find(t => t.name === 'current run');
          let k = 0; for (let i = 0; i < tr.customdata.length; i++) if (Math.abs(tr.customdata[i] - 30) < Math.abs(tr.customdata[k] - 30)) k = i;
          return {vis: c.getAttribute('visibility'), cx: +c.getAttribute('cx'), cy: +c.getAttribute('cy'),
                  ex: L._size.l + L.xaxis.l2p(tr.x[k]), ey: L._size.t + L.yaxis.l2p(tr.y[k])};
        }""")
        assert got["vis"] == "visible" and abs(got["cx"] - got["ex"]) < 4 and abs(got["cy"] - got["ey"]) < 4, got

        # 3. video: cursor -> video.currentTime, video -> cursor
        page.wait_for_function("document.getElementById('video').readyState >= 1", timeout=15_000)
        start = st.slots[0].drive.t_range_s[0] + VIDEO_OFFSET_S
        t0 = page.evaluate("window.rtkdrStudio.V.t0_unix_s")
        for x in (20.0, 41.5):
            page.evaluate(f"() => {{ const s = document.getElementById('cursor'); s.value = {x}; s.dispatchEvent(new Event('input')); }}")
            want = t0 + x - start
            page.wait_for_function(f"Math.abs(document.getElementById('video').currentTime - {want}) < 0.05", timeout=10_000)
        assert not page.locator("#video-outside").is_visible()  # inside the video: no note
        # before the video's start (it starts 1.5 s into the drive): the panel says so and the stale frame is dimmed
        page.evaluate("() => { const s = document.getElementById('cursor'); s.value = 0.5; s.dispatchEvent(new Event('input')); }")
        note = page.locator("#video-outside")
        assert note.is_visible() and "no video at 0.50 s: it starts at" in note.inner_text()
        assert page.locator("#video.outside").count() == 1
        page.evaluate("document.getElementById('video').currentTime = 12.0")
        want_x = start + 12.0 - t0
        page.wait_for_function(f"Math.abs(parseFloat(document.getElementById('cursor').value) - {want_x}) < 0.06", timeout=10_000)
        check_layout_and_colours(page)
    assert not outside, f"the page fetched from outside the studio: {outside}"
    assert not errors, errors


BOXES = """() => Object.fromEntries(['plan', 'lateral', 'metrics', 'videobox'].map((id) => {
    const r = document.getElementById(id).getBoundingClientRect(); return [id, [r.left, r.top, r.right, r.bottom]]; }))"""


def _apart(a, b) -> bool:
    return a[2] <= b[0] + 1 or b[2] <= a[0] + 1 or a[3] <= b[1] + 1 or b[3] <= a[1] + 1


def check_layout_and_colours(page) -> None:
    """1280 x 720: the metrics in view without scrolling; 1600 -> 1280 -> 1024 x 768: the plan keeps its width and the
    plots do not overlap; green and red say better / worse only (the colour key on the page says so)."""
    page.evaluate("window.scrollTo(0, 0)")
    key = page.locator("#colour-key").inner_text()
    assert "metrics: better" in key and "metrics: worse" in key and "current run" in key
    colours = page.evaluate("""() => document.getElementById('plan')._fullData.map((t) => [t.name, (t.line || {}).color, (t.marker || {}).color])""")
    used = {c for _, lc, mc in colours for c in (lc, mc) if isinstance(c, str)}
    assert not used & {"#2ca02c", "#d62728"}, colours  # reserved for better / worse
    by_name = {n: lc or mc for n, lc, mc in colours}
    trusted = next(v for k, v in by_name.items() if k.startswith("GNSS trusted"))
    assert len({by_name["current run"], by_name["reference"], trusted, next(v for k, v in by_name.items() if k.startswith("GNSS only"))}) == 4
    for size in ({"width": 1600, "height": 1000}, {"width": 1280, "height": 720}, {"width": 1024, "height": 768}):
        page.set_viewport_size(size)
        page.wait_for_timeout(400)  # plotly's responsive resize
        page.evaluate("window.scrollTo(0, 0)")
        b = page.evaluate(BOXES)
        plan_w = b["plan"][2] - b["plan"][0]
        svg_w = page.evaluate("document.querySelector('#plan .main-svg').getBoundingClientRect().width")
        assert plan_w >= 420 and abs(svg_w - plan_w) < 3 and _apart(b["plan"], b["lateral"]), (size, b, svg_w)
        if size["height"] == 720:
            assert b["metrics"][3] <= 720 and _apart(b["plan"], b["videobox"]), b
            assert page.locator('#metrics tr[data-metric="lat_rms_m"]').is_visible()
