"""Issue 26.2: `rtkdr run` gives no result that is garbage with exit code 0 (rtkdr.replay.sanity).

Each broken drive is the bundled comma drive with one table changed (the rows of the issue's table), run
through the CLI: before this, every one of them ended with exit 0 and no warning.
"""

from __future__ import annotations

import math
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.faults import Fault
from rtkdr.io.track import Track, write_track_csv
from rtkdr.replay import sanity
from rtkdr.replay.sanity import CheckKind, Severity

runner = CliRunner()


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("can.log"))  # every stream has its CSV: the CAN log is not read
    return dst


def _rewrite(path: Path, row) -> None:
    """Rewrite a CSV table row by row: ``row(dict) -> dict | None`` (None drops the row); comments kept."""
    out, header = [], None
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            out.append(line)
        elif header is None:
            header = line.split(",")
            out.append(line)
        else:
            new = row(dict(zip(header, line.split(","))))
            if new is not None:
                out.append(",".join(new[h] for h in header))
    path.write_text("\n".join(out) + "\n")


def _text(result) -> str:
    return " ".join(result.output.replace("│", " ").split())  # rich wraps long lines at the terminal width (in a box for typer's errors)


def _run(drive: Path, out: Path, *args: str):
    return runner.invoke(app, ["run", str(drive), "-o", str(out), *args])


def test_gnss_from_another_day_is_exit_3_before_the_estimation(comma_drive_path, tmp_path):
    d = _copy(comma_drive_path, tmp_path / "d")
    _rewrite(d / "gnss.csv", lambda r: {**r, "t_s": f"{float(r['t_s']) - 86400.0:.3f}"})
    out = tmp_path / "t.csv"
    r = _run(d, out)
    text = _text(r)
    assert r.exit_code == 3, r.output
    assert "no time overlap between gnss.csv [2018-08-01 16:14:48.299 .. 16:15:47.999 UTC] and wheels.csv" in text
    assert "(1.00 days) before wheels.csv starts" in text
    assert not out.exists()  # stopped before the estimation: nothing written
    info = runner.invoke(app, ["info", str(d), "--json", str(tmp_path / "i.json")])
    assert info.exit_code == 0
    assert "warning: no time overlap between gnss.csv" in _text(info) and "exit 3" in _text(info)
    # the streams table shows the two dates in full instead of cutting every column short
    assert "2018-08-01" in info.output and "2018-08-02" in info.output and "…" not in info.output
    assert "no time overlap" in (tmp_path / "i.json").read_text()


def test_every_fix_fix_0_is_exit_3(comma_drive_path, tmp_path):
    d = _copy(comma_drive_path, tmp_path / "d")
    _rewrite(d / "gnss.csv", lambda r: {**r, "fix": "0"})
    r = _run(d, tmp_path / "t.csv")
    assert r.exit_code == 3, r.output
    assert "every fix in gnss.csv (579) is fix type 0 (no fix): there is no position to fuse" in _text(r)
    info = runner.invoke(app, ["info", str(d)])
    assert info.exit_code == 0 and "warning: every fix in gnss.csv (579) is fix type 0" in _text(info)


def test_a_track_without_any_position_is_exit_3(comma_drive_path, tmp_path):
    # three fixes at the start: the fusion waits for a GNSS heading all drive long (100 % init, exit 0 before)
    d = _copy(comma_drive_path, tmp_path / "d")
    lines = (d / "gnss.csv").read_text().splitlines()
    (d / "gnss.csv").write_text("\n".join(lines[:5]) + "\n")
    r = _run(d, tmp_path / "t.csv")
    text = _text(r)
    assert r.exit_code == 3, r.output
    assert "warning: gnss.csv ends 59.9 s before wheels.csv" in text  # the short stream is said as a warning first
    assert "error: the track has no position at all (all 4974 rows are mode init" in text
    assert "why, as the rows say: waiting for a GPS heading (49" in text


def test_a_fault_window_outside_the_drive_is_an_error(comma_drive_path, tmp_path):
    out = tmp_path / "t.csv"
    r = _run(comma_drive_path, out, "--fault", "gnss-off@100:120")
    assert r.exit_code == 2, r.output
    assert "--fault gnss-off@100:120 is outside the drive (0 .. 60.1 s from its start): it would change nothing" in _text(r)
    assert not out.exists()
    r = _run(comma_drive_path, out, "--fault", "gnss-off@-30:-10")
    assert r.exit_code == 2 and "outside the drive" in _text(r)
    # partly outside: a warning that says what the fault covers; --strict makes it an error before the work
    r = _run(comma_drive_path, out, "--fault", "gnss-off@50:120")
    assert r.exit_code == 0, r.output
    assert "warning: --fault gnss-off@50:120 reaches outside the drive (0 .. 60.1 s from its start): it covers 50 .. 60.1 s" in _text(r)
    out.unlink()
    r = _run(comma_drive_path, out, "--fault", "gnss-off@50:120", "--strict")
    assert r.exit_code == 3 and "--strict: 1 warning(s)" in _text(r) and not out.exists()


def test_fault_findings_known_windows():
    f = sanity.fault_findings([Fault("gnss-off", 10.0, 20.0), Fault("stream-stops", 30.0, 1e9), Fault("yaw-stuck", 61.0, 70.0),
                               Fault("yaw-stuck", -5.0, 5.0)], duration_s=60.0)
    assert [(x.kind, x.severity) for x in f] == [(CheckKind.FAULT_OUTSIDE, Severity.ERROR), (CheckKind.FAULT_OUTSIDE, Severity.WARNING)]
    assert "yaw-stuck@61:70 is outside" in f[0].message and "it covers 0 .. 5.0 s" in f[1].message


def test_wheels_cut_off_halfway_is_a_warning_and_strict_an_error(comma_drive_path, tmp_path):
    d = _copy(comma_drive_path, tmp_path / "d")
    _rewrite(d / "wheels.csv", lambda r: r if float(r["t_s"]) < 1533226519.4 else None)  # 29 s before the others end
    r = _run(d, tmp_path / "t.csv")
    text = _text(r)
    assert r.exit_code == 0, r.output
    assert "warning: wheels.csv ends 29.0 s before" in text and "at 2018-08-02 16:15:19.399 UTC" in text
    info = runner.invoke(app, ["info", str(d)])
    assert "warning: wheels.csv ends 29.0 s before" in _text(info)
    r = _run(d, tmp_path / "s.csv", "--strict")
    assert r.exit_code == 3 and "error: --strict: 1 warning(s), the first: wheels.csv ends 29.0 s before" in _text(r)


def test_short_stream_threshold_is_periods_and_seconds():
    def span(name, t0, t1, period):
        return sanity.StreamSpan(name=name, source=f"{name}.csv", n=100, t_first_s=t0, t_last_s=t1, period_s=period)

    # a 1 Hz receiver ending 4 s early is within five of its periods; the 100 Hz wheels 2.5 s early are not
    found = sanity.short_stream_findings([span("gnss", 0.0, 96.0, 1.0), span("wheels", 0.0, 97.5, 0.01), span("imu", 0.0, 100.0, 0.01)])
    assert [x.message.split(" ends")[0] for x in found] == ["wheels.csv"]
    # 1.9 s short at 100 Hz: under the 2 s floor; a stream starting 30 s late is said too
    found = sanity.short_stream_findings([span("wheels", 0.0, 98.1, 0.01), span("imu", 0.0, 100.0, 0.01), span("gnss", 30.0, 100.0, 0.1)])
    assert [x.message for x in found] == ["gnss.csv starts 30.0 s after wheels.csv (at 30.000 s, wheels.csv at 0.000 s): "
                                          "the start of the drive runs without it"]


def _fixes_along_a_road(n: int = 600, rate_hz: float = 10.0, speed_mps: float = 20.0):
    t = 1000.0 + np.arange(n) / rate_hz
    s = speed_mps * (t - t[0])
    return t, s, 30.0 * np.sin(s / 400.0)  # a gentle S: east along, north across


def test_gnss_agreement_known_answers():
    t, e, n = _fixes_along_a_road()
    std = np.full(t.size, 0.5)
    tt = np.linspace(t[0], t[-1], 5991)  # 100 Hz rows over the fixes, both ends included
    te, tn = np.interp(tt, t, e), np.interp(tt, t, n)
    same = sanity.gnss_agreement(t, e, n, std, tt, te, tn)
    assert same.n_consistent == 600 and same.n_compared == 600 and same.n_far == 0 and same.median_distance_m < 0.05
    # 50 m off all along: beyond max(10 m + 0.5 s x 20 m/s, 5 x 0.5 m) = 20 m everywhere
    off = sanity.gnss_agreement(t, e, n, std, tt, te, tn + 50.0)
    assert off.n_far == 600 and off.far_share == 1.0 and off.median_distance_m == pytest.approx(50.0, abs=0.1)
    # dead reckoning drifting 1 % of the distance driven after the 100th fix stays inside the 6 % allowance
    drift = np.where(tt > t[100], 0.01 * 20.0 * (tt - t[100]), 0.0)
    assert sanity.gnss_agreement(t, e, n, std, tt, te, tn + drift).n_far == 0
    # ... 20 % of the distance does not, once past the 20 m floor: fixes 200.. (100 m driven per 50 fixes)
    drift = np.where(tt > t[100], 0.2 * 20.0 * (tt - t[100]), 0.0)
    assert 300 <= sanity.gnss_agreement(t, e, n, std, tt, te, tn + drift).n_far <= 500
    # fixes that jump 500 m for 3 epochs (a chord of 5 km/s) are no self-consistent run: not evidence against the track
    n2 = n.copy()
    n2[300:303] += 500.0
    jumped = sanity.gnss_agreement(t, e, n2, std, tt, te, tn)
    assert jumped.n_consistent == 597 and jumped.n_far == 0


def _garbage(track: Track, north_m: float) -> Track:
    import dataclasses

    return dataclasses.replace(track, north_m=track.north_m + north_m)


def test_track_far_from_the_gnss_is_an_error_on_the_real_drive(comma_drive):
    from rtkdr.replay import run_drive

    result = run_drive(comma_drive)
    assert sanity.track_findings(comma_drive, result.track, result.plane, result.engine_rejections) == ()
    far = sanity.track_findings(comma_drive, _garbage(result.track, 300.0), result.plane, result.engine_rejections)
    assert [f.kind for f in far] == [CheckKind.FAR_FROM_GNSS] and far[0].is_error
    assert re.search(r"from 100 % of the 575 self-consistent GNSS fixes \(median 29\d\.\d m\)", far[0].message), far[0].message
    # 8 m off (a lever arm, a latency) is not garbage
    assert sanity.track_findings(comma_drive, _garbage(result.track, 8.0), result.plane, result.engine_rejections) == ()
    empty = result.track.minimal(result.track.t_s, np.full(len(result.track), math.nan), np.full(len(result.track), math.nan))
    (nopos,) = sanity.track_findings(comma_drive, empty, result.plane, {"waiting for a GPS heading": 577, "x": 2})
    assert nopos.kind == CheckKind.NO_POSITION and "as the estimator say: waiting for a GPS heading (577 times)" in nopos.message


def test_the_bundled_drive_runs_as_before(comma_drive_path, tmp_path):
    """No false alarm, and the guards do not touch the track: the CLI's file is the library run's, byte for byte."""
    from rtkdr.io.drive import load_drive
    from rtkdr.replay import run_drive

    r = _run(comma_drive_path, tmp_path / "cli.csv", "--strict")
    assert r.exit_code == 0, r.output
    assert "warning" not in r.output and "error" not in r.output
    write_track_csv(run_drive(load_drive(comma_drive_path)).track, tmp_path / "lib.csv")
    assert (tmp_path / "cli.csv").read_bytes() == (tmp_path / "lib.csv").read_bytes()
    assert sanity.drive_findings(load_drive(comma_drive_path)) == ()
    info = runner.invoke(app, ["info", str(comma_drive_path)])
    assert info.exit_code == 0 and "warning" not in info.output


@pytest.mark.parametrize("scenario", ["urban-canyon", "tunnel-1km"])
def test_simulated_drives_raise_no_false_alarm(scenario):
    from rtkdr.io.drive import load_drive
    from rtkdr.replay import run_drive
    from rtkdr.sim import simulate, write_drive

    for seed in (0, 1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            write_drive(simulate(scenario, seed=seed), tmp)
            d = load_drive(tmp)
            assert sanity.drive_findings(d) == (), (scenario, seed)
            result = run_drive(d)
            assert sanity.track_findings(d, result.track, result.plane, result.engine_rejections) == (), (scenario, seed)


def test_exit_code_3_and_strict_are_in_the_help():
    for cmd in ("run", "eval"):
        text = " ".join(runner.invoke(app, [cmd, "--help"], terminal_width=200).output.split())
        assert "Exit code 3" in text and "--strict" in text, cmd
