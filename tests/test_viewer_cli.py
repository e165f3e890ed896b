"""``rtkdr view`` and ``rtkdr report`` on the bundled real drive (typer CliRunner)."""

from __future__ import annotations

import json
import re

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.data import COMMA2K19_DRIVE
from rtkdr.faults import mid_gnss_outage
from rtkdr.io.drive import load_drive
from rtkdr.io.track import write_track_csv
from rtkdr.replay import run_drive

runner = CliRunner()
EXTERNAL_SRC = re.compile(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*[\"']?\s*(?:https?:)?//", re.I)


@pytest.fixture(scope="module")
def tracks(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tracks")
    drive = load_drive(COMMA2K19_DRIVE)
    fused = run_drive(drive).track
    write_track_csv(fused, folder / "track.csv")
    write_track_csv(run_drive(mid_gnss_outage(drive, 30.0)).track, folder / "track_outage.csv")
    # a bare CSV (t_s, lat_deg, lon_deg only), as another tool would write it
    with (folder / "other.csv").open("w") as f:
        f.write("t_s,lat_deg,lon_deg\n")
        for t, la, lo in zip(fused.t_s[::10], fused.lat_deg[::10], fused.lon_deg[::10]):
            f.write(f"{t:.6f},{la:.9f},{lo:.9f}\n" if la == la else f"{t:.6f},,\n")
    return folder


def plan_names(html: str) -> list[str]:
    m = re.search(r'<script type="application/json" id="fig-plan">(.*?)</script>', html, re.S)
    return [t.get("name") for t in json.loads(m.group(1).replace("<\\/", "</"))["data"]]


def test_view_two_tracks(tracks, tmp_path):
    out = tmp_path / "view.html"
    res = runner.invoke(app, ["view", str(tracks / "track.csv"), str(tracks / "track_outage.csv"), "--drive", str(COMMA2K19_DRIVE), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "wrote" in res.output and "track.csv: read track 4974" in res.output
    html = out.read_text()
    assert not EXTERNAL_SRC.search(html)
    names = plan_names(html)
    for n in ("reference", "GNSS only (single point)", "track", "track_outage"):
        assert f"cursor:{n}" in names
    assert "GNSS trusted (track)" in names  # the CSV has gnss_trusted


def test_view_bare_csv_has_no_trust(tracks, tmp_path):
    out = tmp_path / "view.html"
    res = runner.invoke(app, ["view", str(tracks / "other.csv"), "-d", str(COMMA2K19_DRIVE), "-o", str(out)])
    assert res.exit_code == 0, res.output
    names = plan_names(out.read_text())
    assert "cursor:other" in names and not any("trusted" in (n or "") for n in names)


def test_view_errors(tracks, tmp_path):
    too_many = [str(tracks / "track.csv"), str(tracks / "track_outage.csv"), str(tracks / "other.csv")]
    res = runner.invoke(app, ["view", *too_many, "-d", str(COMMA2K19_DRIVE), "-o", str(tmp_path / "v.html")])
    assert res.exit_code == 2 and "at most 2 track files" in res.output
    bad = tmp_path / "lanes.geojson"
    bad.write_text('{"type": "FeatureCollection", "properties": {"format": "rtkdr-lanes", "version": 1}, '
                   '"features": [{"type": "Feature", "geometry": null, "properties": {"kind": "lane"}}]}')
    res = runner.invoke(app, ["view", str(tracks / "track.csv"), "-d", str(COMMA2K19_DRIVE), "--lanes", str(bad), "-o", str(tmp_path / "v.html")])
    assert res.exit_code == 2
    assert "lanes.geojson: feature 0: lane properties missing" in " ".join(res.output.split())


def test_report_runs_the_estimator(tmp_path):
    out = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(COMMA2K19_DRIVE), "-o", str(out)])
    assert res.exit_code == 0, res.output
    html = out.read_text()
    for needle in ("comma2k19-rav4-highway", 'id="metrics"', 'id="engine-rejections"', "gnss.csv", 'src="data:image/png;base64,', '<div id="plan"'):
        assert needle in html, needle
    assert not EXTERNAL_SRC.search(html)


def test_report_with_track(tracks, tmp_path):
    out = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(COMMA2K19_DRIVE), str(tracks / "track.csv"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    html = out.read_text()
    assert "(given)" in html and "Estimator rejections: not known" in html and 'id="metrics"' in html
    res = runner.invoke(app, ["report", str(COMMA2K19_DRIVE), str(tracks / "track.csv"), "--set", "validation.max_error_m=0.8"])
    assert res.exit_code == 2 and "only apply when the report runs the estimator" in " ".join(res.output.split())


def test_report_with_simulated_lanes(tmp_path):
    sim = pytest.importorskip("rtkdr.sim", reason="the simulator is not in this checkout")
    folder = tmp_path / "drive"
    sim.write_drive(sim.simulate("tunnel-1km", seed=0), folder)
    out = tmp_path / "report.html"
    res = runner.invoke(app, ["report", str(folder), "-o", str(out)])  # finds DRIVE/lanes.geojson itself
    assert res.exit_code == 0, res.output
    html = out.read_text()
    # an RTK drive: the fused track keeps the RTK class in its name (issue 26), the baseline lists its fix classes
    m = re.search(r'id="lane-match-rate">GNSS only \(single point \+ RTK fixed \+ RTK float\): ([\d.]+) %.*?RTK\+DR: ([\d.]+) %', html)
    assert m, "no lane-match line"
    assert float(m.group(2)) > 90.0  # RTK+DR keeps its lane through the tunnel ...
    assert float(m.group(2)) > float(m.group(1))  # ... where RTK alone has no position
    assert '<div id="lanes"' in html and "segment: tunnel" in html


def test_demo_writes_report(tmp_path):
    res = runner.invoke(app, ["demo", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "report.html").stat().st_size > 1_000_000 and "report.html" in res.output
