"""``rtkdr live`` as a process: SIGINT stops it cleanly, the record is flushed and replays to the same track.

Sources are the comma2k19 logs (file://, paced at --speed 10 so the run is
mid-way when the signal comes); two file sources deliver in run_drive's order,
so the record replays row for row. Also: --calib / --save-calib round trip,
and the friendly errors of bad URLs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from test_live_common import DATA

from rtkdr.io.calib import load_calibration, save_calibration
from rtkdr.core import Calibration
from rtkdr.io.drive import load_drive
from rtkdr.io.track import write_track_csv
from rtkdr.live.feed import fix_sentences
from rtkdr.replay import params_for_drive, run_drive

RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]


def _nmea_file(tmp_path: Path) -> Path:
    path = tmp_path / "gnss.nmea"
    path.write_bytes(b"".join(fix_sentences(g) for g in load_drive(DATA).gnss))
    return path


def _rows(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]


def test_sigint_flushes_the_record_and_it_replays(tmp_path):
    nmea = _nmea_file(tmp_path)
    cal_in = tmp_path / "cal_in.json"
    save_calibration(Calibration(yaw_offset_rps=-0.007, wheel_scale=1.009, learned=True), cal_in)
    rec, cal_out = tmp_path / "rec", tmp_path / "cal_out.json"
    cmd = RTKDR + ["live", "--gnss", f"file://{nmea}", "--can", f"file://{DATA / 'can.log'}",
                   "--drive-config", str(DATA / "drive.toml"), "--speed", "10", "--record", str(rec),
                   "--calib", str(cal_in), "--save-calib", str(cal_out), "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        track = rec / "track.csv"
        # wait for outputs to be written (the CSV is block-buffered: > 64 KiB means > ~500 rows)
        while time.monotonic() < deadline and not (track.exists() and track.stat().st_size > 70_000):
            time.sleep(0.05)
        assert track.exists(), proc.stderr.read().decode() if proc.poll() is not None else "no track yet"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()
    assert b"recorded" in out
    rows = _rows(rec / "track.csv")
    assert 500 < len(rows) - 1 < 4974  # stopped mid-drive, everything up to the stop flushed
    assert (rec / "drive.toml").read_text().count("+proj=tmerc") == 1
    assert (rec / "calib_start.json").read_bytes() == cal_in.read_bytes()
    arrival_rows = len(_rows(rec / "arrival.csv")) - 1
    assert f"arrival.csv {arrival_rows}" in (rec / "README.md").read_text()  # it said 0
    # a second session into the same folder is refused: the record is not truncated
    again = subprocess.run(cmd, capture_output=True, timeout=60)
    assert again.returncode == 2 and b"the folder is not empty" in again.stderr + again.stdout
    assert len(_rows(rec / "track.csv")) == len(rows)
    # the record replays to the same track, row for row (same start calibration, same parameters)
    drive = load_drive(rec)
    replay = run_drive(drive, params_for_drive(drive), calibration=load_calibration(rec / "calib_start.json"))
    write_track_csv(replay.track, tmp_path / "replay.csv")
    assert _rows(tmp_path / "replay.csv") == rows
    # the calibration learned was saved and is the replay's end calibration
    saved = load_calibration(cal_out)
    assert abs(saved.wheel_scale - replay.calibration_end.wheel_scale) < 1e-12
    assert json.loads(cal_out.read_text())["format"] == "rtkdr-calibration"


def test_file_session_equals_rtkdr_run(tmp_path):
    """Both inputs as files at full speed: the live track is rtkdr run's track."""
    nmea = _nmea_file(tmp_path)
    ref = tmp_path / "ref"
    ref.mkdir()
    os.symlink(nmea, ref / "gnss.nmea")
    os.symlink(DATA / "can.log", ref / "can.log")
    os.symlink(DATA / "toyota_new_mc_pt_generated.dbc", ref / "toyota_new_mc_pt_generated.dbc")
    (ref / "drive.toml").write_text((DATA / "drive.toml").read_text())
    d = load_drive(ref)
    lat = [g.lat_deg for g in d.gnss]
    lon = [g.lon_deg for g in d.gnss]
    origin = f"{0.5 * (min(lat) + max(lat))},{0.5 * (min(lon) + max(lon))}"
    r = subprocess.run(RTKDR + ["live", "--gnss", f"file://{nmea}", "--can", f"file://{DATA / 'can.log'}",
                                "--drive-config", str(DATA / "drive.toml"), "--speed", "0", "--origin", origin,
                                "--record", str(tmp_path / "rec"), "-q"], capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr.decode()
    write_track_csv(run_drive(d, params_for_drive(d)).track, tmp_path / "run.csv")
    assert _rows(tmp_path / "rec" / "track.csv") == _rows(tmp_path / "run.csv")


def test_friendly_errors(tmp_path):
    for args, needle in (
        (["--gnss", "com3"], "expected serial:///dev/ttyACM0"),
        (["--gnss", f"file://{tmp_path / 'nope.nmea'}"], "no such file"),
        (["--can", "virtual:x"], "needs the [can] map"),
        (["--gnss", "tcp://localhost"], "tcp://HOST:PORT"),
    ):
        r = subprocess.run(RTKDR + ["live", *args, "-q"], capture_output=True, timeout=30)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert needle in r.stderr.decode().replace("\n", ""), (needle, r.stderr.decode())
        assert b"Traceback" not in r.stderr
