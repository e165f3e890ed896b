"""Issue 11 point 7: run's summary (mode shares, dr-while-GNSS warning) and the wheel-speed plausibility check."""

from __future__ import annotations

import dataclasses
import math
import re
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.eval.plausibility import drive_speed_check, speed_factor
from rtkdr.io.track import Track
from rtkdr.replay.summary import mode_shares


def _drive_along_a_curve(seed: int, factor: float, n_fix: int = 600):
    """A 10 Hz GNSS of a car at 20-30 m/s on a gentle curve (1 m noise), and a 100 Hz speed x factor."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 60.0, 0.01)
    v = 25.0 + 5.0 * np.sin(t / 9.0)
    yaw = 0.01 * t
    e = np.concatenate([[0.0], np.cumsum(v[1:] * np.cos(yaw[1:]) * 0.01)])
    n = np.concatenate([[0.0], np.cumsum(v[1:] * np.sin(yaw[1:]) * 0.01)])
    gi = np.arange(0, len(t), 10)[:n_fix]
    ge = e[gi] + rng.normal(0, 1.0, len(gi))
    gn = n[gi] + rng.normal(0, 1.0, len(gi))
    sv = v * factor + rng.normal(0, 0.05, len(t))
    return t[gi], ge, gn, t, sv


@pytest.mark.parametrize("factor", [1.0, 3.6, 1 / 3.6, 2.0])
def test_speed_factor_known_answers(factor):
    check = speed_factor(*_drive_along_a_curve(seed=7, factor=factor))
    assert check.factor == pytest.approx(factor, rel=0.02)
    assert check.n_chords > 500
    if factor == 1.0:
        assert check.plausible and check.message is None
    else:
        assert not check.plausible and f"wheel speed is {check.factor:.2f} x the GNSS speed" in check.message
        assert check.steady > 0.9
    if factor == 3.6:
        assert check.message == f"wheel speed is {check.factor:.2f} x the GNSS speed (units? km/h given as m/s?)"
    if factor == 1 / 3.6:
        assert "m/s given as km/h" in check.message
    if factor == 2.0:
        assert "tick count" in check.message


def test_speed_factor_needs_moving_chords():
    gt, ge, gn, st, sv = _drive_along_a_curve(seed=1, factor=3.6)
    check = speed_factor(gt, ge * 0, gn * 0, st, sv)  # standing still: no chord is long enough
    assert math.isnan(check.factor) and check.plausible


def _track(mode: list[str], faults: list[str]) -> Track:
    n = len(mode)
    t = Track.minimal(np.arange(n) * 0.01, np.zeros(n), np.zeros(n), mode=mode)
    return dataclasses.replace(t, faults=np.asarray(faults, dtype=object))


def test_mode_shares_and_the_dr_warning():
    ok = mode_shares(_track(["init"] * 10 + ["gnss"] * 70 + ["blend"] * 10 + ["dr"] * 10, [""] * 100))
    assert (ok.fused, ok.dr_only, ok.init) == (pytest.approx(0.8), pytest.approx(0.1), pytest.approx(0.1))
    assert ok.warning is None and "80.0 % fused" in ok.line()
    # dr for 30 rows while GNSS is present: warn
    bad = mode_shares(_track(["gnss"] * 70 + ["dr"] * 30, [""] * 100))
    assert bad.dr_with_gnss == pytest.approx(0.3) and "30.0 %" in bad.warning
    # the same dr rows during an outage (gnss-stale) are expected: no warning
    outage = mode_shares(_track(["gnss"] * 70 + ["dr"] * 30, [""] * 70 + ["gnss-stale;yaw-spike"] * 30))
    assert outage.dr_only == pytest.approx(0.3) and outage.warning is None
    # parked with GNSS present: the position is held on purpose, no warning (a simulated parking drive: 46 % of its rows)
    parked = mode_shares(dataclasses.replace(_track(["gnss"] * 50 + ["dr"] * 50, [""] * 100), standstill=np.arange(100) >= 50))
    assert parked.dr_only == pytest.approx(0.5) and parked.dr_with_gnss == 0.0 and parked.warning is None
    assert parked.line().endswith("; 50.0 % parked (position held)") and "parked" not in ok.line()


def test_run_prints_shares_and_corrects_kmh_given_as_mps(comma_drive, tmp_path):
    """km/h numbers claimed as m/s (the CAN map says m/s): found from the data, corrected and said (issue 26.1),
    and the summary's wheel-vs-GNSS check then finds the speeds plausible."""
    from rtkdr.replay import run_drive

    result = run_drive(comma_drive)
    assert drive_speed_check(comma_drive, result.track).plausible
    src = comma_drive.folder
    dst = tmp_path / "kmh"
    shutil.copytree(src, dst)
    # the CAN map says kph; claiming m/s feeds km/h numbers as m/s
    toml = (dst / "drive.toml").read_text().replace('unit = "kph"', 'unit = "m/s"')
    (dst / "drive.toml").write_text(toml)
    (dst / "wheels.csv").unlink()
    r = CliRunner().invoke(app, ["run", str(dst), "-o", str(tmp_path / "t.csv")])
    assert r.exit_code == 0, r.output
    assert "% fused (gnss/blend)" in r.output and "% dr-only" in r.output
    out = r.output.replace("\n", " ")
    assert re.search(r"km/h in the _mps columns: corrected for this run \(wheel / GNSS distance 3\.[4-7]\d", out), out
    assert "wheel_speed_scale = 0.277778" in out
    assert re.search(r"wheel speed vs GNSS speed: factor (0\.9[5-9]|1\.0[0-5])\d* over \d+ chords \(plausible\)", out), out


def test_run_names_the_empty_or_binary_gnss_log(comma_drive_path, tmp_path):
    dst = tmp_path / "d"
    dst.mkdir()
    for name in ("wheels.csv", "yaw_rate.csv", "reference.csv"):
        shutil.copy(comma_drive_path / name, dst / name)
    (dst / "gnss.nmea").write_bytes(b"")
    r = CliRunner().invoke(app, ["run", str(dst), "-o", str(tmp_path / "t.csv")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "gnss.nmea is empty (0 bytes)" in " ".join(r.output.split())
    (dst / "gnss.nmea").write_bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    r = CliRunner().invoke(app, ["run", str(dst), "-o", str(tmp_path / "t.csv")])
    out = " ".join(r.output.split())
    assert r.exit_code == 2 and "gnss.nmea (4000 bytes) gave no record" in out and "not a readable log" in out
    r = CliRunner().invoke(app, ["info", str(dst)])
    assert "gnss.nmea (4000 bytes) gave no record" in " ".join(r.output.split())


def test_the_report_carries_the_run_summary(comma_drive):
    from rtkdr.replay import run_drive
    from rtkdr.viewer.report import report_html

    run = run_drive(comma_drive)
    page, _ = report_html(comma_drive, run=run)
    shares = mode_shares(run.track)
    assert f'<p id="run-summary">{shares.line()}</p>' in page
    assert "wheel speed vs GNSS speed: factor" in page and "(plausible)" in page
