"""Issue 26 point 4: an output that cannot be written is one line naming the path and the cause, exit 2, before
the work; never a traceback. Every writing subcommand against a read-only file system, a full one, a folder the
user may not write (as the user nobody), and /dev/full for the write itself.

The read-only and full targets are real file systems (a tmpfs mounted ``ro``, a small tmpfs filled up): as root,
permission bits stop nothing, so ``chmod`` would test nothing. Where mounting is not permitted the tests skip
and say so.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.io.outputs import PROBE_PREFIX, OutputPathError, output_file, output_folder

DRIVE = Path(__file__).parent / "data" / "comma2k19-rav4-highway"
READ_ONLY = "read-only file system"
NO_SPACE = "no space left on device"
DENIED = "permission denied"

# Every subcommand that writes, with its output under {X} (the target), other outputs under {ok} (writable).
WRITERS = [
    ("run -o", ["run", "{drive}", "-o", "{X}/t.csv"]),
    ("run --save-calib", ["run", "{drive}", "-o", "{ok}/t.csv", "--save-calib", "{X}/car.json"]),
    ("export", ["export", "{track}", "-o", "{X}/t.gpx"]),
    ("eval --json", ["eval", "{track}", "{drive}", "--json", "{X}/m.json"]),
    ("eval --plot", ["eval", "{track}", "{drive}", "--plot", "{X}/p.png"]),
    ("report", ["report", "{drive}", "{track}", "-o", "{X}/r.html"]),
    ("report (runs the estimator)", ["report", "{drive}", "-o", "{X}/r.html"]),
    ("view", ["view", "{track}", "--drive", "{drive}", "-o", "{X}/v.html"]),
    ("simulate", ["simulate", "parking", "-o", "{X}/sim", "--seed", "1"]),
    ("convert", ["convert", "{drive}", "-o", "{X}/conv"]),
    ("sweep --out", ["sweep", "{drive}", "--grid", "validation.max_error_m=[0.3]", "--workers", "1", "--out", "{X}/sweep"]),
    ("replay --trace", ["replay", "{drive}", "--trace", "{X}/tr.parquet"]),
    ("replay -o", ["replay", "{drive}", "--trace", "{ok}/tr.parquet", "-o", "{X}/t.csv"]),
    ("demo", ["demo", "-o", "{X}/demo"]),
    ("info --json", ["info", "{drive}", "--json", "{X}/i.json"]),
    ("compare --json", ["compare", "{drive}", "--json", "{X}/c.json"]),
    ("bench robustness --json", ["bench", "robustness", "--cell", "parking/rtk-10hz/ticks-100hz", "--seed", "0", "--json", "{X}/b.json"]),
    ("live --record", ["live", "--gnss", "file:///no/such.nmea", "--record", "{X}/rec"]),
    ("live --save-calib", ["live", "--gnss", "file:///no/such.nmea", "--save-calib", "{X}/car.json"]),
]
NEEDS_PYARROW = ("sweep", "replay")

# What the commands do after the output check: reaching one of these first is the bug (the work then lost).
WORK = ["rtkdr.io.drive.load_drive", "rtkdr.io.convert.load_drive", "rtkdr.io.track.read_track_csv", "rtkdr.io.inventory.inventory",
        "rtkdr.replay.run_drive", "rtkdr.replay.trace.trace_drive", "rtkdr.sim.simulate", "rtkdr.sweep.plan_sweep",
        "rtkdr.bench.robustness.run_matrix", "rtkdr.live.LiveLoop"]


def _target(argv: list[str]) -> str:
    return next(a for a in argv if "{X}" in a)


def _fill(argv: list[str], **where) -> list[str]:
    return [a.format(drive=DRIVE, **where) for a in argv]


@pytest.fixture(scope="module")
def tiny_track(tmp_path_factory) -> Path:
    """The bundled drive's fused track, every 10th row (a few hundred rows: eval, view, report are quick)."""
    from rtkdr.io.drive import load_drive
    from rtkdr.io.track import write_track_csv
    from rtkdr.replay import run_drive

    full = tmp_path_factory.mktemp("track") / "full.csv"
    write_track_csv(run_drive(load_drive(DRIVE)).track, full)
    lines = full.read_text().splitlines(keepends=True)
    head = [ln for ln in lines[:3] if ln.startswith("#") or ln.startswith("t_s,")]
    tiny = full.with_name("tiny.csv")
    tiny.write_text("".join(head + lines[len(head)::10]))
    return tiny


@contextlib.contextmanager
def _tmpfs(where: Path, options: str):
    """A tmpfs mounted at ``where`` (skips the test where mounting is not permitted); unmounted afterwards."""
    if shutil.which("mount") is None or shutil.which("umount") is None:
        pytest.skip("no mount/umount here: a real read-only or full file system cannot be made")
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "rtkdr-test", str(where)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here (needs root with CAP_SYS_ADMIN): {r.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.fixture
def read_only(tmp_path):
    with _tmpfs(tmp_path / "ro", "ro,size=1m") as where:
        yield where


def _fill_up(folder: Path, leave_bytes: int = 0) -> None:
    """Write a file into ``folder`` until the file system has ``leave_bytes`` free (0: write until ENOSPC)."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        if leave_bytes:
            os.write(fd, b"\0" * (shutil.disk_usage(folder).free - leave_bytes))
            return
        with contextlib.suppress(OSError):
            while os.write(fd, b"\0" * 4096):
                pass
    finally:
        os.close(fd)


@pytest.fixture
def full(tmp_path):
    with _tmpfs(tmp_path / "full", "size=64k") as where:
        _fill_up(where)
        assert shutil.disk_usage(where).free == 0
        yield where


@pytest.fixture(scope="module")
def everything_imported() -> None:
    """Every rtkdr module imported before a trap is set: a module imported first while trapped would keep the
    trap as its own ``from ... import load_drive`` for the rest of the session."""
    import importlib
    import pkgutil

    import rtkdr

    for info in pkgutil.walk_packages(rtkdr.__path__, "rtkdr."):
        with contextlib.suppress(Exception):  # an optional dependency missing: its module is not used here
            importlib.import_module(info.name)


@pytest.fixture
def no_work(monkeypatch, everything_imported):
    """The commands' work, booby-trapped: the output check must come first."""
    def trap(*args, **kwargs):
        raise AssertionError("the work started before the output path was checked")

    for name in WORK:
        monkeypatch.setattr(name, trap)


def _assert_one_line(r, target: str, cause: str) -> None:
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert target in lines[0] and cause in lines[0], r.output


@pytest.mark.parametrize("name, argv", WRITERS, ids=[w[0] for w in WRITERS])
def test_a_read_only_target_is_one_line_before_the_work(name, argv, read_only, tmp_path, tiny_track, no_work):
    if argv[0] in NEEDS_PYARROW:
        pytest.importorskip("pyarrow")
    args = _fill(argv, X=read_only, ok=tmp_path, track=tiny_track)
    r = CliRunner().invoke(app, args)
    _assert_one_line(r, _target(argv).format(X=read_only), READ_ONLY)


@pytest.mark.parametrize("name, argv", WRITERS, ids=[w[0] for w in WRITERS])
def test_a_full_target_is_one_line_before_the_work(name, argv, full, tmp_path, tiny_track, no_work):
    if argv[0] in NEEDS_PYARROW:
        pytest.importorskip("pyarrow")
    args = _fill(argv, X=full, ok=tmp_path, track=tiny_track)
    r = CliRunner().invoke(app, args)
    _assert_one_line(r, _target(argv).format(X=full), NO_SPACE)


# The write itself: /dev/full takes the open and fails the write (ENOSPC); a probe cannot know that of a device,
# so this is the writers' own OSError, turned into the same one line (after the work, which has been done).
FILE_WRITERS = [(n, a) for n, a in WRITERS if not a[0] in ("simulate", "convert", "sweep", "demo", "live", "bench")]


@pytest.mark.parametrize("name, argv", FILE_WRITERS, ids=[w[0] for w in FILE_WRITERS])
def test_the_write_itself_failing_is_one_line(name, argv, tmp_path, tiny_track):
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full here")
    if argv[0] in NEEDS_PYARROW:
        pytest.importorskip("pyarrow")
    dev = tmp_path / "dev"
    dev.mkdir()
    target = Path(_target(argv).format(X=dev))
    target.symlink_to("/dev/full")
    r = CliRunner().invoke(app, _fill(argv, X=dev, ok=tmp_path, track=tiny_track))
    assert r.exit_code == 2, (r.output, r.exception)
    assert "Traceback" not in r.output
    last = [ln for ln in r.output.splitlines() if ln.strip()][-1]
    assert last.startswith("error:") and str(target) in last and NO_SPACE in last, r.output


FOLDER_WRITERS = [(n, a) for n, a in WRITERS if a[0] in ("simulate", "convert", "sweep", "demo")]


@pytest.mark.parametrize("name, argv", FOLDER_WRITERS, ids=[w[0] for w in FOLDER_WRITERS])
def test_a_disk_filling_up_during_the_write_is_one_line(name, argv, tmp_path):
    """16 KiB free: the probe's block fits, the drive's tables do not; the writer's ENOSPC names the folder."""
    if argv[0] in NEEDS_PYARROW:
        pytest.importorskip("pyarrow")
    with _tmpfs(tmp_path / "small", "size=1m") as where:
        _fill_up(where, leave_bytes=16384)
        r = CliRunner().invoke(app, _fill(argv, X=where, ok=tmp_path, track=tmp_path / "unused.csv"))
        assert r.exit_code == 2, (r.output, r.exception)
        assert "Traceback" not in r.output
        last = [ln for ln in r.output.splitlines() if ln.strip()][-1]
        assert last.startswith("error:") and _target(argv).format(X=where) in last and NO_SPACE in last, r.output


@pytest.fixture(scope="module")
def unprivileged() -> list[str]:
    """The command prefix that takes root's override of permission bits away (setpriv drops CAP_DAC_OVERRIDE from
    the bounding set: root then meets a folder it does not own as anyone would); none for another user."""
    if os.geteuid() != 0:
        return []
    if shutil.which("setpriv") is None:
        pytest.skip("no setpriv: root cannot be made to meet a permission bit (permission denied not tested)")
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"]


@pytest.fixture(scope="module")
def shared(tiny_track, tmp_path_factory, unprivileged):
    """``denied``: a folder the command may not write (nobody's, 0755; or 0555 for a non-root user); ``open``: one it may."""
    base = tmp_path_factory.mktemp("perm")
    denied = base / "denied"
    denied.mkdir()
    if os.geteuid() == 0:
        os.chown(denied, 65534, 65534)
    else:
        denied.chmod(0o555)
    probe = subprocess.run([*unprivileged, sys.executable, "-c", f"open({str(denied / 'x')!r}, 'w')"], capture_output=True)
    if probe.returncode == 0:
        pytest.skip("the folder is writable all the same: permission denied cannot be tested here")
    (base / "open").mkdir()
    yield base
    denied.chmod(0o755)


# One child process runs every case (a process start costs more than all the checks), without root's override.
AS_CHILD = """
import json, sys
from typer.testing import CliRunner
from rtkdr.cli.main import app
results = {}
for name, args in json.loads(sys.argv[1]):
    r = CliRunner().invoke(app, args)
    crash = None if r.exception is None or isinstance(r.exception, SystemExit) else repr(r.exception)
    results[name] = [r.exit_code, r.output, crash]
print(json.dumps(results))
"""


@pytest.fixture(scope="module")
def denied_results(shared, tiny_track, unprivileged) -> dict[str, list]:
    if any(a[0] in NEEDS_PYARROW for _, a in WRITERS):
        pytest.importorskip("pyarrow")
    cases = [(name, _fill(argv, X=shared / "denied", ok=shared / "open", track=tiny_track)) for name, argv in WRITERS]
    r = subprocess.run([*unprivileged, sys.executable, "-c", AS_CHILD, json.dumps(cases)], capture_output=True, text=True,
                       env={**os.environ, "COLUMNS": "500"}, cwd=shared / "open", timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


@pytest.mark.parametrize("name, argv", WRITERS, ids=[w[0] for w in WRITERS])
def test_a_folder_the_user_may_not_write_is_one_line(name, argv, shared, denied_results):
    exit_code, out, crash = denied_results[name]
    assert crash is None, crash
    assert exit_code == 2, out
    assert "Traceback" not in out
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), out
    assert _target(argv).format(X=shared / "denied") in lines[0] and DENIED in lines[0], out


def test_the_probe_leaves_nothing_and_an_existing_file_untouched(tmp_path):
    existing = tmp_path / "t.csv"
    existing.write_text("old contents\n")
    before = existing.stat()
    assert output_file(existing, "track CSV") == existing
    assert existing.read_text() == "old contents\n" and existing.stat().st_mtime_ns == before.st_mtime_ns
    assert output_folder(tmp_path / "new" / "drive", "drive folder").is_dir()
    assert not [p for p in tmp_path.rglob(f"{PROBE_PREFIX}*")]
    assert output_file("/dev/null", "track CSV") == Path("/dev/null")  # a device: written, not probed


def test_the_messages_name_the_path_and_the_cause(read_only, full):
    with pytest.raises(OutputPathError, match=rf"cannot write the track CSV {full}/t.csv: {NO_SPACE}$"):
        output_file(full / "t.csv", "track CSV")
    with pytest.raises(OutputPathError, match=rf"cannot write the sweep output folder {full}: {NO_SPACE}$"):
        output_folder(full, "sweep output folder")
    with pytest.raises(OutputPathError, match=rf"{read_only}/a/t.csv: cannot create the folder for the track CSV: {READ_ONLY}$"):
        output_file(read_only / "a" / "t.csv", "track CSV")
    with pytest.raises(OutputPathError, match=rf"cannot write the track CSV {read_only}/t.csv: {READ_ONLY}$"):
        output_file(read_only / "t.csv", "track CSV")
    # a full disk still takes a mkdir: the folders made for a refused output are removed again
    with pytest.raises(OutputPathError, match=NO_SPACE):
        output_file(full / "a" / "b" / "t.csv", "track CSV")
    with pytest.raises(OutputPathError, match=NO_SPACE):
        output_folder(full / "c" / "sim", "simulated drive folder")
    assert sorted(p.name for p in full.iterdir()) == ["filler"]


def test_any_other_os_error_is_one_line_and_an_input_not_found_keeps_its_message(tmp_path):
    import errno

    import typer

    from rtkdr.cli.common import user_errors

    def raising(exc):
        one = typer.Typer()

        @one.command()
        @user_errors
        def cmd() -> None:
            raise exc

        return CliRunner().invoke(one, [])

    r = raising(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/some/out.csv"))
    assert r.exit_code == 2 and r.output.strip() == f"error: cannot write /some/out.csv: {NO_SPACE}", r.output
    r = raising(PermissionError(errno.EACCES, os.strerror(errno.EACCES), "/some/in.csv"))
    assert r.exit_code == 2 and r.output.strip() == f"error: /some/in.csv: {DENIED}", r.output
    r = raising(FileNotFoundError(errno.ENOENT, "No such file or directory", "/no/drive"))
    assert r.exit_code == 2 and r.output.strip() == "error: [Errno 2] No such file or directory: '/no/drive'", r.output
    r = raising(BrokenPipeError(errno.EPIPE, "Broken pipe"))
    assert r.exit_code == 1 and "error:" not in r.output  # `| head`: left to click, which exits 1 quietly


def test_a_port_out_of_range_in_a_live_url_is_one_line():
    nmea = Path(__file__).parent / "fixtures" / "nmea" / "ublox_f9p_gn_full_epoch.nmea"
    r = CliRunner().invoke(app, ["live", "--gnss", f"file://{nmea}", "--speed", "0", "--nmea-out", "tcp://127.0.0.1:99999", "-q"])
    assert r.exit_code == 2 and "Traceback" not in r.output and "port must be 0-65535" in r.output, (r.output, r.exception)


@pytest.mark.parametrize(
    "argv, option",
    [
        (["simulate", "parking", "-o", "{tmp}/s", "--seed", "-1"], "--seed"),
        (["bench", "accuracy", "--scenario", "parking", "--seed", "-1"], "--seed"),
        (["bench", "robustness", "--cell", "parking/rtk-10hz/ticks-100hz", "--seed", "-1"], "--seed"),
        (["studio", "{drive}", "--port", "70000", "--no-first-run"], "--port"),
        (["studio", "{drive}", "--workers", "-1", "--no-first-run"], "--workers"),
        (["live", "--gnss", "file:///no/such.nmea", "--nmea-every", "0"], "--nmea-every"),
        (["live", "--gnss", "file:///no/such.nmea", "--duration-s", "-1"], "--duration-s"),
        (["live", "--gnss", "file:///no/such.nmea", "--silence-s", "0"], "--silence-s"),
        (["live", "--gnss", "file:///no/such.nmea", "--flood-fps", "0"], "--flood-fps"),
        (["live", "--gnss", "file:///no/such.nmea", "--gga-every-s", "-1"], "--gga-every-s"),
        (["live", "--gnss", "file:///no/such.nmea", "--corrections-max-age-s", "0"], "--corrections-max-age-s"),
    ],
    ids=lambda a: " ".join(a[:1] + a[-2:]) if isinstance(a, list) else a,
)
def test_an_out_of_range_argument_is_the_option_error(argv, option, tmp_path):
    r = CliRunner().invoke(app, [a.format(tmp=tmp_path, drive=DRIVE) for a in argv])
    assert r.exit_code == 2, (r.output, r.exception)
    assert "Traceback" not in r.output and option in r.output and "not in the range" in r.output, r.output
    assert not (tmp_path / "s").exists()
