"""rtkdr studio, runs you can compare (issue 27.2): history, pinned baseline, difference plot, one run at a time per drive,
cancel, run all's results as the drives' runs; in Chromium: the runs panel, the refitted axes, the URL's parameters,
and 27.1's page side (the token from the URL, no plotly cloud button; one browser session for both)."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the studio needs starlette: pip install 'rtkdr[studio]'")
pytest.importorskip("httpx", reason="starlette's TestClient needs httpx")

from starlette.testclient import TestClient  # noqa: E402

from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.studio.app import create_app  # noqa: E402
from rtkdr.studio.guard import TOKEN_HEADER  # noqa: E402
from rtkdr.studio.jobs import CANCELLED, DONE  # noqa: E402
from rtkdr.studio.state import KEEP_RUNS, Studio  # noqa: E402

STRICT = {"fusion.method": "paper", "validation.max_error_m": "0.15"}  # refuses most fixes: drifts metres away


@pytest.fixture(scope="module")
def studio():
    st = Studio([COMMA2K19_DRIVE])
    yield st
    st.queue.shutdown()


@pytest.fixture(scope="module")
def client(studio):
    app = create_app(studio)
    with TestClient(app, headers={TOKEN_HEADER: app.state.token}) as c:
        yield c


def run(client, studio, edits: dict) -> int:
    r = client.post("/api/run", json={"drive": 0, "edits": edits})
    assert r.status_code == 200, r.text
    job = studio.queue.wait(r.json()["job_id"])
    assert job.status == DONE, job.error
    return job.result["run_id"]


def test_history_baseline_and_difference(client, studio):
    a = run(client, studio, {})
    b = run(client, studio, {})
    r = client.get("/api/runs/0").json()
    assert [h["run_id"] for h in r["history"]][:2] == [b, a] and (r["current_run_id"], r["baseline_run_id"]) == (b, a)
    d = r["difference"]
    assert (d["current_run_id"], d["baseline_run_id"]) == (b, a) and len(d["diff_m"]) > 500
    assert d["max_abs_m"] == 0.0  # the same parameters: the same track, to the bit (known answer)
    assert r["history"][0]["diff_vs_baseline"] == []  # and no parameter differs

    assert client.post("/api/baseline", json={"drive": 0, "run_id": a}).json()["pinned_run_id"] == a
    c = run(client, studio, STRICT)
    r = client.get("/api/runs/0").json()
    assert (r["current_run_id"], r["baseline_run_id"], r["pinned_run_id"]) == (c, a, a)  # pinned: not the run before (b)
    top = r["history"][0]
    assert top["overrides"] == STRICT and top["source"] == "run" and top["finished_unix_s"] > time.time() - 120
    assert {x["key"]: (x["was"], x["now"]) for x in top["diff_vs_baseline"]} == {
        "fusion.method": ("default", "paper"), "validation.max_error_m": ("default", "0.15")}
    diff = np.array(r["difference"]["diff_m"], dtype=float)
    assert np.nanmax(diff) > 5.0 and r["difference"]["max_abs_m"] == pytest.approx(np.nanmax(np.abs(diff)), abs=1e-3)

    v = client.get("/api/view/0").json()  # every panel: current vs the pinned baseline, named so
    assert v["runs"]["baseline"]["run_id"] == a and v["runs"]["pinned_run_id"] == a
    assert f"baseline: run {a}" in v["track_names"] and "previous run" not in v["track_names"]
    lat = {t["name"] for t in v["figures"]["lateral"]["data"]}
    assert {f"baseline: run {a}", "current run"} <= lat
    internals = [t.get("name", "") for t in client.get("/api/internals/0").json()["figure"]["data"]]
    assert f"baseline: run {a}: mode" in internals and not any(n.startswith("previous run") for n in internals)
    rows = {m["metric"]: m for m in v["metrics"]}
    base_metrics = studio.slots[0].run(a).metrics
    assert rows["lat_rms_m"]["previous"] == pytest.approx(base_metrics["lat_rms_m"]) and rows["lat_rms_m"]["verdict"] == "worse"

    assert client.post("/api/baseline", json={"drive": 0, "run_id": 99999}).status_code == 404
    client.post("/api/baseline", json={"drive": 0, "run_id": None})
    assert client.get("/api/runs/0").json()["baseline_run_id"] == b  # unpinned: the run before the current one


def test_kept_runs_trimmed_but_the_pinned_one_stays(studio):
    slot = studio.slots[0]
    template = slot.current or studio.run_now(slot, {})
    slot.pin(slot.runs[0].run_id)
    pinned = slot.pinned_id
    for k in range(KEEP_RUNS + 3):
        slot.add_run(dataclasses.replace(template, run_id=10_000 + k), "run")
    assert len(slot.runs) == KEEP_RUNS + 1 and slot.run(pinned) is not None and slot.baseline.run_id == pinned
    assert slot.current.run_id == 10_000 + KEEP_RUNS + 2
    dropped = [h for h in slot.history if not h["kept"]]
    assert dropped and all(slot.run(h["run_id"]) is None for h in dropped)  # their summaries stay in the history
    # a long drive: as many whole runs as MAX_KEPT_STEPS holds, never fewer than the current, the one before and the pinned
    from rtkdr.studio import state

    n_steps = len(template.steps.t_s)
    old_max, state.MAX_KEPT_STEPS = state.MAX_KEPT_STEPS, 3 * n_steps
    try:
        slot.add_run(dataclasses.replace(template, run_id=20_000), "run")
        assert len(slot.runs) == 3 and slot.run(pinned) is not None and slot.runs[-1].run_id == 20_000
        state.MAX_KEPT_STEPS = 1
        slot.add_run(dataclasses.replace(template, run_id=20_001), "run")
        assert [r.run_id for r in slot.runs] == [pinned, 20_000, 20_001]
    finally:
        state.MAX_KEPT_STEPS = old_max
    slot.pin(None)


def test_one_run_at_a_time_per_drive(client, studio):
    """20 concurrent runs (before: all 20 queued and ran, 20 s): one runs, 19 are refused with the reason."""
    n_before = len(studio.slots[0].history)
    codes, errors = [], []

    def go():
        r = client.post("/api/run", json={"drive": 0, "edits": {}})
        codes.append(r.status_code)
        if r.status_code != 200:
            errors.append(r.json()["error"])

    threads = [threading.Thread(target=go) for _ in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(codes) == [200] + [409] * 19
    assert all("one run at a time per drive" in e for e in errors)
    job = studio.pending(studio.slots[0])
    assert client.post("/api/run_all", json={"edits": {}}).status_code == 409  # run all waits for the drive's run too
    studio.queue.wait(job.job_id)
    assert len(studio.slots[0].history) == n_before + 1


def test_cancel_a_running_and_a_queued_run(client, studio):
    n_before = len(studio.slots[0].history)
    job = studio.queue.get(client.post("/api/run", json={"drive": 0, "edits": {}}).json()["job_id"])
    t_end = time.monotonic() + 20
    while not (job.status == "running" and job.progress > 0):  # the replay has begun
        assert time.monotonic() < t_end
        time.sleep(0.002)
    r = client.post("/api/cancel", json={"drive": 0})
    assert r.status_code == 200 and r.json()["job_id"] == job.job_id
    studio.queue.wait(job.job_id)
    # stopped before it finished (the compiled engine replays this drive in 0.2 s: the cancel may land at the
    # evaluation, 90 %)
    assert job.status == CANCELLED and "cancelled at" in job.message and job.progress < 1.0
    assert client.get(f"/api/jobs/{job.job_id}").json()["status"] == "cancelled"
    assert len(studio.slots[0].history) == n_before  # a cancelled run joins no history

    release = threading.Event()
    blocker = studio.queue.submit("run", "blocker", lambda j: release.wait(30), drive=None)
    queued = studio.queue.submit("run", "queued run", lambda j: {"ran": True}, drive=0)
    assert studio.queue.cancel(queued.job_id).status == CANCELLED
    release.set()
    studio.queue.wait(blocker.job_id)
    time.sleep(0.05)
    assert queued.status == CANCELLED and queued.result == {}  # never started
    assert client.post("/api/cancel", json={"drive": 0}).status_code == 404  # nothing left to cancel


def test_invalid_crs_refused_at_submission(client, studio):
    """projection.crs invalid (before: accepted, the run failed in the worker): 400 naming the key, nothing queued."""
    n_jobs = len(studio.queue._jobs)
    for crs, why in (("no such crs", "not a CRS pyproj knows"), ("EPSG:4326", "not a projected")):
        for path in ("/api/params/check", "/api/run", "/api/run_all"):
            r = client.post(path, json={"drive": 0, "edits": {"projection.crs": crs}})
            assert r.status_code == 400 and "projection.crs" in r.json()["error"] and why in r.json()["error"], (path, r.text)
    assert len(studio.queue._jobs) == n_jobs
    assert client.post("/api/params/check", json={"edits": {"projection.crs": "utm"}}).status_code == 200


# ---------- in Chromium: the runs panel, the baseline, the difference plot, refitted axes, the URL, run all's table

def test_runs_in_chromium(tmp_path):
    from browser import CHROMIUM, offline_page

    if CHROMIUM is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    from test_studio_api import drive_with_video
    from test_studio_browser import set_param
    from test_studio_security import serve_in_thread

    from rtkdr.studio.server import allowed_hosts

    copy = drive_with_video(tmp_path / "copy")  # the same data under another name: the run-all table sorts by it
    toml = (copy / "drive.toml").read_text()
    (copy / "drive.toml").write_text(toml.replace('name = "comma2k19-rav4-highway"', 'name = "a-rav4-copy"', 1))
    st = Studio([COMMA2K19_DRIVE, copy], workers=1)  # run all in the worker thread
    a = st.run_now(st.slots[0], {}).run_id  # the defaults, run before the page opens (as rtkdr studio does)
    app = create_app(st, allowed_hosts("127.0.0.1", False))
    srv, th, port = serve_in_thread(app, "127.0.0.1")
    base = f"http://127.0.0.1:{port}"
    y_span = "(() => { const r = document.getElementById('lateral')._fullLayout.yaxis.range; return r[1] - r[0]; })()"
    try:
        with offline_page(base, {"width": 1400, "height": 900}) as (page, errors, outside):
            page.goto(base + "/?token=" + app.state.token)  # the URL rtkdr studio prints: the page sends its token
            page.wait_for_function("document.body.dataset.ready === '1'", timeout=30_000)
            # safe by default (27.1): the same call from the page without the token header is refused; no plotly cloud
            # ("Share chart...") or Chart Studio button, no logo, no link out of the page
            assert page.evaluate("fetch('/api/drives').then(r => r.status)") == 403
            errors.remove("Failed to load resource: the server responded with a status of 403 (Forbidden)")
            page.hover("#plan")  # the mode bar shows on hover
            page.wait_for_selector("#plan .modebar-btn", state="attached", timeout=10_000)
            titles = page.evaluate("[...document.querySelectorAll('.modebar-btn')].map(b => b.getAttribute('data-title') || '')")
            assert titles and not [t for t in titles if "share" in t.lower() or "cloud" in t.lower() or "chart studio" in t.lower()], titles
            assert page.evaluate("document.querySelectorAll('.modebar-btn--logo').length") == 0
            links = page.evaluate("[...document.querySelectorAll('a[href]')].map(a => a.href).filter(h => !h.startsWith(location.origin))")
            assert links == [], links
            cfg = page.evaluate("window.rtkdrPlotConfig")
            assert cfg["showSendToCloud"] is False and cfg["showLink"] is False and cfg["displaylogo"] is False
            page.wait_for_selector(f'#runs-table tr[data-run="{a}"] button[data-pin]')
            page.click(f'#runs-table tr[data-run="{a}"] button[data-pin]')
            page.wait_for_selector(f'#runs-table tr[data-run="{a}"] button[data-unpin]')
            for k, v in STRICT.items():
                set_param(page, k, v)
            page.wait_for_function("location.hash.includes('validation.max_error_m')")  # the edits are in the URL
            n_runs = page.locator("#runs-table tbody tr").count()
            page.dblclick("#run")  # a double-click runs once
            page.wait_for_function(f"document.querySelectorAll('#runs-table tbody tr').length === {n_runs + 1}", timeout=30_000)
            b = int(page.evaluate("document.body.dataset.viewRun"))
            page.wait_for_function(f"document.body.dataset.runsPair === '0:{b}:{a}'")
            page.wait_for_timeout(300)
            assert page.locator("#runs-table tbody tr").count() == n_runs + 1
            names = page.evaluate("document.getElementById('lateral').data.map(t => t.name)")
            assert f"baseline: run {a}" in names and "current run" in names
            assert page.evaluate("document.getElementById('difference').data[0].y.length") > 500
            strict_span = page.evaluate(y_span)
            assert page.locator(f'#runs-table tr[data-run="{b}"] td.worse').count() == 1
            # a run of this drive already going (another tab's): the click is refused, and the page says why
            release = threading.Event()
            other_tab = st.queue.submit("run", "another tab's run", lambda j: release.wait(30), drive=0)
            page.click("#run")
            page.wait_for_function("document.getElementById('status').textContent.includes('one run at a time per drive')")
            errors.remove("Failed to load resource: the server responded with a status of 409 (Conflict)")
            release.set()
            st.queue.wait(other_tab.job_id)
            # cancel: a run queued behind another drive's job is cancelled from the page and never runs
            release = threading.Event()
            other_drive = st.queue.submit("run", "the other drive's run", lambda j: release.wait(30), drive=1)
            n_runs = page.locator("#runs-table tbody tr").count()
            page.click("#run")
            page.wait_for_function("document.getElementById('status').textContent.startsWith('queued')")
            page.click("#cancel")
            page.wait_for_function("document.getElementById('status').textContent.includes('cancelled before it started')")
            release.set()
            st.queue.wait(other_drive.job_id)
            assert page.locator("#runs-table tbody tr").count() == n_runs
            # back to the defaults with run all: its results are the drives' runs (this view's current run), the axes fit
            # the runs shown (no metres of drift, no zoom kept from before), the table has the metrics' names, a change
            # column and a sort
            page.evaluate("Plotly.relayout('lateral', {'yaxis.range': [-500, 500]})")  # a zoom kept from before (uirevision)
            page.click("#params-reset")
            page.wait_for_function("!location.hash.includes('edits')")
            page.click("#run-all")
            page.wait_for_function("document.querySelectorAll('#run-all-table tbody tr').length === 2", timeout=60_000)
            page.wait_for_function("document.getElementById('runs-table').textContent.includes('run all')")
            c = int(page.evaluate("document.body.dataset.viewRun"))
            assert c > b and st.slots[0].sources[c] == "run all"
            page.wait_for_function(f"document.body.dataset.runsPair === '0:{c}:{a}'")
            page.wait_for_timeout(200)
            default_span = page.evaluate(y_span)
            assert default_span < strict_span / 3, (default_span, strict_span)
            data_span = page.evaluate("""(() => { let lo = Infinity, hi = -Infinity;
              for (const t of document.getElementById('lateral').data) { if (t.visible === false || t.visible === 'legendonly') continue;
                for (const v of (t.y || [])) { if (v !== null && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } } }
              return hi - lo; })()""")
            assert data_span <= default_span < 1.25 * data_span, (default_span, data_span)  # fitted to what is drawn
            heads = page.locator("#run-all-table thead").inner_text()
            assert "lateral rms [m]" in heads and "lat_rms_m" not in heads and "change" in heads
            col = "[...document.querySelectorAll('#run-all-table tbody tr')].map(r => r.dataset.drive)"
            assert page.evaluate(col) == ["comma2k19-rav4-highway", "a-rav4-copy"]  # the drives' order
            page.click('#run-all-table th[data-sort="drive"]')
            assert page.evaluate(col) == ["a-rav4-copy", "comma2k19-rav4-highway"]
            page.click('#run-all-table th[data-sort="drive"]')
            assert page.evaluate(col) == ["comma2k19-rav4-highway", "a-rav4-copy"]
            # the URL keeps the parameters through a reload (restored before the view is drawn)
            set_param(page, "validation.max_error_m", "0.3")
            page.wait_for_function("location.hash.includes('0.3')")
            page.reload()
            page.wait_for_function("(document.querySelector('#params input[data-key=\"validation.max_error_m\"]') || {}).value === '0.3'",
                                   timeout=30_000)
            page.wait_for_function("document.getElementById('diff').textContent.includes('validation.max_error_m')")
        assert not outside, outside
        assert not errors, errors
    finally:
        srv.should_exit = True
        th.join(10)
        st.queue.shutdown()
