"""The .mcap export and the live map's pose carry the true height and its std (issue 28 row ".mcap export": altitude
0.0 instead of the height, and claimed as exactly known)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from test_live_common import DATA

from rtkdr.core.types import GnssFix
from rtkdr.export.base import ExportOptions
from rtkdr.export.mcap import heights_for_track, write_mcap
from rtkdr.io.drive import load_drive
from rtkdr.io.track import Track
from rtkdr.live.channels import (COVARIANCE_APPROXIMATED, COVARIANCE_DIAGONAL_KNOWN, POSE_TOPIC, UNKNOWN_VARIANCE_M2,
                                 VERTICAL_PER_HORIZONTAL, pose_message)

pytest.importorskip("mcap")


def _poses(path) -> list[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _s, c, m in make_reader(f).iter_messages() if c.topic == POSE_TOPIC]


def _track(fixes: list[GnssFix], h_std_m: float) -> Track:
    """One row 20 ms after each fix, at the fix's position (what the exporter needs of a track)."""
    return Track.minimal(t_s=np.array([g.t_s + 0.02 for g in fixes]), lat_deg=np.array([g.lat_deg for g in fixes]),
                         lon_deg=np.array([g.lon_deg for g in fixes]), h_std_m=np.full(len(fixes), h_std_m))


def test_mcap_has_the_fixes_heights_and_their_std(tmp_path):
    fixes = load_drive(DATA).gnss[:200]
    # the receiver's own std where it gives one (comma2k19's has none: half of them get 0.5 m here)
    fixes = [g._replace(h_std_m=0.5) if k % 2 else g for k, g in enumerate(fixes)]
    track = _track(fixes, 1.2)
    write_mcap(track, tmp_path / "h.mcap", ExportOptions(), heights=heights_for_track(track, fixes))
    poses = _poses(tmp_path / "h.mcap")
    assert len(poses) == len(fixes)
    for p, g in zip(poses, fixes):
        assert p["altitude"] == g.height_m and 20.0 < p["altitude"] < 60.0  # the ellipsoidal height, not 0.0
        var_up = p["position_covariance"][8]
        assert p["position_covariance_type"] == COVARIANCE_DIAGONAL_KNOWN
        expect = VERTICAL_PER_HORIZONTAL * (g.h_std_m if math.isfinite(g.h_std_m) else 1.2)
        assert var_up == pytest.approx(expect ** 2, rel=1e-12) and var_up > 0.0


def test_mcap_without_heights_says_the_altitude_is_unknown(tmp_path):
    fixes = load_drive(DATA).gnss[:20]
    write_mcap(_track(fixes, 1.2), tmp_path / "n.mcap", ExportOptions())
    for p in _poses(tmp_path / "n.mcap"):
        # before: altitude 0.0 with up variance 0.0 under "diagonal known" -- exactly known; now unknown
        assert p["altitude"] == 0.0 and p["position_covariance"][8] == UNKNOWN_VARIANCE_M2
        assert p["position_covariance_type"] == COVARIANCE_APPROXIMATED


def test_height_of_a_stale_fix_is_not_carried_through_a_tunnel():
    fixes = [GnssFix(100.0, 37.7, -122.4, height_m=30.0, h_std_m=0.02)]
    track = Track.minimal(t_s=np.array([99.0, 100.5, 109.9, 111.0]), lat_deg=np.full(4, 37.7), lon_deg=np.full(4, -122.4))
    h, s = heights_for_track(track, fixes)
    assert np.isnan(h[0]) and h[1] == h[2] == 30.0 and np.isnan(h[3])
    assert s[1] == pytest.approx(VERTICAL_PER_HORIZONTAL * 0.02)


def test_live_pose_height_std():
    # what the live map sends (foxglove_out passes the last fix's height and h_std): approximated, never 0
    p = pose_message(1.0, 37.7, -122.4, 31.5, 0.04)
    assert p["position_covariance"][8] == pytest.approx((VERTICAL_PER_HORIZONTAL * 0.04) ** 2)


def test_live_pose_with_a_receiver_vertical_std():
    p = pose_message(1.0, 37.7, -122.4, 31.5, 0.04, std_up_m=0.06)
    assert p["altitude"] == 31.5 and p["position_covariance"][8] == pytest.approx(0.0036)
    assert p["position_covariance_type"] == COVARIANCE_DIAGONAL_KNOWN
    assert p["position_covariance"][0] + p["position_covariance"][4] == pytest.approx(0.04 ** 2)


def test_status_channel_carries_trust_and_faults():
    from rtkdr.live.channels import STATUS_SCHEMA, output_status_message
    from rtkdr.live.outputs import OutputFix
    from rtkdr.live.status import SourceState

    o = OutputFix(t_s=1.5, lat_deg=37.7, lon_deg=-122.4, heading_deg=10.0, speed_mps=30.0, h_std_m=30.0,
                  heading_std_deg=0.5, mode="gnss", status="fused", reverse=False, standstill=False, gnss_trusted=True,
                  last_fix=1, last_height_m=33.0, last_num_sv=12, last_hdop=0.8, gnss_state=SourceState.CONNECTED,
                  can_state=SourceState.CONNECTED, dropped=0, faults=("host-clock-off",), trusted=False, host_clock=3)
    msg = output_status_message(o)
    assert msg["trusted"] is False and msg["faults"] == ["host-clock-off"] and msg["host_clock"] == "off"
    assert set(msg) == set(STATUS_SCHEMA["properties"])


def test_export_command_with_the_drive_writes_the_heights(tmp_path):
    """`rtkdr export track.csv --drive DRIVE -o x.mcap`: the command hands the drive's fixes to the exporter."""
    from typer.testing import CliRunner

    from rtkdr.cli.main import app

    runner = CliRunner()
    track = tmp_path / "track.csv"
    assert runner.invoke(app, ["run", str(DATA), "-o", str(track)]).exit_code == 0
    out = tmp_path / "d.mcap"
    res = runner.invoke(app, ["export", str(track), "--drive", str(DATA), "-o", str(out)])
    assert res.exit_code == 0, res.output
    poses = _poses(out)
    with_height = [p for p in poses if p["position_covariance"][8] != UNKNOWN_VARIANCE_M2]
    assert len(with_height) > 0.9 * len(poses)
    assert all(20.0 < p["altitude"] < 60.0 for p in with_height)
