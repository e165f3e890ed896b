"""The fault-injection layer itself: windows, segments, determinism, parsing, and the CLI options."""

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.faults import FAULTS, Fault, apply_faults, parse_fault
from rtkdr.io.drive import load_drive
from rtkdr.io.track import read_track_csv

runner = CliRunner()


def test_every_fault_changes_its_stream_and_adds_its_segment(comma_drive):
    t0 = comma_drive.t_range_s[0]
    for name in FAULTS:
        d = apply_faults(comma_drive, [Fault(name, 20.0, 30.0)], seed=3)
        seg = d.segments[-1]
        assert seg.label == f"fault:{name}" and seg.t_start_s == pytest.approx(t0 + 20.0)
        changed = [s for s in ("gnss", "wheels", "yaw_rate", "imu") if getattr(d, s) != getattr(comma_drive, s)]
        assert changed, name
        for s in ("gnss", "wheels", "yaw_rate", "imu"):  # outside the window nothing changes (stream-stops: to the end)
            before = [x for x in getattr(comma_drive, s) if x.t_s < t0 + 19.0]
            assert [x for x in getattr(d, s) if x.t_s < t0 + 19.0][: len(before)] == before


def test_same_seed_same_drive(comma_drive):
    f = [Fault("nan", 10.0, 20.0, {"stream": "imu"}), Fault("gnss-jump", 30.0, 40.0)]
    a, b, c = apply_faults(comma_drive, f, seed=1), apply_faults(comma_drive, f, seed=1), apply_faults(comma_drive, f, seed=2)
    assert a.imu == b.imu and a.gnss == b.gnss
    assert a.gnss != c.gnss


def test_gnss_jump_claims_rtk_and_moves_the_stated_distance(comma_drive):
    d = apply_faults(comma_drive, [Fault("gnss-jump", 20.0, 30.0, {"jump_m": 25.0, "bearing_deg": 90.0})])
    t0 = comma_drive.t_range_s[0]
    for g0, g1 in zip(comma_drive.gnss, d.gnss):
        if t0 + 20.0 <= g0.t_s <= t0 + 30.0:
            assert g1.fix == 4 and g1.h_std_m == pytest.approx(0.02)
            de = math.radians(g1.lon_deg - g0.lon_deg) * 6378137.0 * math.cos(math.radians(g0.lat_deg))
            assert de == pytest.approx(25.0, abs=0.01) and g1.lat_deg == pytest.approx(g0.lat_deg, abs=1e-12)


def test_parse_and_errors(comma_drive):
    f = parse_fault("yaw-stuck@5:15,value_dps=3")
    assert f == Fault("yaw-stuck", 5.0, 15.0, {"value_dps": 3.0})
    assert parse_fault("nan,stream=imu", duration_s=90.0) == Fault("nan", 30.0, 60.0, {"stream": "imu"})
    with pytest.raises(ValueError, match="unknown fault"):
        parse_fault("gnss-explodes@1:2")
    with pytest.raises(ValueError, match="unknown parameter"):
        parse_fault("gnss-jump@1:2,jmp_m=3")
    with pytest.raises(ValueError, match="window"):
        parse_fault("gnss-off@12")
    with pytest.raises(ValueError, match="stream must be"):  # the stream name is checked when the fault is applied
        apply_faults(comma_drive, [Fault("duplicates", 1.0, 2.0, {"stream": "radar"})])


def test_rtkdr_run_with_a_fault(comma_drive_path, tmp_path):
    out = tmp_path / "t.csv"
    res = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(out), "--fault", "wheel-dropout@20:30",
                              "--set", "gnss.latency_s=-0.17"])
    assert res.exit_code == 0, res.output
    tr = read_track_csv(out)
    t0 = tr.t_s[0]
    inside = (tr.t_s > t0 + 20.5) & (tr.t_s < t0 + 29.5)
    assert all("wheel-dropout" in f for f in tr.faults[inside])
    assert not any("wheel-dropout" in f for f in tr.faults[tr.t_s > t0 + 32.0])
    assert np.isfinite(tr.lat_deg[inside]).all()
    assert "dropout bridged" in res.output
    bad = runner.invoke(app, ["run", str(comma_drive_path), "-o", str(out), "--fault", "nonsense@1:2"])
    assert bad.exit_code != 0 and "unknown fault" in bad.output


def test_rtkdr_simulate_with_faults(tmp_path):
    out = tmp_path / "p"
    res = runner.invoke(app, ["simulate", "parking", "-o", str(out), "--set", "route.parked_s=5",
                              "--fault", "gnss-off@40:50", "--fault", "yaw-spike@60:70"])
    assert res.exit_code == 0, res.output
    d = load_drive(out)
    labels = {s.label for s in d.segments}
    assert {"fault:gnss-off", "fault:yaw-spike"} <= labels
    t0 = 1718000000.0  # the simulator's start_unix_s
    assert not [g for g in d.gnss if t0 + 40.0 <= g.t_s <= t0 + 50.0]
    track = tmp_path / "t.csv"
    assert runner.invoke(app, ["run", str(out), "-o", str(track)]).exit_code == 0
    tr = read_track_csv(track)
    spikes = (tr.t_s > t0 + 60.5) & (tr.t_s < t0 + 69.5)
    assert all("yaw-spike" in f for f in tr.faults[spikes])
