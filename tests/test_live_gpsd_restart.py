"""gpsd that stays fed (issue 28.4): ``rtkdr live --gpsd-control SOCK`` under a supervisor, restarted twice.

A real gpsd (``gpsd -N -n -F SOCK -S PORT``, no device of its own) and a
real ``gpspipe -w`` that stays connected across the restarts; the supervisor
runs ``rtkdr live`` three times in a row on the same ``--nmea-out`` port (as
systemd's ``Restart=always`` would), each run fed a different stretch of the
bundled drive's fixes, so every TPV says which run it came from. Before:
gpsd freed a ``tcp://`` device it could not open at its start, and never
reconnected after an rtkdr restart (measured with gpsd 3.22: no reconnect
within 3 s, "device activation failed, freeing device"), so only the
first run (if any) reached gpspipe.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from datetime import datetime

import pytest

from test_live_common import DATA

from rtkdr.io.drive import load_drive
from rtkdr.live.feed import fix_sentences
from rtkdr.live.gpsd_control import GpsdAnnouncer, gpsd_command

pytestmark = pytest.mark.skipif(shutil.which("gpsd") is None or shutil.which("gpspipe") is None,
                                reason="gpsd / gpspipe not installed (apt-get install gpsd gpsd-clients)")
RTKDR = [sys.executable, "-m", "rtkdr.cli.main"]
RUNS = 3
STRETCH = 60  # fixes per run (10 Hz: 6 s of data, more than a run lasts)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(path: str, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(path):
        if time.monotonic() > deadline:
            raise AssertionError(f"gpsd made no control socket {path}")
        time.sleep(0.02)


@pytest.fixture
def gpsd(tmp_path):
    sock, port = str(tmp_path / "gpsd.sock"), _free_port()
    proc = subprocess.Popen(["gpsd", "-N", "-n", "-F", sock, "-S", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(sock)
        yield sock, port
    finally:
        proc.terminate()
        proc.wait(10)


def _tpvs(path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.startswith('{"class":"TPV"') and '"time"' in ln]


def _run_of(r: dict, windows) -> int | None:
    t = datetime.fromisoformat(r["time"].replace("Z", "+00:00")).timestamp()
    return next((i for i, (a, b) in enumerate(windows) if a <= t <= b), None)


def test_positions_reach_gpspipe_after_each_restart(tmp_path, gpsd):
    sock, gport = gpsd
    fixes = load_drive(DATA).gnss
    nport = _free_port()
    out = tmp_path / "gpspipe.json"
    pipe_out = open(out, "wb")
    pipe = subprocess.Popen(["gpspipe", "-w", f"127.0.0.1:{gport}"], stdout=pipe_out, stderr=subprocess.DEVNULL)
    windows, logs = [], []
    try:
        for run in range(RUNS):  # the supervisor: start, wait for positions at gpsd, SIGTERM, start again on the same port
            part = fixes[run * 150: run * 150 + STRETCH]
            windows.append((part[0].t_s - 0.01, part[-1].t_s + 0.01))
            nmea = tmp_path / f"run{run}.nmea"
            nmea.write_bytes(b"".join(fix_sentences(g) for g in part))
            proc = subprocess.Popen(RTKDR + ["live", "-q", "--gnss", f"file://{nmea}", "--nmea-out", f"tcp://127.0.0.1:{nport}",
                                             "--gpsd-control", sock, "--duration-s", "20"],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline and proc.poll() is None:
                if sum(_run_of(r, windows) == run and r.get("mode", 0) >= 2 for r in _tpvs(out)) >= 3:
                    break
                time.sleep(0.05)
            proc.send_signal(signal.SIGTERM)  # systemctl restart: a clean stop, then a new start
            logs.append(" ".join(proc.communicate(timeout=30)[0].decode().split()))
            assert proc.returncode == 0, logs[-1]
            assert f"gpsd {sock}: reading tcp://127.0.0.1:{nport}" in logs[-1], logs[-1]
    finally:
        pipe.terminate()
        pipe.wait(10)
        pipe_out.close()
    per_run = [0] * RUNS
    for r in _tpvs(out):
        k = _run_of(r, windows)
        assert k is not None, r  # every position is one the runs sent
        per_run[k] += r.get("mode", 0) >= 2
    assert all(n >= 3 for n in per_run), (per_run, logs)
    assert "(gpsd knew it: reopening)" not in logs[0] and all("(gpsd knew it: reopening)" in x for x in logs[1:])


def test_readds_after_gpsd_lost_the_device_and_says_an_unreachable_socket(tmp_path, gpsd):
    sock, gport = gpsd
    keep = subprocess.Popen(["gpspipe", "-w", f"127.0.0.1:{gport}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    srv = socket.create_server(("127.0.0.1", 0))  # stands for rtkdr's NMEA server
    dev = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    a = GpsdAnnouncer(sock, dev, every_s=0.1)
    try:
        time.sleep(0.2)  # gpspipe subscribed: gpsd stays up with no device (it exits with neither)
        assert a.announce() == "OK" and a.adds == 1
        a.start()
        time.sleep(0.35)
        assert a.readds == 0 and a.last_answer == "ERROR"  # gpsd still has it: nothing to do
        assert gpsd_command(sock, "-" + dev) == "OK"  # gpsd loses it (as after its own restart)
        deadline = time.monotonic() + 3
        while a.readds == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert a.readds == 1 and a.adds == 2
    finally:
        a.stop()
        srv.close()
        keep.terminate()
        keep.wait(10)
    lost = GpsdAnnouncer(tmp_path / "no-gpsd.sock", dev)
    assert lost.announce() == "" and "no-gpsd.sock" in lost.last_error and "No such file" in lost.last_error


def test_a_device_gpsd_claims_but_does_not_read_is_removed_and_added_again(gpsd):
    """gpsd sometimes misses the end of the old rtkdr's connection and answers 'already active' for ever."""
    sock, gport = gpsd
    keep = subprocess.Popen(["gpspipe", "-w", f"127.0.0.1:{gport}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    srv = socket.create_server(("127.0.0.1", 0))
    srv.settimeout(5)
    dev = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    try:
        time.sleep(0.2)
        assert gpsd_command(sock, "+" + dev) == "OK"
        first, _ = srv.accept()  # gpsd reads this connection: for the announcer below it stands for the stale one
        first.settimeout(5)
        a = GpsdAnnouncer(sock, dev, every_s=0.1, accepted=lambda: 0, stall_s=0.3)  # its server never saw gpsd
        assert a.announce() == "ERROR"  # "already active"
        a.start()
        again, _ = srv.accept()  # after the stall: removed, added, and gpsd opens a new connection
        a.stop()
        assert a.recoveries >= 1 and a.last_answer in ("OK", "ERROR")
        assert first.recv(1) == b""  # gpsd closed the stale one
        first.close()
        again.close()
    finally:
        srv.close()
        keep.terminate()
        keep.wait(10)
