"""Issues 14 and 26: every README code block works as written.

- python blocks run as a script (in a subprocess, in a temp folder);
- sh blocks: every ``rtkdr ...`` line runs, in README order, in one temp folder
  (so ``eval track.csv`` finds the track ``run`` wrote, ``sweep urban`` the drive
  ``simulate`` wrote; ``> file`` redirections are honoured; ``$D`` and ``src/...``
  are the repository's), and must exit 0;
- the lines that need hardware run against stand-ins, with the line's own
  options: ``rtkdr live`` against a pty receiver fed the bundled drive's fixes,
  python-can's virtual bus fed its CAN log, a local NTRIP caster
  (``rtkdr.live.caster.LocalCaster``) and a free port for Foxglove, with the
  bundled drive's drive.toml and DBC as ``drive.toml`` / ``car.dbc``, stopped
  by ``--duration-s`` instead of Ctrl-C; ``rtkdr receiver configure`` against a
  u-blox stand-in on a pty that ACKs each CFG-VALSET; ``rtkdr studio`` on a free
  port, in a subprocess, until it answers HTTP 200;
- the lines that take minutes (``bench``, ``sweep``) are parsed by the real
  command line (an unknown option or a bad value fails) and a sweep's grid and
  objective are checked by ``rtkdr.sweep.plan_sweep``; nothing runs;
- ``make`` targets named in the README exist in the Makefile.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rtkdr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, re.S)
PARSE_ONLY = {"sweep", "bench"}  # minutes of simulation: argument parsing and value checks only
STAND_INS = {"live", "receiver", "studio"}  # a receiver, a car, a server: run against stand-ins
BUNDLED = ROOT / "src" / "rtkdr" / "data" / "comma2k19-rav4-highway"
DEVICE_SERIAL = "serial:///dev/ttyACM0"
LIVE_S = "1"  # each live stand-in session: long enough for steps, fixes, frames and RTCM to flow


def _commands(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def _readme_commands() -> list[str]:
    return [c for k, code in BLOCKS if k == "sh" for c in _commands(code)]


def test_readme_has_python_and_shell_blocks():
    kinds = [k for k, _ in BLOCKS]
    assert kinds.count("python") >= 1 and kinds.count("sh") >= 2


@pytest.mark.parametrize("code", [c for k, c in BLOCKS if k == "python"])
def test_python_blocks_run_as_written(code, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip(), "the example prints nothing"


def _parse_only(args: list[str]) -> dict:
    """Parse ``rtkdr ARGS`` with the real click command without running it (raises on an unknown option or bad value)."""
    group = typer.main.get_command(app)
    with group.context_class(group, info_name="rtkdr") as ctx:
        name, rest = args[0], list(args[1:])
        cmd = group.get_command(ctx, name)
        assert cmd is not None, f"no command {name!r}"
        if isinstance(cmd, typer.core.TyperGroup):  # bench accuracy, receiver configure: one level down
            sub_name, rest = rest[0], rest[1:]
            with cmd.make_context(name, [], parent=ctx, resilient_parsing=True) as gctx:
                sub_cmd = cmd.get_command(gctx, sub_name)
                assert sub_cmd is not None, f"no command {name} {sub_name!r}"
                with sub_cmd.make_context(sub_name, rest, parent=gctx) as sub:
                    return dict(sub.params)
        with cmd.make_context(name, rest, parent=ctx) as sub:
            return dict(sub.params)


def _check_values(args: list[str], params: dict) -> None:
    """What the command would check before its minutes of work: a sweep's drives, grid and objective."""
    if args[0] == "sweep":
        from rtkdr.sweep import plan_sweep

        missing = [str(d) for d in params["drives"] if not Path(d).is_dir()]
        assert not missing, f"sweep: no such drive folder {missing} (the lines before must have written it)"
        plan = plan_sweep(list(params["drives"]), list(params["grid"]), objective=params["objective"], maximize=params["maximize"])
        assert len(plan.combinations) >= 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _live_stand_ins(words: list[str]):
    """The line's device URLs swapped for stand-ins fed the bundled drive; yields (args, rtcm bytes the receiver got)."""
    from test_live_common import PtyReceiver, VirtualCan

    from rtkdr.io.drive import load_drive
    from rtkdr.live.caster import LocalCaster, synthetic_rtcm
    from rtkdr.live.feed import candump_frames, fix_sentences, time_ordered

    # the user's own car files: here the bundled drive's (its [can] map and its DBC)
    for name, src in (("drive.toml", BUNDLED / "drive.toml"), ("car.dbc", BUNDLED / "toyota_new_mc_pt_generated.dbc")):
        if name in words and not Path(name).exists():
            shutil.copyfile(src, name)
    drive = load_drive(BUNDLED)
    t_end = drive.gnss[0].t_s + 10.0
    events = list(time_ordered([g for g in drive.gnss if g.t_s < t_end],
                               [f for f in candump_frames(BUNDLED / "can.log", channel="can0") if f.t_s < t_end]))
    with contextlib.ExitStack() as stack:
        rx = stack.enter_context(PtyReceiver(Path.cwd()))
        vcan = stack.enter_context(VirtualCan())
        args = []
        for w in words:
            if w.startswith(DEVICE_SERIAL):
                w = f"serial://{rx.link}{w[len(DEVICE_SERIAL):]}"
            elif w.startswith("socketcan:"):
                w = f"virtual:{vcan.channel}"
            elif w.startswith("ntrip://"):
                m = re.fullmatch(r"ntrip://([^:]+):([^@]+)@([^/]+)/(\w+)", w)
                assert m, w
                caster = LocalCaster(synthetic_rtcm(30, seed=1), mount=m.group(4), user=m.group(1), password=m.group(2))
                stack.callback(caster.close)
                w = w.replace(m.group(3), caster.url_host)
            elif w.startswith("ws://"):
                w = f"ws://127.0.0.1:{_free_port()}"
            args.append(w)
        stop, at_receiver = threading.Event(), bytearray()

        def drain(timeout: float) -> None:
            if select.select([rx.master], [], [], timeout)[0]:
                at_receiver.extend(os.read(rx.master, 65536))  # what the session wrote to the receiver (RTCM)

        def feed() -> None:
            for kind, _, item in events:
                if stop.is_set():
                    return
                rx.write(fix_sentences(item)) if kind == "gnss" else vcan.send(item)
                drain(0.0)
                time.sleep(0.0005)  # about 2 kHz: faster than the drive, the session is 1 s
            while not stop.is_set():
                drain(0.05)

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        try:
            yield args + ["--duration-s", LIVE_S, "-q"], at_receiver
        finally:
            stop.set()
            feeder.join(10)


def _live(words: list[str], runner: CliRunner) -> str:
    with _live_stand_ins(words) as (args, at_receiver):
        r = runner.invoke(app, args)
    flat = " ".join(r.output.split())
    assert r.exit_code == 0, f"{shlex.join(words)}\n{r.output}"
    steps = re.search(r"steps (\d+) mode", flat)
    assert steps and int(steps.group(1)) > 20, flat  # the stand-ins' fixes and frames were fused
    assert re.search(r"gnss \w+ [1-9]\d* fixes", flat) and re.search(r"can \w+ [1-9]\d* frames", flat), flat
    if "--ntrip" in words:
        assert re.search(r"rtcm \w+ [1-9]\d* msgs", flat) and len(at_receiver) > 1000, (flat, len(at_receiver))
    if "--foxglove" in words:
        assert "Foxglove WebSocket on ws://127.0.0.1:" in flat, flat
    return flat


def _receiver(words: list[str], runner: CliRunner) -> None:
    from test_live_receiver import FakeUblox

    rx = FakeUblox()
    try:
        r = runner.invoke(app, [w.replace("/dev/ttyACM0", rx.path) for w in words])
    finally:
        rx.close()
    assert r.exit_code == 0, f"{shlex.join(words)}\n{r.output}"
    assert "all acknowledged" in r.output and rx.valsets, r.output
    if "--save" in words:  # transactional: every group into RAM first, then the same groups saved to BBR and flash
        assert rx.state["ram"] and rx.state["bbr"] == rx.state["ram"] == rx.state["flash"]
        saving = [m for m in rx.valsets if m.flash or m.bbr]
        assert saving and all(m.flash == 1 and m.bbr == 1 for m in saving)
        assert rx.valsets.index(saving[0]) == len(rx.valsets) - len(saving)  # no save before the last RAM write


def _studio(words: list[str]) -> None:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "rtkdr.cli.main", *words, "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, status = time.monotonic() + 30, None
        while time.monotonic() < deadline and proc.poll() is None and status != 200:
            time.sleep(0.2)
            with contextlib.suppress(OSError):
                status = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).status
        assert status == 200, proc.stdout.read() if proc.poll() is not None else "no answer within 30 s"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_shell_blocks_work_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env: dict[str, str] = {}
    runner = CliRunner()
    ran, stood_in, parsed = [], [], []
    for line in _readme_commands():
        if line.startswith(". ") or line.startswith("source "):
            continue
        m = re.fullmatch(r"([A-Z_]+)=(\S+)", line)
        if m:
            env[m.group(1)] = str(ROOT / m.group(2))
            continue
        assert "/tmp" not in line, f"README writes outside the working folder: {line}"
        for k, v in env.items():
            line = line.replace(f"${k}", v)
        words = [str(ROOT / w) if w.startswith("src/") else w for w in shlex.split(line)]
        if words[0] == "make":
            makefile = (ROOT / "Makefile").read_text()
            assert re.search(rf"^{re.escape(words[1])}:", makefile, re.M), line
            continue
        assert words[0] == "rtkdr", line
        redirect = None
        if ">" in words:
            i = words.index(">")
            redirect, words = Path(words[i + 1]), words[:i]
        args = words[1:]
        if args and args[0] in PARSE_ONLY:
            _check_values(args, _parse_only(args))
            parsed.append(line)
            continue
        if args and args[0] in STAND_INS:
            _parse_only(args)
            {"live": lambda: _live(args, runner), "receiver": lambda: _receiver(args, runner), "studio": lambda: _studio(args)}[args[0]]()
            stood_in.append(line)
            continue
        r = runner.invoke(app, args)
        assert r.exit_code == 0, f"{line}\n{r.output}"
        if redirect is not None:
            redirect.write_text(r.output)
        ran.append(line)
    assert len(ran) >= 20 and len(stood_in) >= 4 and len(parsed) >= 4, (ran, stood_in, parsed)
    # what the lines promise
    assert Path("track.gpx").stat().st_size > 1000 and Path("report.html").is_file() and Path("car.json").is_file()
    assert Path("a.toml").read_text() != Path("b.toml").read_text()
    assert (Path("urban") / "gnss.csv").is_file() and not (Path("du") / "imu.csv").exists()  # can-5hz-noimu: no IMU


def test_every_live_line_names_what_it_needs():
    """The README's live lines: --can needs the [can] map (--drive-config, with its DBC), as rtkdr live says."""
    live = [shlex.split(c) for c in _readme_commands() if c.startswith("rtkdr live ")]
    assert len(live) >= 2 and any("--ntrip" in w and "--foxglove" in w for w in live)
    for words in live:
        if "--can" in words:
            assert "--drive-config" in words and "--dbc" in words, shlex.join(words)


def test_the_line_as_it_was_is_refused(tmp_path, monkeypatch):
    """The stand-ins catch what the README's ntrip/foxglove line lacked: without --drive-config it exits 2, one line."""
    monkeypatch.chdir(tmp_path)
    old = shlex.split("live --gnss serial:///dev/ttyACM0 --ntrip ntrip://USER:PASS@caster:2101/MOUNT --can socketcan:can0 "
                      "--foxglove ws://127.0.0.1:8765")
    with _live_stand_ins(old) as (args, _):
        r = CliRunner().invoke(app, args)
    assert r.exit_code == 2 and "--can needs the [can] map" in " ".join(r.output.split()), r.output


def test_the_set_example_has_a_visible_effect(comma_drive, comma_drive_path, tmp_path):
    from rtkdr.io.track import read_track_csv

    assert "--set gnss.lever_arm_x_m=1.5" in README
    r0 = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "a.csv")])
    r1 = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "b.csv"), "--set", "gnss.lever_arm_x_m=1.5"])
    assert r0.exit_code == r1.exit_code == 0
    import numpy as np

    from rtkdr.eval import evaluation_plane
    from rtkdr.eval.metrics import error_series

    plane = evaluation_plane(comma_drive)
    s0, s1 = (error_series(read_track_csv(tmp_path / f), comma_drive.reference, plane) for f in ("a.csv", "b.csv"))
    # what the README says: the track moves back along the road by about the lever arm (signed along-track error)
    shift = np.nanmedian(s1.longitudinal_m - s0.longitudinal_m)
    assert -1.9 < shift < -1.1
    # ... from the first fused row on: the epochs before the first heading are moved too (they were not, and the
    # filter crept to the lever arm over a minute: 0.0 m at the first row, -0.8 m after 4 s)
    both = np.flatnonzero(np.isfinite(s0.longitudinal_m) & np.isfinite(s1.longitudinal_m))
    first = both[s0.t_s[both] < s0.t_s[both[0]] + 5.0]
    assert np.all(np.abs(s1.longitudinal_m[first] - s0.longitudinal_m[first] + 1.5) < 0.3)
    assert abs(np.nanmedian(s1.lateral_m - s0.lateral_m)) < 0.2


def test_parse_only_catches_a_wrong_option():
    with pytest.raises(Exception, match="No such option: --no-such-option"):
        _parse_only(["live", "--gnss", "serial:///dev/ttyACM0", "--no-such-option"])
    with pytest.raises(Exception, match="No such option: --nope"):
        _parse_only(["bench", "robustness", "--fusions", "--nope"])
    with pytest.raises(Exception, match="objective"):
        _check_values(["sweep"], {"drives": [str(BUNDLED)], "grid": ["validation.max_error_m=[0.3,0.5]"],
                                  "objective": "no_such_metric", "maximize": False})
