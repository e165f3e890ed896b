"""Issue 26 follow-ups found by a new-user trial: the sensor a disagreement is blamed on, outputs left
truncated on a full disk, a bad track left behind on exit 3, --strict on healthy simulated drives, wording."""

from __future__ import annotations

import json

import pytest

from typer.testing import CliRunner

from check_drives import broken_copy
from rtkdr.check import Check, Confidence, Verdict, check_drive
from rtkdr.cli.main import app
from rtkdr.io.drive import load_drive

runner = CliRunner()


def _text(result) -> str:
    return " ".join(result.output.replace("│", " ").split())


# ---------------------------------------------------------------- 1. the yaw-rate sensor flipped, not gyro z
def test_a_flipped_yaw_rate_sensor_is_not_blamed_on_the_gyro(comma_drive_path, tmp_path):
    """The bundled drive (60 s of straight highway) with the yaw-rate sensor's sign flipped: the GNSS course
    cannot say which of yaw rate and gyro z is wrong, so the finding says so, names both drive.toml lines as
    alternatives and recommends neither (before: `[imu] gyro_z_scale = -1`, the wrong sensor); run exits 2."""
    folder = broken_copy(comma_drive_path, tmp_path / "yaw-flipped", yaw_scale=-1.0)
    report = check_drive(load_drive(folder))
    (g,) = [f for f in report.findings if f.check == Check.GYRO_Z]
    assert g.verdict == Verdict.SUSPECT and g.confidence == Confidence.UNDECIDED and g.correction is None and g.toml == ()
    assert g.summary.startswith("yaw rate and gyro z disagree in sign; the GNSS course on this drive cannot say which one is flipped (turn spread 0.")
    assert {(t.section, t.key, t.value) for t in g.alternatives} == {("vehicle", "yaw_rate_scale", -1.0), ("imu", "gyro_z_scale", -1.0)}
    assert report.toml_text() == "" and report.correction().identity and report.exit_code == 1
    checked = runner.invoke(app, ["check", str(folder), "--json", str(tmp_path / "f.json")], terminal_width=200)
    text = _text(checked)
    assert checked.exit_code == 1 and "gyro_z_scale = -1 # if gyro z is the wrong one" in text
    assert "yaw_rate_scale = -1 # if the yaw-rate sensor is the wrong one" in text and "drive.toml: nothing to add" in text
    found = {f["check"]: f for f in json.loads((tmp_path / "f.json").read_text())["findings"]}
    assert found["IMU gyro z"]["toml"] == [] and len(found["IMU gyro z"]["alternatives"]) == 2
    out = tmp_path / "t.csv"
    run = runner.invoke(app, ["run", str(folder), "-o", str(out)])
    text = _text(run)
    assert run.exit_code == 2 and not out.exists(), run.output
    assert "yaw rate and gyro z disagree in sign" in text and "one of (not both): [vehicle] yaw_rate_scale = -1 or [imu] gyro_z_scale = -1" in text
    assert "sign flipped (slope" not in text  # the old blame on imu.csv gyro_z_dps alone
    accepted = runner.invoke(app, ["run", str(folder), "-o", str(out), "--accept-conventions"])
    assert accepted.exit_code == 0 and out.exists(), accepted.output


# ---------------------------------------------------------------- 3. exit 3 leaves no bad track behind
def _shifted_gnss(src, dst, after_s: float):
    """The bundled drive with every fix more than ``after_s`` after the first moved 445 m north (a receiver that
    jumps for good): the fusion refuses the jump and dead-reckons on."""
    import shutil

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("can.log"))
    out, header, t0 = [], None, None
    for line in (dst / "gnss.csv").read_text().splitlines():
        cells = line.split(",")
        if line.startswith("#") or header is None:
            header = header if line.startswith("#") else cells
            out.append(line)
            continue
        t = float(cells[header.index("t_s")])
        t0 = t if t0 is None else t0
        if t - t0 > after_s:
            i = header.index("lat_deg")
            cells[i] = f"{float(cells[i]) + 0.004:.9f}"
        out.append(",".join(cells))
    (dst / "gnss.csv").write_text("\n".join(out) + "\n")
    return dst


def test_a_track_gone_astray_is_not_written(comma_drive_path, tmp_path):
    """exit 3 "the fusion went astray": decided on the track in memory, so no track (and no calibration) file is
    left behind, and the message says so (before: the 1 MB track.csv was written, then exit 3)."""
    d = _shifted_gnss(comma_drive_path, tmp_path / "d", after_s=8.0)
    out, cal = tmp_path / "t.csv", tmp_path / "cal.json"
    r = runner.invoke(app, ["run", str(d), "-o", str(out), "--save-calib", str(cal)])
    text = _text(r)
    assert r.exit_code == 3, r.output
    assert "the fusion went astray" in text and f"no track written ({out}) and no calibration ({cal})" in text
    assert not out.exists() and not cal.exists() and list(tmp_path.iterdir()) == [d]
    assert "wrote" not in text


def test_strict_on_a_warning_after_the_run_writes_no_track(comma_drive_path, tmp_path):
    """--strict turning the run's own warning (dead reckoning on good fixes) into exit 3: the same, no track."""
    d = _shifted_gnss(comma_drive_path, tmp_path / "d", after_s=40.0)
    out = tmp_path / "t.csv"
    r = runner.invoke(app, ["run", str(d), "-o", str(out)])
    assert r.exit_code == 0 and out.exists() and "warning: dead reckoning on 3" in _text(r), r.output
    out.unlink()
    r = runner.invoke(app, ["run", str(d), "-o", str(out), "--strict"])
    text = _text(r)
    assert r.exit_code == 3 and "error: --strict: 1 warning(s), the first: dead reckoning on 3" in text, r.output
    assert text.endswith(f"no track written ({out})") and not out.exists()
    # a warning before the work (a fault window reaching past the end) under --strict: the same words
    cut = runner.invoke(app, ["run", str(d), "-o", str(out), "--strict", "--fault", "gnss-off@50:120"])
    assert cut.exit_code == 3 and f"no track written ({out})" in _text(cut) and not out.exists()


# ---------------------------------------------------------------- 4. the dr-while-GNSS warning means something
def _line_track(mode, offset_m: float = 0.0):
    """A car at 10 m/s along east for len(mode) rows of 0.1 s, and a fix per row ``offset_m`` north of it,
    claiming 3 cm (a reflection that says RTK fixed when offset_m is metres)."""
    import dataclasses

    import numpy as np

    from rtkdr.io.track import Track
    from rtkdr.replay.summary import TrackFixes

    n = len(mode)
    t = np.arange(n) * 0.1
    tr = dataclasses.replace(Track.minimal(t, np.zeros(n), np.zeros(n), mode=mode), east_m=10.0 * t, north_m=np.zeros(n),
                             faults=np.full(n, "", dtype=object))
    return tr, TrackFixes(t.copy(), 10.0 * t, np.full(n, offset_m), np.full(n, 0.03))


def test_dr_while_gnss_warns_only_on_fixes_that_say_something():
    from rtkdr.replay.summary import mode_shares

    mode = ["gnss"] * 70 + ["dr"] * 30
    agreeing = mode_shares(*_line_track(mode, 0.5)[:1], fixes=_line_track(mode, 0.5)[1])
    assert agreeing.dr_with_gnss == 0.3 and "30.0 %" in agreeing.warning and "agree with each other and with the track" in agreeing.warning
    # a reflection of 12 m claiming 3 cm, refused: the fusion working, no warning (the simulated street canyon)
    lying = mode_shares(*_line_track(mode, 12.0)[:1], fixes=_line_track(mode, 12.0)[1])
    assert lying.dr_with_gnss == 0.3 and lying.warning is None and lying.dr_with_credible_fix == 0.0
    # the track 300 m from fixes that agree with each other: no reflection does that, the track has left the GNSS
    left = mode_shares(*_line_track(mode, 300.0)[:1], fixes=_line_track(mode, 300.0)[1])
    assert "30.0 %" in left.warning
    # fixes that jump about (no self-consistent run) say nothing either
    tr, fx = _line_track(mode, 0.0)
    import dataclasses

    import numpy as np

    jumpy = dataclasses.replace(fx, north_m=np.where(np.arange(100) % 2, 500.0, 0.0))
    assert mode_shares(tr, fixes=jumpy).warning is None


@pytest.mark.parametrize("scenario", ["urban-canyon", "open-highway", "tunnel-1km"])
def test_strict_passes_on_healthy_simulated_drives(scenario, tmp_path):
    """The presets' default drives: --strict exits 0 (before: urban-canyon seed 1 exit 3 on "dead reckoning on
    31.3 % of the rows where GNSS is present", its canyon's refused reflections). Seeds 0-2 measured once
    (issue 26); here seed 1, the one that failed, to keep the suite under 10 minutes."""
    for seed in (1,):
        folder = tmp_path / f"{scenario}-{seed}"
        assert runner.invoke(app, ["simulate", scenario, "-o", str(folder), "--seed", str(seed)]).exit_code == 0
        r = runner.invoke(app, ["run", str(folder), "-o", str(tmp_path / f"{scenario}-{seed}.csv"), "--strict"])
        assert r.exit_code == 0 and "warning" not in r.output, (scenario, seed, r.output)


# ---------------------------------------------------------------- 2. no truncated output on a full disk
@pytest.fixture(scope="module")
def full_track(tmp_path_factory):
    """The bundled drive's whole fused track (1 MB as CSV: more than the small disk below holds)."""
    from rtkdr.io.track import write_track_csv
    from rtkdr.replay import run_drive

    path = tmp_path_factory.mktemp("track") / "track.csv"
    write_track_csv(run_drive(load_drive(DRIVE)).track, path)
    return path


DRIVE = __import__("pathlib").Path(__file__).parent / "data" / "comma2k19-rav4-highway"
# every writer the CLI calls, its output under {X} (a 256 KiB tmpfs with 16 KiB left: the probe's block fits, the output not)
FILLING = [
    ("run -o", ["run", "{drive}", "-o", "{X}/t.csv"]),
    ("export gpx", ["export", "{track}", "-o", "{X}/t.gpx"]),
    ("export kml", ["export", "{track}", "-o", "{X}/t.kml"]),
    ("export mcap", ["export", "{track}", "-o", "{X}/t.mcap"]),
    ("eval --plot", ["eval", "{track}", "{drive}", "--plot", "{X}/p.png"]),
    ("report", ["report", "{drive}", "{track}", "-o", "{X}/r.html"]),
    ("view", ["view", "{track}", "--drive", "{drive}", "-o", "{X}/v.html"]),
    ("replay --trace", ["replay", "{drive}", "--trace", "{X}/tr.parquet"]),
    ("replay -o", ["replay", "{drive}", "--trace", "{ok}/tr.parquet", "-o", "{X}/t.csv"]),
    ("simulate", ["simulate", "parking", "-o", "{X}/sim", "--seed", "1"]),
    ("simulate into a new folder's folder", ["simulate", "parking", "-o", "{X}/a/b/sim", "--seed", "1"]),
    ("convert", ["convert", "{drive}", "-o", "{X}/conv"]),
    ("demo", ["demo", "-o", "{X}/demo"]),
]


@pytest.mark.parametrize("name, argv", FILLING, ids=[w[0] for w in FILLING])
def test_a_disk_filling_up_leaves_no_partial_file(name, argv, tmp_path, full_track):
    """Space runs out mid-write: one line, exit 2, and nothing half-written left on the disk (before: a track CSV
    cut mid-line, truncated html/gpx/kml/mcap/parquet, a half-written simulate/convert/demo folder)."""
    from test_output_errors import _fill_up, _tmpfs

    if name.startswith(("replay", "export mcap")):
        pytest.importorskip("pyarrow" if name.startswith("replay") else "mcap")
    with _tmpfs(tmp_path / "small", "size=256k") as where:
        _fill_up(where, leave_bytes=16384)
        r = runner.invoke(app, [a.format(drive=DRIVE, X=where, ok=tmp_path, track=full_track) for a in argv])
        assert r.exit_code == 2, (r.output, r.exception)
        last = [ln for ln in r.output.splitlines() if ln.strip()][-1]
        assert last.startswith("error:") and "no space left on device" in last and "Traceback" not in r.output, r.output
        assert ".rtkdr-partial-" not in last  # the message names the file, not its temporary
        assert sorted(p.name for p in where.rglob("*")) == ["filler"], r.output  # no partial file, no folder made for it


def test_a_full_disk_leaves_the_old_file_as_it_was(tmp_path):
    from test_output_errors import _fill_up, _tmpfs

    with _tmpfs(tmp_path / "small", "size=4m") as where:  # room for the track once the filler is gone
        old = where / "t.csv"
        old.write_text("an earlier track\n")
        old.chmod(0o640)
        _fill_up(where, leave_bytes=16384)
        r = runner.invoke(app, ["run", str(DRIVE), "-o", str(old)])
        assert r.exit_code == 2 and f"cannot write the track CSV {old}: no space left on device" in _text(r), r.output
        assert old.read_text() == "an earlier track\n" and sorted(p.name for p in where.iterdir()) == ["filler", "t.csv"]
        (where / "filler").unlink()
        assert runner.invoke(app, ["run", str(DRIVE), "-o", str(old)]).exit_code == 0
        assert old.read_text().startswith("# rtkdr fused track") and (old.stat().st_mode & 0o777) == 0o640


def test_atomic_output_and_folder(tmp_path):
    """The helpers themselves: the temporary in the same folder, renamed into place only when complete; an error
    removes it; a folder made for the output is removed again with what was written into it."""
    import os

    from rtkdr.io.outputs import TEMP_PREFIX, OutputPathError, atomic_folder, atomic_output, output_folder

    path = tmp_path / "x.csv"
    with atomic_output(path, "table") as partial:
        assert partial.parent == tmp_path and partial.name.startswith(TEMP_PREFIX) and partial.name.endswith("-x.csv")
        partial.write_text("complete\n")
        assert not path.exists()
    assert path.read_text() == "complete\n" and os.listdir(tmp_path) == ["x.csv"]
    with pytest.raises(OutputPathError, match=f"cannot write the table {path}: no space left on device"):
        with atomic_output(path, "table") as partial:
            partial.write_text("half")
            raise OSError(28, "No space left on device")
    assert path.read_text() == "complete\n" and os.listdir(tmp_path) == ["x.csv"]
    with pytest.raises(RuntimeError):
        with atomic_output(path) as partial:
            raise RuntimeError("any error")
    assert os.listdir(tmp_path) == ["x.csv"]
    with atomic_output("/dev/null") as partial:  # a device: written in place
        assert partial == __import__("pathlib").Path("/dev/null")
    folder = output_folder(tmp_path / "new" / "drive", "drive folder")
    with pytest.raises(OutputPathError, match="cannot write the drive folder"):
        with atomic_folder(folder, "drive folder"):
            (folder / "a.csv").write_text("written")
            raise OSError(28, "No space left on device")
    assert sorted(os.listdir(tmp_path)) == ["x.csv"]  # new/ and new/drive were made for it: gone
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "old.csv").write_text("old")
    with pytest.raises(OutputPathError):
        with atomic_folder(tmp_path / "kept", "drive folder"):
            (tmp_path / "kept" / "sub").mkdir()
            (tmp_path / "kept" / "sub" / "new.csv").write_text("new")
            raise OSError(28, "No space left on device")
    assert [p.name for p in (tmp_path / "kept").rglob("*")] == ["old.csv"]


# ---------------------------------------------------------------- 5. wording
def test_info_counts_the_sorted_sample_in_its_time_checks(comma_drive_path, tmp_path):
    """Two adjacent yaw-rate samples swapped: the read note says one sample was sorted into place, and the time
    checks table counts it (before: "out of order 0" under the note)."""
    import shutil

    d = tmp_path / "d"
    shutil.copytree(comma_drive_path, d, ignore=shutil.ignore_patterns("can.log"))
    lines = (d / "yaw_rate.csv").read_text().splitlines()
    lines[10], lines[11] = lines[11], lines[10]
    (d / "yaw_rate.csv").write_text("\n".join(lines) + "\n")
    from rtkdr.io.inventory import inventory

    inv = inventory(d)
    assert inv.stream("yaw_rate").n_out_of_order == 1 and inv.stream("wheels").n_out_of_order == 0
    r = runner.invoke(app, ["info", str(d)], terminal_width=200)
    assert r.exit_code == 0 and "yaw_rate.csv: 1 sample out of time order" in _text(r)
    row = next(ln for ln in r.output.splitlines() if ln.strip().startswith("yaw_rate") and "0.034" in ln)
    assert row.split()[4] == "1", row  # stream, gap over s, gaps, largest gap s, out of order
    assert inventory(comma_drive_path).stream("yaw_rate").n_out_of_order == 0


def test_an_example_place_is_named_once(comma_drive_path, tmp_path):
    """A semicolon-separated wheels.csv with decimal commas: five cells a line are mended, each line named once
    as an example (before: "(e.g. line 3, line 3, line 3)")."""
    import shutil

    d = tmp_path / "d"
    shutil.copytree(comma_drive_path, d, ignore=shutil.ignore_patterns("can.log"))
    lines = (d / "wheels.csv").read_text().splitlines()
    (d / "wheels.csv").write_text("\n".join(ln if ln.startswith("#") else ln.replace(",", ";").replace(".", ",") for ln in lines) + "\n")
    r = runner.invoke(app, ["run", str(d), "-o", str(tmp_path / "t.csv")], terminal_width=250)
    assert r.exit_code == 0, r.output
    assert "decimal comma read as a decimal point (e.g. line 3, line 4, line 5)" in _text(r)
    from rtkdr.io.errors import ReadReport

    rep = ReadReport("x.csv")
    for _ in range(3):
        rep.fix("mended", "line 3")
    rep.reject("bad", "line 7")
    rep.reject("bad", "line 7")
    other = ReadReport("y.csv")
    other.fix("mended", "line 3")
    other.fix("mended", "line 9")
    rep.merge(other)
    assert rep.examples == {"mended": ["line 3", "line 9"], "bad": ["line 7"]} and rep.fixed["mended"] == 5


def test_a_file_in_proc_is_named_for_what_proc_is(tmp_path):
    import os

    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc here")
    r = runner.invoke(app, ["run", str(DRIVE), "-o", "/proc/t.csv"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert _text(r) == ("error: cannot create a file in /proc (a proc file system, the kernel's: it holds no files of yours) "
                        "for the track CSV /proc/t.csv: no such file or directory"), r.output
    from rtkdr.io.outputs import _virtual_file_system

    assert _virtual_file_system(tmp_path) is None and _virtual_file_system(__import__("pathlib").Path("/proc/self")) == "proc"
