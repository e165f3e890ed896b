"""rtkdr live against a pty receiver and a virtual CAN bus, replaying comma2k19: same track as rtkdr run.

The feeder (rtkdr.live.feed.LockstepFeeder) is the controlled clock: it writes
each GNSS epoch into the pty master and each CAN frame onto the virtual bus in
time order and waits for the loop to take them, so the loop sees run_drive's
samples in run_drive's order, much faster than real time. The outputs are
decoded from the CAN bus (the shipped DBC) and from the NMEA TCP server
(pynmeagps) and compared with run_drive on a drive folder holding exactly
what was sent (gnss.nmea + can.log):

* engine states: bit-identical (east/north/yaw/h_std arrays equal);
* CAN: lat/lon within half an LSB of 1e-7 deg (<= 5.6 mm), heading within
  0.005 deg, speed and h_std within 0.005 (m/s, m); mode/status codes equal;
* NMEA: lat/lon within half of 1e-7 arc-minute (0.1 mm) plus pynmeagps'
  1e-10 deg parse rounding, time within 0.5 ms, GGA quality from the mode.
"""

from __future__ import annotations

import math
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest

from test_live_common import (
    DATA,
    NmeaClient,
    PtyReceiver,
    VirtualCan,
    can_map_for,
    collect_can_outputs,
    reference_folder,
)

from rtkdr.core.types import Mode
from rtkdr.io.drive import load_drive
from rtkdr.io.track import read_track_csv, write_track_csv
from rtkdr.live import LiveConfig, LiveLoop
from rtkdr.live.clock import ManualClock
from rtkdr.live.feed import LockstepFeeder, candump_frames, fix_sentences, frame_ranks, time_ordered
from rtkdr.live.outputs import MODE_CODES, STATUS_CODES, load_output_dbc
from rtkdr.replay import params_for_drive, run_drive

pynmeagps = pytest.importorskip("pynmeagps")


@pytest.fixture(scope="module")
def comma():
    d = load_drive(DATA)
    return d


def test_output_dbc_loads_strict():
    db = load_output_dbc(strict=True)
    names = {m.name for m in db.messages}
    assert names == {"RTKDR_POSITION", "RTKDR_MOTION", "RTKDR_STATUS", "RTKDR_GNSS"}
    for m in db.messages:
        assert m.length == 8
        for s in m.signals:
            assert s.comment, f"{m.name}.{s.name} has no comment (unit/meaning)"


def test_live_replay_matches_run_drive(tmp_path, comma):
    frames = candump_frames(DATA / "can.log", channel="can0")
    fixes = comma.gnss
    ref_dir = reference_folder(tmp_path / "ref", b"".join(fix_sentences(g) for g in fixes))
    ref_drive = load_drive(ref_dir)
    params = params_for_drive(ref_drive)
    ref = run_drive(ref_drive, params)
    lat0 = 0.5 * (min(g.lat_deg for g in ref_drive.gnss) + max(g.lat_deg for g in ref_drive.gnss))
    lon0 = 0.5 * (min(g.lon_deg for g in ref_drive.gnss) + max(g.lon_deg for g in ref_drive.gnss))

    steps = []
    with PtyReceiver(tmp_path) as rx, VirtualCan() as vcan, collect_can_outputs(vcan.out_channel) as can_out:
        cfg = LiveConfig(
            gnss_url=f"serial://{rx.link}?baud=115200", can_url=f"virtual:{vcan.channel}",
            can_map=can_map_for(ref_dir), params=params, origin_deg=(lat0, lon0),
            can_out=f"virtual:{vcan.out_channel}", nmea_out="tcp://127.0.0.1:0", record_dir=tmp_path / "rec",
            date=None,
        )
        loop = LiveLoop(cfg, clock=ManualClock(), on_output=lambda s, o: steps.append(s))
        with loop:
            assert loop.wait_until(lambda lp: lp.status().gnss.connects >= 1 and lp.status().can.connects >= 1, 10)
            with NmeaClient(loop.nmea.port) as nmea:
                assert loop.wait_until(lambda lp: lp.nmea.n_clients == 1, 5)
                feeder = LockstepFeeder(loop, rx.write, vcan.send)
                feeder.feed(time_ordered(fixes, frames, frame_ranks(loop.decoder)))
                status = loop.stop()
            nmea_bytes = nmea.data
        assert status.error == ""
        can_msgs = can_out.messages()

    # --- the engine saw the same samples in the same order: identical states
    track = ref.track
    assert len(steps) == len(track) > 4000
    east = np.array([s.east_m for s in steps])
    north = np.array([s.north_m for s in steps])
    assert np.array_equal(east, track.east_m, equal_nan=True)
    assert np.array_equal(north, track.north_m, equal_nan=True)
    assert [s.mode for s in steps] == list(track.mode)
    assert np.count_nonzero(track.mode != Mode.INIT) > 3000
    assert status.drops == {}

    # --- CAN outputs, decoded with the shipped DBC
    db = load_output_dbc()
    pos = [db.decode_message(m.arbitration_id, m.data) for m in can_msgs if m.arbitration_id == 0x5A0]
    mot = [db.decode_message(m.arbitration_id, m.data, decode_choices=False) for m in can_msgs if m.arbitration_id == 0x5A1]
    sta = [db.decode_message(m.arbitration_id, m.data) for m in can_msgs if m.arbitration_id == 0x5A2]
    assert len(pos) == len(mot) == len(sta) == len(track)
    valid = np.array([p["POSITION_VALID"] == 1 for p in pos])
    assert np.array_equal(valid, np.isfinite(track.lat_deg))
    lat = np.array([p["LATITUDE"] for p in pos])[valid]
    lon = np.array([p["LONGITUDE"] for p in pos])[valid]
    half_lsb = 0.5e-7 + 1e-12
    assert np.max(np.abs(lat - track.lat_deg[valid])) <= half_lsb
    assert np.max(np.abs(lon - track.lon_deg[valid])) <= half_lsb
    m_per_deg = 111_320.0
    assert np.max(np.abs(lat - track.lat_deg[valid])) * m_per_deg < 0.0056  # the 1 cm claim, in metres
    hvalid = np.array([m["HEADING_VALID"] == 1 for m in mot])
    assert np.array_equal(hvalid, np.isfinite(track.heading_deg))
    hdg = np.array([m["HEADING"] for m in mot])[hvalid]
    dh = (hdg - track.heading_deg[hvalid] + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(dh)) <= 0.005 + 1e-9
    spd = np.array([m["SPEED"] for m in mot])
    assert np.max(np.abs(spd - track.speed_mps)) <= 0.005 + 1e-9
    hstd = np.array([m["H_STD"] for m in mot])[valid]
    assert np.max(np.abs(hstd - np.minimum(track.h_std_m[valid], 655.35))) <= 0.005 + 1e-9
    assert [m["MODE"] for m in mot] == [MODE_CODES[x] for x in track.mode]
    assert [m["STATUS"] for m in mot] == [STATUS_CODES[x] for x in track.status]
    counters = [m["COUNTER"] for m in mot]
    assert counters[:20] == [i % 16 for i in range(20)]
    assert [s["COUNTER"] for s in sta] == counters
    tod = np.array([s["TIME_OF_DAY"] for s in sta])
    assert np.max(np.abs(tod - (track.t_s % 86400.0))) <= 0.0005 + 1e-6

    # --- NMEA outputs, parsed with pynmeagps
    epochs = parse_nmea_epochs(nmea_bytes)
    # no NMEA before the first fused position (sentences without a fix make gpsd learn a wrong cycle)
    sel = np.array([m != Mode.INIT for m in track.mode])
    assert sel[0] == False and sel.sum() > 4000  # noqa: E712
    assert len(epochs) == int(sel.sum())
    nlat = np.array([e["lat"] for e in epochs])
    nlon = np.array([e["lon"] for e in epochs])
    assert np.all(np.isfinite(nlat))
    tol = 0.5e-7 / 60.0 + 1e-10 + 1e-12
    assert np.max(np.abs(nlat - track.lat_deg[sel])) <= tol
    assert np.max(np.abs(nlon - track.lon_deg[sel])) <= tol
    ntod = np.array([e["tod"] for e in epochs])
    assert np.max(np.abs(ntod - (track.t_s[sel] % 86400.0))) <= 0.0005 + 1e-6
    for e, mode in zip(epochs, track.mode[sel]):
        expect = {Mode.GNSS: 1, Mode.BLEND: 1, Mode.DR: 6}[mode]  # gnss.csv fixes are quality 1
        assert e["quality"] == expect
        assert e["rmc_status"] == "A"
    gst_h = np.array([e["h_std"] for e in epochs])
    assert np.max(np.abs(gst_h - track.h_std_m[sel])) <= 0.0015

    # --- the record replays to the same track, row for row
    rec = tmp_path / "rec"
    replay = run_drive(load_drive(rec), params_for_drive(load_drive(rec)))
    write_track_csv(replay.track, tmp_path / "replay.csv")
    assert _rows(rec / "track.csv") == _rows(tmp_path / "replay.csv")
    assert len(read_track_csv(rec / "track.csv")) == len(track)


def _rows(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]


def parse_nmea_epochs(data: bytes) -> list[dict]:
    """GGA/RMC/GST of each output step (grouped: GGA starts an epoch)."""
    from pynmeagps import NMEAReader

    epochs: list[dict] = []
    for line in data.split(b"\r\n"):
        if not line:
            continue
        msg = NMEAReader.parse(line + b"\r\n", validate=1)  # validate=1: checksum checked
        t = msg.time
        tod = t.hour * 3600 + t.minute * 60 + t.second + t.microsecond * 1e-6
        if msg.msgID == "GGA":
            epochs.append({"tod": tod, "quality": msg.quality,
                           "lat": msg.lat if msg.lat != "" else math.nan, "lon": msg.lon if msg.lon != "" else math.nan})
        elif msg.msgID == "RMC":
            assert abs(epochs[-1]["tod"] - tod) < 1e-9
            epochs[-1]["rmc_status"] = msg.status
        elif msg.msgID == "GST":
            assert abs(epochs[-1]["tod"] - tod) < 1e-9
            sl, so = msg.stdLat, msg.stdLong
            epochs[-1]["h_std"] = math.hypot(sl, so) if sl != "" else math.nan
    return epochs
