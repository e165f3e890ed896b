"""Issue 11: every row of its "today" table, as a test that failed before the change.

Real rows run the bundled comma2k19 drive (a plain u-blox M8, single-point fixes at 10 Hz, CAN at
83 Hz) rewritten the way other receivers and cars would give it; synthetic rows use tests/synth.py
(independent of rtkdr.sim). The invariants: the engine initialises, GNSS is never refused for good,
and the output stays near the truth with an honest h_std.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from synth import make_truth, run, sensor_samples

from rtkdr.core import Engine, Params
from rtkdr.core.types import Fix, GnssPosition, Mode
from rtkdr.eval.drive_eval import evaluation_plane
from rtkdr.eval.metrics import error_series
from rtkdr.io.drive import load_drive
from rtkdr.replay.run import run_drive

DEG = math.pi / 180.0
COMMA = Path(__file__).parent / "data" / "comma2k19-rav4-highway"
EKF = Params().with_overrides({"fusion.method": "ekf"})  # the fusion these rows need (docs/algorithm.md 3.5)


# ---------------------------------------------------------------- the bundled drive, rewritten
def _rewrite(path: Path, fn) -> None:
    lines = path.read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    rows = [line for line in lines if not line.startswith("#")]
    path.write_text("\n".join(comments + fn(rows)) + "\n")


def _set_column(name: str, fn):
    def go(rows):
        head = rows[0].split(",")
        i = head.index(name)
        out = [rows[0]]
        for r in rows[1:]:
            c = r.split(",")
            c[i] = fn(c, head)
            out.append(",".join(c))
        return out
    return go


def _variant(tmp_path: Path, name: str, edit) -> Path:
    d = tmp_path / name
    shutil.copytree(COMMA, d, ignore=shutil.ignore_patterns("can.log", "*.dbc"))
    edit(d)
    return d


def _score(folder: Path, overrides: dict | None = None) -> dict[str, float]:
    drive = load_drive(folder)
    params = Params().with_overrides({"fusion.method": "ekf", **(overrides or {})})
    result = run_drive(drive, params)
    err = error_series(result.track, drive.reference, evaluation_plane(drive))
    ok = np.isfinite(err.horizontal_m)
    modes = list(result.track.mode)
    return {
        "init_share": sum(m == Mode.INIT for m in modes) / len(modes),
        "dr_share": sum(m == Mode.DR for m in modes) / len(modes),
        "coverage": float(np.mean(ok)),
        "lat_mean_m": float(np.mean(np.abs(err.lateral_m[ok]))),
        "hor_rms_m": float(np.sqrt(np.mean(err.horizontal_m[ok] ** 2))),
        "hor_max_m": float(np.max(err.horizontal_m[ok])),
        "within_3std": float(np.mean(err.horizontal_m[ok] <= 3.0 * err.h_std_m[ok])),
    }


def _assert_good(m: dict[str, float], lat_mean_m: float = 0.6, hor_max_m: float = 6.0) -> None:
    assert m["init_share"] <= 0.10, m
    assert m["dr_share"] <= 0.20, m
    assert m["lat_mean_m"] <= lat_mean_m, m
    assert m["hor_max_m"] <= hor_max_m, m
    assert m["within_3std"] >= 0.95, m


@pytest.mark.parametrize("std_m", [0.3, 1.0, 2.5])
def test_receiver_std_column_initialises(tmp_path, std_m):
    """Row 1: a std column (0.3 / 1.0 / 2.5 m) kept every fix out of the heading fit: never initialised."""
    d = _variant(tmp_path, f"std-{std_m}", lambda d: _rewrite(d / "gnss.csv", _set_column("h_std_m", lambda c, h: str(std_m))))
    _assert_good(_score(d))


def test_can_at_4hz(tmp_path):
    """Row 2: wheels and yaw rate cut to ~4 Hz: wheels-stale on every row, dr-only 91 %, 56 m."""
    def edit(d):
        for f in ("wheels.csv", "yaw_rate.csv"):
            _rewrite(d / f, lambda rows: [rows[0]] + rows[1::20])
    _assert_good(_score(_variant(tmp_path, "can-4hz", edit)))


def test_tight_validation_threshold_is_not_a_trap(tmp_path):
    """Row 3: validation.max_error_m = 0.3 rejected 544 of 579 good fixes: 57 m."""
    _assert_good(_score(COMMA, {"validation.max_error_m": 0.3}))


def test_gnss_at_1hz(tmp_path):
    """Row 7: gnss.csv cut to 1 Hz: lateral mean 58 m, max 185 m."""
    d = _variant(tmp_path, "gnss-1hz", lambda d: _rewrite(d / "gnss.csv", lambda rows: [rows[0]] + rows[1::10]))
    _assert_good(_score(d))


def test_gnss_clock_offset_learned_by_default():
    """Row 11: the drive's GNSS clock is ~0.1-0.17 s early against CAN: horizontal RMS 2.07 m, now <= 0.8 m unset."""
    m = _score(COMMA)
    _assert_good(m)
    assert m["hor_rms_m"] <= 0.8, m


def test_gnss_clock_late_by_0_2s(tmp_path):
    """The independent checker's variant: every fix stamped 0.2 s late."""
    d = _variant(tmp_path, "late", lambda d: _rewrite(d / "gnss.csv", _set_column("t_s", lambda c, h: f"{float(c[h.index('t_s')]) + 0.2:.3f}")))
    _assert_good(_score(d))


# ---------------------------------------------------------------- synthetic rows (tests/synth.py)
def _errors(steps, truth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.array([s.t_s for s in steps])
    e = np.array([s.east_m for s in steps])
    n = np.array([s.north_m for s in steps])
    h = np.array([s.h_std_m for s in steps])
    err = np.hypot(e - np.interp(t, truth.t_s, truth.east_m), n - np.interp(t, truth.t_s, truth.north_m))
    return t - truth.t_s[0], err, h


def test_tunnel_exit_with_a_wrong_heading_is_not_a_lock_out():
    """Row 5: 60 s without GNSS at 30 m/s, drift learning off, 0.03 deg/s residual: ~2 deg off at the exit;
    clean RTK after the exit was never trusted again (214 m). Now back within 0.3 m 15 s after the exit."""
    truth = make_truth(200.0, lambda t: 30.0, lambda t: 0.01 * math.sin(t / 20.0))
    samples = sensor_samples(truth, yaw_offset_rps=0.03 * DEG, gnss_gaps=((60.0, 120.0),), gnss_noise_m=0.02, seed=21)
    rel, err, h = _errors(run(Engine(EKF.with_overrides({"drift.enabled": False})), samples), truth)
    ok = np.isfinite(err)
    assert np.max(err[rel > 135.0]) < 0.3, np.max(err[rel > 135.0])
    assert np.mean(err[ok] <= 3.0 * h[ok]) >= 0.95


def test_an_overconfident_filter_still_finds_its_way_back():
    """The invariant behind row 5: even a filter told its offset is known (so its covariance lies after the
    tunnel and the gate refuses the clean fixes) takes GNSS back: re-anchored after ekf.reanchor_s."""
    truth = make_truth(240.0, lambda t: 30.0, lambda t: 0.01 * math.sin(t / 20.0))
    samples = sensor_samples(truth, yaw_offset_rps=0.03 * DEG, gnss_gaps=((60.0, 120.0),), gnss_noise_m=0.02, seed=21)
    params = EKF.with_overrides({"ekf.initial_offset_std_dps": 0.0001, "ekf.offset_walk_dps": 1e-7,
                                      "ekf.yaw_noise_dps": 1e-4})
    eng = Engine(params)
    rel, err, h = _errors(run(eng, samples), truth)
    wait = params.ekf.reanchor_s
    before = np.max(err[(rel > 125.0) & (rel < 120.0 + wait)])
    assert before > 5.0  # the lie: refused, far off
    assert np.max(err[rel > 120.0 + wait + 30.0]) < 1.0, np.max(err[rel > 120.0 + wait + 30.0])
    assert eng.rejections["way back: GNSS self-consistent but far from DR, re-anchored"] >= 1


def test_cold_offset_then_long_tunnel_recovers():
    """Row 6: 0.1 deg/s offset learned cold, then 60 s of tunnel at 15 m/s: 6.3 deg off at the exit, 446 m.
    Now the offset is learned before the tunnel, and GNSS is taken back after it."""
    truth = make_truth(240.0, lambda t: 15.0, lambda t: 0.02 * math.sin(t / 15.0))
    samples = sensor_samples(truth, yaw_offset_rps=0.1 * DEG, yaw_noise_rps=0.02 * DEG, gnss_gaps=((120.0, 180.0),),
                             gnss_noise_m=0.02, seed=22)
    rel, err, h = _errors(run(Engine(EKF), samples), truth)
    assert np.max(err[(rel > 120.0) & (rel < 180.0)]) < 0.01 * 15.0 * 60.0  # tunnel drift <= 1 % of distance
    assert np.max(err[rel > 195.0]) < 0.5
    assert np.mean(err[np.isfinite(err)] <= 3.0 * h[np.isfinite(err)]) >= 0.95


def test_1hz_gnss_with_an_offset_keeps_trust():
    """Row 8: 1 Hz GNSS, 0.3 deg/s offset: trust lost at 8 s and never back, median error 715 m."""
    truth = make_truth(300.0, lambda t: 20.0, lambda t: 0.03 * math.sin(t / 25.0))
    samples = sensor_samples(truth, yaw_offset_rps=0.3 * DEG, gnss_rate_hz=1.0, gnss_noise_m=0.02, seed=23)
    eng = Engine(EKF)
    steps = run(eng, samples)
    rel, err, h = _errors(steps, truth)
    ok = np.isfinite(err)
    assert np.mean(ok) > 0.9
    assert np.median(err[ok]) < 0.3
    assert abs(eng.calibration().yaw_offset_rps - 0.3 * DEG) < 0.02 * DEG


def test_half_hz_gnss_initialises():
    """Row 9: 0.5 Hz GNSS never initialised (max_epoch_gap_s 1.5 s)."""
    truth = make_truth(200.0, lambda t: 15.0, lambda t: 0.02 * math.sin(t / 25.0))
    samples = sensor_samples(truth, gnss_rate_hz=0.5, gnss_noise_m=0.3, gnss_std_m=0.3, gnss_fix=Fix.RTK_FLOAT, seed=24)
    rel, err, h = _errors(run(Engine(EKF), samples), truth)
    ok = np.isfinite(err)
    assert rel[ok][0] < 30.0  # initialised within 30 s of moving
    assert np.median(err[ok]) < 1.0
    assert np.mean(err[ok] <= 3.0 * h[ok]) >= 0.95


@pytest.mark.parametrize("offset_dps", [0.7, 1.0, -1.5])
def test_large_cold_offsets_are_learned(offset_dps):
    """Row 10: a cold start with 0.7 or 1.0 deg/s was never learned (permanent dr-only); up to 1.5 now."""
    truth = make_truth(300.0, lambda t: 15.0, lambda t: 0.03 * math.sin(t / 20.0))
    samples = sensor_samples(truth, yaw_offset_rps=offset_dps * DEG, yaw_noise_rps=0.02 * DEG, gnss_noise_m=0.02, seed=25)
    eng = Engine(EKF)
    steps = run(eng, samples)
    rel, err, h = _errors(steps, truth)
    ok = np.isfinite(err)
    assert rel[ok][0] < 30.0
    assert abs(eng.calibration().yaw_offset_rps - offset_dps * DEG) < 0.02 * DEG
    late = rel > 120.0
    assert np.max(err[late]) < 0.3
    assert sum(s.mode == Mode.DR for s in steps) / len(steps) < 0.05


def test_an_absurd_receiver_std_is_not_believed():
    """Found by the property test: one fix claiming h_std = 1e154 m squared to 1e308 in the filter's variances and
    h_std became inf. Such a std is no std: the fix type's default is used, and the fix is counted."""
    truth = make_truth(60.0, lambda t: 10.0, lambda t: 0.0)
    samples = sensor_samples(truth, gnss_noise_m=0.02, seed=26)
    fixes = [i for i, s in enumerate(samples) if isinstance(s, GnssPosition)]
    samples[fixes[100]] = samples[fixes[100]]._replace(h_std_m=1e154)
    samples[fixes[200]] = samples[fixes[200]]._replace(h_std_m=-3.0)
    eng = Engine(EKF)
    rel, err, h = _errors(run(eng, samples), truth)
    ok = np.isfinite(err)
    assert np.all(np.isfinite(h[ok])) and np.max(h[ok]) < 3.0
    assert eng.rejections["gnss: implausible std (the fix type's default used)"] == 2
    assert np.max(err[ok & (rel > 20.0)]) < 0.1
