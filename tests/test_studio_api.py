"""rtkdr studio's HTTP API (starlette TestClient, no socket): parameters, runs, epoch replay, video, bind refusal."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the studio needs starlette: pip install 'rtkdr[studio]'")
pytest.importorskip("httpx", reason="starlette's TestClient needs httpx")

from starlette.testclient import TestClient  # noqa: E402

from rtkdr.core import Params  # noqa: E402
from rtkdr.core.config import SECTIONS, unit_of  # noqa: E402
from rtkdr.core.ranges import RANGES  # noqa: E402
from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.io.drive import load_drive  # noqa: E402
from rtkdr.io.errors import DriveFormatError  # noqa: E402
from rtkdr.studio.app import create_app  # noqa: E402
from rtkdr.studio.guard import TOKEN_HEADER  # noqa: E402
from rtkdr.studio.server import BindRefused, check_bind  # noqa: E402
from rtkdr.studio.state import Studio  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures" / "studio"
VIDEO_OFFSET_S = 1.5
PAPER = {"fusion.method": "paper"}
STRICT = {"fusion.method": "paper", "validation.max_error_m": "0.15"}


def drive_with_video(dest: Path, offset_s: float = VIDEO_OFFSET_S, extra_top: str = "") -> Path:
    """The bundled drive's files (linked) with a video and video_offset_s in drive.toml."""
    dest.mkdir(parents=True)
    for f in Path(COMMA2K19_DRIVE).iterdir():
        if f.name != "drive.toml":
            (dest / f.name).symlink_to(f)
    text = (Path(COMMA2K19_DRIVE) / "drive.toml").read_text()
    (dest / "drive.toml").write_text(f"video_offset_s = {offset_s}\n{extra_top}" + text)  # top-level keys before any [section]
    shutil.copy(FIXTURES / "video.webm", dest / "video.webm")
    return dest


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    folder = drive_with_video(tmp_path_factory.mktemp("studio") / "rav4-video")
    st = Studio([folder, COMMA2K19_DRIVE], workers=2)
    yield st
    st.queue.shutdown()


def token_client(app, **kw) -> TestClient:
    """A test client sending the app's start token (every /api/ and /video/ request needs it)."""
    return TestClient(app, headers={TOKEN_HEADER: app.state.token}, **kw)


@pytest.fixture(scope="module")
def client(studio):
    with token_client(create_app(studio)) as c:
        yield c


def trace_values(v) -> np.ndarray:
    """A trace's x or y as floats: a JSON list, or plotly's typed array {dtype, bdata} (base64) the view may send."""
    if isinstance(v, dict):
        import base64

        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"])).astype(float)
    return np.array(v, dtype=float)


def run(client, studio, edits: dict, drive: int = 0) -> dict:
    r = client.post("/api/run", json={"drive": drive, "edits": edits})
    assert r.status_code == 200, r.text
    job = studio.queue.wait(r.json()["job_id"])
    got = client.get(f"/api/jobs/{job.job_id}").json()
    assert got["status"] == "done", got
    assert got["progress"] == 1.0
    return got


def test_params_listing_is_the_typed_config(client):
    body = client.get("/api/params").json()
    assert [s["section"] for s in body["sections"]] == list(SECTIONS)
    keys = {k["key"]: k for s in body["sections"] for k in s["keys"]}
    rows = Params().rows()
    assert set(keys) == {k for k, *_ in rows}  # every parameter, no second list
    for key, value, unit, doc in rows:
        assert keys[key]["unit"] == unit  # rtkdr params' unit: a density's or random walk's own, else the suffix's
        assert unit == unit_of(key.split(".", 1)[1]) or "sqrt" in unit or "/" in unit
        assert keys[key]["range"] == RANGES.get(key, "")
        assert keys[key]["doc"] == doc and doc
    assert keys["ekf.offset_walk_dps"]["unit"] == "deg/s/sqrt(s)"  # issue 26: a random walk is not in deg/s
    m = keys["validation.max_error_m"]
    assert (m["unit"], m["range"], m["value"], m["default"]) == ("m", "(0, 10000]", "0.5", "0.5")


@pytest.mark.parametrize(("edits", "needle"), [
    ({"validation.max_error_m": "-1"}, "validation.max_error_m = -1.0 is outside its valid range (0, 10000]"),
    ({"validation.max_eror_m": "1"}, "unknown parameter 'validation.max_eror_m'"),
    ({"validation.max_error_m": "wide"}, "'validation.max_error_m' must be float"),
    ({"fusion.method": "kalman"}, "fusion.method = 'kalman' is not one of"),
])
def test_invalid_edit_is_refused_naming_the_key(client, studio, edits, needle):
    r = client.post("/api/params/check", json={"edits": edits})
    assert r.status_code == 400 and needle in r.json()["error"], r.text
    n_jobs = len(studio.queue._jobs)
    r = client.post("/api/run", json={"drive": 0, "edits": edits})
    assert r.status_code == 400 and needle in r.json()["error"]
    assert len(studio.queue._jobs) == n_jobs  # nothing was started


def test_check_gives_the_diff_against_the_defaults(client):
    r = client.post("/api/params/check", json={"edits": {"validation.max_error_m": "0.8", "fusion.method": "paper"}})
    assert r.status_code == 200
    diff = {d["key"]: (d["default"], d["value"]) for d in r.json()["diff"]}
    assert diff == {"validation.max_error_m": ("0.5", "0.8"), "fusion.method": ("ekf", "paper")}


def test_preset_round_trip(client, tmp_path):
    edits = {"validation.max_error_m": "0.3", "gnss.heading_fixes": "[4, 5]", "slope.enabled": "false"}
    text = client.post("/api/preset", json={"edits": edits}).text
    path = tmp_path / "p.toml"
    path.write_text(text)
    p = Params.from_toml(path)  # the saved preset is a --params file
    assert (p.validation.max_error_m, p.gnss.heading_fixes, p.slope.enabled) == (0.3, (4, 5), False)
    back = client.post("/api/preset/load", json={"toml": text}).json()["edits"]
    assert back == edits
    bad = client.post("/api/preset/load", json={"toml": "[validation]\nmax_error_m = -2\n", "name": "mine.toml"})
    assert bad.status_code == 400 and "mine.toml" in bad.json()["error"] and "validation.max_error_m" in bad.json()["error"]


def test_run_moves_the_current_track_and_the_metrics(client, studio):
    run(client, studio, PAPER)
    first = client.get("/api/view/0").json()
    run(client, studio, STRICT)
    v = client.get("/api/view/0").json()
    assert v["track_names"] == ["reference", "GNSS only (single point)", "previous run", "current run"]
    assert v["runs"]["baseline"]["run_id"] == first["runs"]["current"]["run_id"]  # unpinned: the run before
    assert v["runs"]["current"]["overrides"] == {"fusion.method": "paper", "validation.max_error_m": "0.15"}
    plan = {t["name"]: t for t in v["figures"]["plan"]["data"]}
    prev = trace_values(plan["previous run"]["x"])
    cur = trace_values(plan["current run"]["x"])
    first_cur = trace_values({t["name"]: t for t in first["figures"]["plan"]["data"]}["current run"]["x"])
    np.testing.assert_array_equal(prev, first_cur)  # the previous run is the run before, unchanged
    assert np.nanmax(np.abs(cur - prev)) > 5.0  # a 0.15 m gate refuses GNSS: the track drifts away
    rows = {r["metric"]: r for r in v["metrics"]}
    lat = rows["lat_rms_m"]
    assert lat["previous"] == pytest.approx(first["metrics"][[r["metric"] for r in first["metrics"]].index("lat_rms_m")]["current"])
    assert lat["current"] > lat["previous"] + 1.0 and lat["verdict"] == "worse"
    assert lat["change"] == pytest.approx(lat["current"] - lat["previous"])
    assert any(r["group"] == "segment highway" for r in v["metrics"])
    assert len(v["rejected"]) > 100 and {r["reason"] for r in v["rejected"]} >= {"validation: interval DR disagrees"}


def test_epoch_replay_matches_the_engine(client, studio):
    """Paper fusion: each fix shows the engine's own record (issue 27): the threshold is the paper's formula over the
    engine's distance, the trust window's rows are the engine's errors, the drawn path ends where the engine's replay did."""
    run(client, studio, STRICT)
    slot = studio.slots[0]
    rep = slot.replayer(slot.current)
    vp = Params().validation
    drawn, n_window = [], 0
    for i in range(0, len(slot.current.fixes.t_s), 3):
        r = rep.replay(i)
        if not math.isfinite(r.error_m):
            continue
        assert r.threshold_m == pytest.approx(0.15 + vp.error_per_m * r.distance_m, abs=1e-9)
        if r.window:
            n_window += 1
            assert r.window[-1].index == i and r.window[-1].error_m == r.error_m and len(r.window) <= vp.consecutive_epochs
            assert r.window_passed == sum(w.passed for w in r.window)
        if math.isfinite(r.drawn_vs_engine_m):
            drawn.append(r.drawn_vs_engine_m)
    assert n_window > 60 and len(drawn) > 60 and max(drawn) < 0.002, (n_window, len(drawn), max(drawn))

    rejected = client.get("/api/view/0").json()["rejected"]
    fix = next(r for r in rejected if r["reason"] == "validation: interval DR disagrees" and r["t_s"] > rejected[0]["t_s"] + 20
               and rep.replay(rep.nearest(r["t_s"])).agrees is False)
    e = client.get("/api/epoch/0", params={"t_s": fix["t_s"]}).json()
    assert e["t_s"] == pytest.approx(fix["t_s"]) and e["reason"] == "validation: interval DR disagrees"
    assert e["agrees"] is False and e["error_m"] >= e["threshold_m"]
    assert e["label"].startswith("interval DR disagrees at this epoch")
    assert e["base_kind"] == "GPS heading" and e["fit_points"] == vp.fit_points == len(e["fit_points_east_m"])
    assert e["base_age_s"] >= vp.lookback_s and e["t_s"] - e["base_t_s"] == pytest.approx(e["base_age_s"], abs=0.02)
    assert len(e["path_east_m"]) >= 5 and (e["path_east_m"][0], e["path_north_m"][0]) == pytest.approx((e["base_east_m"], e["base_north_m"]))
    assert e["std_assumed"] is True and "assumed: gnss.std_" in e["std_source"]  # the bundled drive's fixes carry no std
    assert client.get("/api/epoch/0").status_code == 400
    # the table of the not-applied fixes: every one, with the engine's reason
    cols = client.get("/api/fixes/0").json()["columns"]
    assert cols["index"] == rep.rejected() and set(cols["reason"]) == {r["reason"] for r in rejected}


def test_video_range_request_and_offset(client, studio):
    v = client.get("/api/view/0").json()["video"]
    t0 = studio.slots[0].drive.t_range_s[0]
    assert v["file"] == "video.webm" and v["start_t_s"] == pytest.approx(t0 + VIDEO_OFFSET_S) and v["offset_s"] == VIDEO_OFFSET_S
    data = (FIXTURES / "video.webm").read_bytes()
    r = client.get(v["url"], headers={"Range": "bytes=100-1099"})
    assert r.status_code == 206
    assert r.headers["content-range"] == f"bytes 100-1099/{len(data)}" and r.headers["accept-ranges"] == "bytes"
    assert r.content == data[100:1100]
    assert r.headers["content-type"].startswith("video/webm")
    assert client.get(v["url"]).content == data
    assert client.get("/api/view/1").json()["video"] is None  # the bundled drive has none
    assert client.get("/video/1").status_code == 404


def test_drive_toml_video_keys_are_checked(tmp_path):
    with pytest.raises(DriveFormatError, match="key 'video_offset_s' = 'soon': expected number"):
        load_drive(drive_with_video(tmp_path / "a", offset_s="'soon'"))  # type: ignore[arg-type]
    from rtkdr.studio.video import drive_video

    with pytest.raises(DriveFormatError, match="key 'video' = 'dashcam.mp4': no such file"):
        drive_video(load_drive(drive_with_video(tmp_path / "b", extra_top='video = "dashcam.mp4"\n')))
    d = drive_with_video(tmp_path / "c", offset_s=-2.0)
    (d / "video.webm").rename(d / "front.webm")
    (d / "drive.toml").write_text('video = "front.webm"\n' + (d / "drive.toml").read_text())
    v = drive_video(load_drive(d))
    assert v.path.name == "front.webm" and v.start_t_s == pytest.approx(load_drive(d).t_range_s[0] - 2.0)


def test_page_and_offline_assets(client):
    page = client.get("/")
    assert page.status_code == 200 and 'src="/static/plotly.min.js"' in page.text and "http" not in page.text.replace("http-equiv", "")
    js = client.get("/static/plotly.min.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000
    assert client.get("/static/studio.js").status_code == 200
    assert client.get("/static/../app.py").status_code == 404


def test_run_all_through_the_sweep_executor(client, studio):
    """Both drives (the same data in two folders) through worker processes: the same metrics as a run in the studio."""
    run(client, studio, PAPER, drive=1)
    single = studio.slots[1].current.metrics["lat_rms_m"]
    r = client.post("/api/run_all", json={"edits": PAPER})
    job = studio.queue.wait(r.json()["job_id"], timeout_s=120)
    assert job.status == "done", job.error
    rows = client.get("/api/run_all").json()["rows"]
    assert [row["slot"] for row in rows] == [0, 1] and all(row["ok"] for row in rows)
    for row in rows:
        assert row["new"]["lat_rms_m"] == pytest.approx(single, rel=1e-12)
    assert rows[1]["old"]["lat_rms_m"] == pytest.approx(single, rel=1e-12)  # old = that drive's last run
    for row, slot in zip(rows, studio.slots):  # run all's results are the drives' current runs (their views show them)
        assert slot.current.run_id == row["new_run_id"] and slot.sources[row["new_run_id"]] == "run all"
        assert slot.current.metrics["lat_rms_m"] == pytest.approx(row["new"]["lat_rms_m"], rel=1e-12)
        assert client.get(f"/api/view/{slot.slot_id}").json()["runs"]["current"]["source"] == "run all"


@pytest.mark.parametrize("host", ["127.0.0.1", "::1", "localhost", "127.0.0.2"])
def test_loopback_binds(host):
    check_bind(host, allow_remote=False)


def test_other_address_refused_unless_allowed(tmp_path):
    with pytest.raises(BindRefused, match="refusing to bind 0.0.0.0.*--allow-remote"):
        check_bind("0.0.0.0", allow_remote=False)
    check_bind("0.0.0.0", allow_remote=True)
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    res = CliRunner().invoke(app, ["studio", str(COMMA2K19_DRIVE), "--host", "0.0.0.0"])
    assert res.exit_code == 2
    out = " ".join(res.output.split())  # the terminal's text (stderr included), rich's wrapping undone
    assert "refusing to bind 0.0.0.0" in out and "--allow-remote" in out


def test_internals_panel_on_demand(client, studio):
    run(client, studio, PAPER)
    r = client.get("/api/internals/0").json()
    names = [t.get("name", "") for t in r["figure"]["data"]]
    assert r["run_id"] == studio.slots[0].current.run_id
    assert "current run: mode" in names and "previous run: mode" in names
    assert "figures" in client.get("/api/view/0").json() and "internals" not in client.get("/api/view/0").json()["figures"]


def test_epoch_replay_close_to_the_kalman_engine(client, studio):
    """Default (Kalman) fusion: the engine's record per fix: the drawn interval DR ends within a millimetre of where the
    engine's replay ended; every applied fix passed the gate (its squared Mahalanobis distance under ekf.gate_chi2)."""
    run(client, studio, {})
    slot = studio.slots[0]
    rep = slot.replayer(slot.current)
    reps = [rep.replay(i) for i in range(len(slot.current.fixes.t_s))]
    drawn = np.array([r.drawn_vs_engine_m for r in reps if math.isfinite(r.drawn_vs_engine_m)])
    assert len(drawn) > 400 and np.median(drawn) < 0.0005 and np.percentile(drawn, 90) < 0.001, (np.median(drawn), np.percentile(drawn, 90))
    applied = [r for r in reps if r.recorded and r.reason == "" and math.isfinite(r.gate_d2)]
    assert len(applied) > 400 and all(r.gate_d2 <= r.gate_chi2 for r in applied)
    assert all(r.label.startswith("applied (trusted: 3 of 3") for r in applied)
    # the Kalman fusion's threshold is the paper's plus the fixes' std and the base heading's std terms
    vp = slot.current.result.params.validation
    assert all(r.threshold_m >= vp.max_error_m + vp.error_per_m * r.distance_m - 1e-9 for r in reps if math.isfinite(r.distance_m))


def test_foreign_host_header_and_non_json_posts_refused(studio):
    from rtkdr.studio.server import allowed_hosts

    hosts = allowed_hosts("127.0.0.1", allow_remote=False)
    assert hosts == ["127.0.0.1", "::1", "localhost"] and allowed_hosts("127.0.0.1", allow_remote=True) == hosts
    assert allowed_hosts("0.0.0.0", allow_remote=True) is None  # a remote bind: any name, the token guards it
    app = create_app(studio, hosts)
    assert token_client(app, base_url="http://127.0.0.1:8050").get("/api/drives").status_code == 200
    assert token_client(app, base_url="http://rebound.example:8050").get("/api/drives").status_code == 400
    form = token_client(app, base_url="http://127.0.0.1:8050").post("/api/run", content=b'{"drive": 0}', headers={"content-type": "text/plain"})
    assert form.status_code == 400 and "application/json" in form.json()["error"]


def test_lane_map_drawn_under_the_plan(tmp_path):
    """A drive folder's lanes.geojson (here one 3.6 m lane along the reference) is drawn on the plan, as rtkdr view does."""
    from rtkdr.viewer.lanes import Lane, LaneMap, write_lane_map

    folder = drive_with_video(tmp_path / "lanes")
    ref = load_drive(folder).reference
    write_lane_map(LaneMap((Lane("r/0", "r", 0, 3.6, np.asarray(ref.lat_deg[::20]), np.asarray(ref.lon_deg[::20])),)), folder / "lanes.geojson")
    st = Studio([folder])
    try:
        with token_client(create_app(st)) as c:
            names = [t.get("name") for t in c.get("/api/view/0").json()["figures"]["plan"]["data"]]
    finally:
        st.queue.shutdown()
    assert names[:2] == ["lanes", "lane ids"]
