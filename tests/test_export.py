"""rtkdr export: each format read back by an independent parser, on the bundled real drive's fused track."""

from __future__ import annotations

import math
from datetime import timezone

import numpy as np
import pytest

from rtkdr.export import EXPORTERS, ExportError, ExportOptions, export_track
from rtkdr.io.track import read_track_csv, write_track_csv


@pytest.fixture(scope="module")
def comma_run(comma_drive):
    from rtkdr.replay import run_drive

    return run_drive(comma_drive)


@pytest.fixture(scope="module")
def track(comma_run):
    return comma_run.track


def test_registry_has_the_four_formats():
    assert {".gpx", ".kml", ".geojson", ".tum"} <= set(EXPORTERS)
    for suffix, exporter in EXPORTERS.items():
        assert exporter.suffix == suffix and exporter.name and exporter.description


def test_gpx_reads_back_with_gpxpy(track, tmp_path):
    gpxpy = pytest.importorskip("gpxpy")
    res = export_track(track, tmp_path / "t.gpx")
    with open(res.path, encoding="utf-8") as f:
        gpx = gpxpy.parse(f)
    assert gpx.version == "1.1"
    pts = [p for trk in gpx.tracks for seg in trk.segments for p in seg.points]
    ok = np.isfinite(track.lat_deg)
    assert len(pts) == res.n_written == int(ok.sum())
    assert res.n_skipped == len(track) - int(ok.sum())
    lat = np.array([p.latitude for p in pts])
    lon = np.array([p.longitude for p in pts])
    assert np.max(np.abs(lat - track.lat_deg[ok])) < 1e-8
    assert np.max(np.abs(lon - track.lon_deg[ok])) < 1e-8
    t0 = pts[0].time.astimezone(timezone.utc).timestamp()
    assert abs(t0 - track.t_s[ok][0]) < 1e-3
    # the bundled drive is 2018-08-02 on I-280
    assert pts[0].time.year == 2018 and pts[0].time.month == 8


def test_gpx_child_order_follows_the_gpx_1_1_schema(track, tmp_path):
    import xml.etree.ElementTree as ET

    export_track(track, tmp_path / "t.gpx")
    ns = "{http://www.topografix.com/GPX/1/1}"
    root = ET.parse(tmp_path / "t.gpx").getroot()
    assert root.tag == f"{ns}gpx" and root.get("version") == "1.1" and root.get("creator")
    for pt in root.iter(f"{ns}trkpt"):
        tags = [c.tag for c in pt]
        assert tags == [f"{ns}time", f"{ns}extensions"]  # wptType: ... time ... extensions last
        assert -90 <= float(pt.get("lat")) <= 90 and -180 <= float(pt.get("lon")) < 180


def test_unknown_suffix_and_directory_are_clear_errors(track, tmp_path):
    with pytest.raises(ExportError, match=r"no exporter for suffix '\.xyz'; known: .*\.gpx"):
        export_track(track, tmp_path / "t.xyz")
    (tmp_path / "d.gpx").mkdir()
    with pytest.raises(ExportError, match="is a directory"):
        export_track(track, tmp_path / "d.gpx")


def test_missing_parent_folder_is_created(track, tmp_path):
    res = export_track(track, tmp_path / "a" / "b" / "t.gpx")
    assert res.path.is_file()


def test_cli_export_reads_the_csv(track, tmp_path):
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    write_track_csv(track, tmp_path / "track.csv")
    r = CliRunner().invoke(app, ["export", str(tmp_path / "track.csv"), "-o", str(tmp_path / "out.gpx")])
    assert r.exit_code == 0, r.output
    assert "GPX 1.1" in r.output and (tmp_path / "out.gpx").stat().st_size > 1000
    r = CliRunner().invoke(app, ["export", str(tmp_path / "track.csv"), "-o", str(tmp_path / "out.doc")])
    assert r.exit_code == 2 and "no exporter for suffix" in r.output and "Traceback" not in r.output
