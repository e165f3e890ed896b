"""``rtkdr live`` as a service: SIGTERM is a clean stop like SIGINT; a kill -9 leaves a record that replays.

Sources are the comma2k19 logs (file://, paced at --speed 10, so the signal
comes mid-drive). The record is crash-safe: drive.toml (with the plane),
params.toml and README exist from the start, the tables are flushed in whole
lines at least every 0.5 s.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from test_live_common import DATA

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


def _start(tmp_path: Path, rec: Path, *extra: str) -> subprocess.Popen:
    nmea = _nmea_file(tmp_path)
    cmd = RTKDR + ["live", "--gnss", f"file://{nmea}", "--can", f"file://{DATA / 'can.log'}",
                   "--drive-config", str(DATA / "drive.toml"), "--speed", "10", "--record", str(rec), "-q", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_rows(proc: subprocess.Popen, track: Path, n: int, timeout_s: float = 40.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"rtkdr live ended early: {proc.stderr.read().decode()}")  # type: ignore[union-attr]
        if track.exists() and len(track.read_text().splitlines()) > n:
            return
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} track rows after {timeout_s} s")


def _replay_rows(rec: Path, tmp_path: Path) -> list[str]:
    drive = load_drive(rec)
    write_track_csv(run_drive(drive, params_for_drive(drive)).track, tmp_path / "replay.csv")
    return _rows(tmp_path / "replay.csv")


def test_sigterm_stops_cleanly_like_sigint(tmp_path):
    rec, cal_out = tmp_path / "rec", tmp_path / "cal.json"
    proc = _start(tmp_path, rec, "--save-calib", str(cal_out))
    try:
        _wait_rows(proc, rec / "track.csv", 600)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()
    assert b"recorded" in out and cal_out.exists()
    rows = _rows(rec / "track.csv")
    assert 600 < len(rows) - 1 < 4974
    assert len(_rows(rec / "wheels.csv")) > 600
    assert "Rows: " in (rec / "README.md").read_text()
    assert "track_width_m = 1.57" in (rec / "drive.toml").read_text()  # [vehicle] of --drive-config
    assert _replay_rows(rec, tmp_path) == rows


def test_kill_9_leaves_a_record_that_replays(tmp_path):
    rec = tmp_path / "rec"
    proc = _start(tmp_path, rec)
    try:
        # crash-safe from the start: the folder description is there before any row
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (rec / "README.md").exists():
            time.sleep(0.02)
        assert (rec / "drive.toml").exists() and (rec / "params.toml").exists()
        _wait_rows(proc, rec / "track.csv", 800)
        proc.kill()  # SIGKILL: no handler runs, nothing is flushed on the way out
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert "+proj=tmerc" in (rec / "drive.toml").read_text()
    for name in ("track.csv", "wheels.csv", "gnss.csv", "yaw_rate.csv"):
        assert (rec / name).read_text().endswith("\n"), name  # whole lines only
    rows = _rows(rec / "track.csv")
    assert len(rows) > 800
    replay = _replay_rows(rec, tmp_path)
    # the inputs were flushed with the outputs: the replay covers every live row (and may run a few past it)
    assert replay[: len(rows)] == rows
    assert len(replay) - len(rows) < 200


def test_record_folder_name_takes_strftime_codes(tmp_path):
    """A service restarts with the same command line: --record drives/%Y%m%d-%H%M%S gives each start its own folder."""
    r = subprocess.run(RTKDR + ["live", "--gnss", "serial:///dev/rtkdr-no-such-receiver", "--duration-s", "1", "-q",
                                "--record", str(tmp_path / "drive-%Y")], capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr.decode()
    made = [p.name for p in tmp_path.iterdir()]
    assert made == [f"drive-{time.gmtime().tm_year}"] or made == [f"drive-{time.localtime().tm_year}"], made
    assert (tmp_path / made[0] / "drive.toml").exists() and (tmp_path / made[0] / "README.md").exists()
