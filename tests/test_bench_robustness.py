"""The robustness benchmark (issue 11, point 9): criteria on hand-made arrays with known answers, the scoring of a
hand-made run, worst-seed selection, the table, JSON and exit codes (injected results through typer's CliRunner),
and one real cell end to end (complete and finite; whether the estimator passes is the benchmark's verdict, not a test's).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rtkdr.bench import criteria as C
from rtkdr.bench import robustness as R
from rtkdr.bench.criteria import Criterion, Score, score
from rtkdr.bench.robustness_report import format_table, format_value, to_json
from rtkdr.eval.metrics import DriftStats

ROOT = Path(__file__).resolve().parents[1]
NAN = math.nan


# --------------------------------------------------------------------------- criteria, known answers
def test_score_directions_nan_and_not_applicable():
    assert score(Criterion.COVERAGE, 0.995, 0.99).passed
    assert not score(Criterion.COVERAGE, 0.98, 0.99).passed
    assert score(Criterion.SIGMA, 0.95, 0.95).passed  # the limit itself passes
    assert score(Criterion.STEPS, 0.3, 0.3).passed
    assert not score(Criterion.STEPS, 0.31, 0.3).passed
    assert not score(Criterion.INIT, NAN, 30.0).passed
    assert not score(Criterion.INIT, math.inf, 30.0).passed
    na = score(Criterion.DRIFT, NAN, 1.0, applicable=False)
    assert na.passed and not na.applicable and format_value(na) == "-"
    assert format_value(score(Criterion.LATERAL, 318252.0, 1.0)) == "3.18e+05/1.000"  # a diverged run stays in its column
    assert format_value(score(Criterion.DIVERGENCE, 12.34, 15.0)) == "12.3/15"
    assert format_value(score(Criterion.LATERAL, 0.0123, 0.0351)) == "0.012/0.035"  # RTK: decided at the millimetre
    assert format_value(score(Criterion.DRIFT, 0.47, 2.25)) == "0.47/2.25"
    assert format_value(score(Criterion.LATERAL_TAIL, math.inf, 3.0)) == "inf/3.00"
    assert format_value(score(Criterion.SIGMA, 0.953, 0.95)) == "95.3"


def test_margin_compares_seeds_on_one_scale():
    assert C.margin(score(Criterion.STEPS, 0.15, 0.3)) == pytest.approx(0.5)
    assert C.margin(score(Criterion.COVERAGE, 0.5, 0.99)) == pytest.approx(1.98)
    assert C.margin(score(Criterion.INIT, NAN, 30.0)) == math.inf
    assert C.margin(score(Criterion.DRIFT, NAN, 1.0, applicable=False)) == 0.0


def test_first_usable_motion_and_init_delay():
    ref_t = np.arange(0.0, 20.0, 0.1)
    speed = np.where(ref_t >= 5.05, 3.0, 0.0)
    fixes = np.arange(0.0, 20.0, 2.0)  # 0, 2, 4, 6, ...
    t_usable = C.first_usable_motion_s(ref_t, speed, fixes)
    assert t_usable == pytest.approx(6.0)
    assert math.isnan(C.first_usable_motion_s(ref_t, np.zeros_like(ref_t), fixes))  # never moves
    assert math.isnan(C.first_usable_motion_s(ref_t, speed, np.array([])))  # no usable fix
    track_t = np.arange(0.0, 60.0, 0.5)
    assert C.init_delay_s(track_t, track_t >= 17.0, t_usable) == pytest.approx(11.0)
    assert C.init_delay_s(track_t, track_t >= 1.0, t_usable) == 0.0  # initialised at standstill already
    assert C.init_delay_s(track_t, np.zeros(len(track_t), bool), t_usable) == math.inf
    assert math.isnan(C.init_delay_s(track_t, track_t >= 1.0, NAN))


def test_coverage_from_counts_only_later_epochs():
    t = np.arange(10.0)
    err = np.array([NAN, NAN, NAN, 1, 1, 1, 1, NAN, 1, 1])
    assert C.coverage_from(t, err, 5.0) == pytest.approx(4 / 5)
    assert C.coverage_from(t, err, 0.0) == pytest.approx(6 / 10)
    assert math.isnan(C.coverage_from(t, err, 10.5))


def test_lateral_means_on_common_epochs_and_ratio():
    fused = np.array([1.0, -1.0, NAN, 3.0, 0.5])
    gnss = np.array([2.0, 2.0, 5.0, NAN, -1.0])
    f, g = C.lateral_means_m(fused, gnss)  # epochs 0, 1, 4
    assert (f, g) == (pytest.approx(2.5 / 3), pytest.approx(5.0 / 3))
    assert C.lateral_ratio(f, g) == pytest.approx(0.5)
    assert math.isnan(C.lateral_means_m(np.array([NAN]), np.array([1.0]))[0])
    assert math.isnan(C.lateral_ratio(NAN, 1.0))
    assert C.lateral_ratio(0.0, 0.0) == 0.0 and C.lateral_ratio(0.1, 0.0) == math.inf


def test_lateral_rules_per_receiver_class():
    rtk, dgps = C.lateral_rule("rtk-10hz"), C.lateral_rule("dgps-1hz")
    assert C.lateral_rule("rtk-5hz-float") == rtk and C.lateral_rule("rtk-10hz@10hz") == rtk
    assert C.lateral_rule("dgps-1hz@0.5hz") == dgps and C.lateral_rule("nmea-1hz") == dgps
    assert rtk.mean_limit_m(0.015) == pytest.approx(0.035) and rtk.tail is None  # + 2 cm, not x 1.0
    assert dgps.mean_limit_m(1.23) == pytest.approx(1.28) and dgps.tail == C.TailStat.P95
    assert dgps.tail_limit_m(2.5) == 2.5  # never worse than the fixes in the tail either
    single, lying = C.lateral_rule("single-5hz"), C.lateral_rule("lying-multipath")
    assert single.mean_limit_m(8.6) == pytest.approx(5.16) and single.tail is None
    assert lying.mean_limit_m(3.4) == pytest.approx(1.7) and lying.tail == C.TailStat.MAX
    assert lying.tail_limit_m(15.0) == 3.0  # an absolute bound: whatever the fixes' lies


def test_lateral_tails_and_sigma_usefulness():
    fused = np.r_[np.full(95, 0.1), np.full(5, 2.0), NAN]
    gnss = np.r_[np.full(90, 1.0), np.full(10, -4.0), 1.0]  # the nan epoch is left out of both
    f95, g95 = C.lateral_tails_m(fused, gnss, C.TailStat.P95)
    assert f95 == pytest.approx(np.percentile(fused[:100], 95)) and g95 == pytest.approx(4.0)
    assert C.lateral_tails_m(fused, gnss, C.TailStat.MAX) == (2.0, 4.0)
    assert math.isnan(C.lateral_tails_m(np.array([NAN]), np.array([1.0]), C.TailStat.MAX)[0])
    err = np.array([0.1, 0.2, 0.3, NAN, 5.0])
    std = np.array([0.3, 0.6, 0.9, 1.0, NAN])  # the median over the epochs with both: 0.6 / 0.2
    assert C.sigma_usefulness(err, std) == pytest.approx(3.0)
    assert score(Criterion.SIGMA_USEFUL, C.sigma_usefulness(err, std), C.SIGMA_USEFUL_MAX).passed  # the limit passes
    assert not score(Criterion.SIGMA_USEFUL, C.sigma_usefulness(err, 10 * std), C.SIGMA_USEFUL_MAX).passed
    assert math.isnan(C.sigma_usefulness(err, np.full(5, NAN)))
    assert C.sigma_usefulness(np.zeros(3), np.full(3, 0.1)) == math.inf  # a perfect track claiming 10 cm is no use


def test_drift_limit_follows_the_oracle():
    assert C.drift_limit_pct(1000.0, 5.0) == 1.0  # 1.5 x 5 m = 0.75 %: the 1 % bound
    assert C.drift_limit_pct(2500.0, 39.3) == pytest.approx(100 * 1.5 * 39.3 / 2500)  # a 181 s tunnel's gyro walk
    assert C.drift_limit_pct(1000.0, NAN) == 1.0  # no oracle: 1 %
    assert math.isnan(C.drift_limit_pct(0.0, 1.0))


def test_recent_gnss_window_and_divergence():
    t = np.array([5.0, 10.0, 25.0, 40.0, 40.5, 70.0, 100.0])
    fixes = np.array([10.0, 60.0])
    assert C.recent_gnss(t, fixes, 30.0).tolist() == [False, True, True, True, False, True, False]
    assert not C.recent_gnss(t, np.array([]), 30.0).any()
    assert C.divergence_limit_m(2.0) == 10.0
    assert C.divergence_limit_m(5.0) == pytest.approx(15.0)
    assert C.divergence_limit_m(NAN) == 10.0
    err = np.array([1.0, 50.0, NAN, 7.0])
    assert C.max_error_where(err, np.array([True, False, True, True])) == 7.0
    assert math.isnan(C.max_error_where(err, np.array([False, False, True, False])))
    assert C.time_of_max_s(t[:4], err, np.array([True, False, True, True])) == 40.0  # the 7 m; the 50 m is masked out
    assert math.isnan(C.time_of_max_s(t[:4], err, np.zeros(4, bool)))


def test_drift_growth_and_entry_error():
    t = np.arange(0.0, 10.0)
    err = np.array([NAN, NAN, NAN, 1.0, 1.5, 2.0, 3.0, 0.5, 0.5, 0.5])
    assert C.entry_error_m(t, err, 2.0) == 1.0  # first finite at or after the start
    assert C.entry_error_m(t, err, 6.0) == 3.0
    assert math.isnan(C.entry_error_m(t, err, 10.0))
    assert C.drift_growth_pct(3.0, 1.0, 100.0) == pytest.approx(2.0)
    assert C.drift_growth_pct(0.8, 1.0, 100.0) == 0.0  # better than on entry: no growth
    assert C.drift_growth_pct(NAN, NAN, 100.0) == math.inf  # no position in the segment
    assert math.isnan(C.drift_growth_pct(1.0, 0.5, 0.0))


def test_gnss_return_times():
    one_hz = np.r_[np.arange(0.0, 11.0), np.arange(20.0, 31.0)]
    assert C.gnss_return_times_s(one_hz).tolist() == [20.0]
    assert len(C.gnss_return_times_s(np.arange(0.0, 100.0, 2.0))) == 0  # 0.5 Hz: its own interval is no outage
    half_hz = np.r_[np.arange(0.0, 20.0, 2.0), np.arange(26.0, 40.0, 2.0)]  # 8 s pause > 2.5 x 2 s
    assert C.gnss_return_times_s(half_hz).tolist() == [26.0]
    assert len(C.gnss_return_times_s(np.array([0.0, 10.0]))) == 0


def test_recovery_ratio_window_floor_and_missing():
    t = np.arange(0.0, 60.0, 0.5)
    gnss = np.where(t < 20, NAN, 1.0)  # GNSS back at 20 s, 1 m error
    fused = np.where(t < 35, 5.0, 1.5)  # still 5 m off until 35 s
    assert C.recovery_ratio(t, fused, gnss, 20.0) == pytest.approx(5.0)  # window 30..40 s holds the 5 m
    assert C.recovery_ratio(t, np.full(len(t), 1.5), gnss, 20.0) == pytest.approx(1.5)
    rtk = np.where(t < 20, NAN, 0.01)  # centimetre RTK: judged against the 0.1 m floor
    assert C.recovery_ratio(t, np.full(len(t), 0.15), rtk, 20.0) == pytest.approx(1.5)
    assert C.recovery_ratio(t, np.where(t < 32, NAN, 1.0), gnss, 20.0) == math.inf  # no position in the window
    assert math.isnan(C.recovery_ratio(t, fused, np.full(len(t), NAN), 20.0))  # GNSS gone again: nothing to judge


def test_recovery_ratio_passes_the_fixes_themselves():
    """A track that is the GNSS-only track is back at once, however much the fixes spread (ratio 1)."""
    t = np.arange(0.0, 60.0, 0.5)
    rng = np.random.default_rng(3)
    gnss = np.where(t < 20, NAN, np.abs(rng.normal(0.0, 2.0, len(t))))  # metre-level fixes: max ~3 x median
    assert np.nanmax(gnss[(t >= 30) & (t <= 40)]) > 2.0 * np.nanmedian(gnss[(t >= 30) & (t <= 40)])
    assert C.recovery_ratio(t, np.where(t < 20, 9.0, gnss), gnss, 20.0) == pytest.approx(1.0)


# --------------------------------------------------------------------------- one hand-made run
def _series(**changes) -> R.RunSeries:
    """200 s along a straight road: still for 10 s, then 10 m/s; 1 Hz fixes with a 20 s outage at 100-120 s.

    GNSS-only: 2 m lateral error; fused: 1 m lateral error, horizontal 1 m growing to 2.5 m through the outage.
    """
    t = np.round(np.arange(0.0, 200.0, 0.1), 6)
    speed = np.where(t >= 10.05, 10.0, 0.0)
    fix_t = np.r_[np.arange(0.0, 100.0), np.arange(120.0, 200.0)]
    gnss = np.where((t > 99.5) & (t < 120.0), NAN, 2.0)
    fused = np.where((t >= 100) & (t <= 120), 1.0 + 1.5 * (t - 100) / 20, 1.0)
    drift = DriftStats(label="outage", t_start_s=100.0, t_end_s=120.0, length_m=200.0, max_error_m=2.5,
                       end_error_m=2.5, drift_pct=1.25, coverage=1.0)
    base = dict(t_s=t, ref_speed_mps=speed, fused_lat_m=np.full(len(t), 1.0), fused_h_m=fused, gnss_lat_m=gnss,
                gnss_h_m=gnss, track_t_s=t, track_initialised=t >= 15.0, fix_t_s=fix_t, gnss_h_p95_m=2.0,
                drift=(drift,), max_step_excess_m=0.05, within_3sigma=0.97)
    base.update(changes)
    return R.RunSeries(**base)


SINGLE = C.lateral_rule("single-5hz")


def test_score_series_known_run():
    scores, fig = R.score_series(_series(), SINGLE)
    by = {s.criterion: s for s in scores}
    assert [s.criterion for s in scores] == list(Criterion)
    assert all(s.passed for s in scores), [s for s in scores if not s.passed]
    assert by[Criterion.INIT].value == pytest.approx(4.0)  # first moving fix at 11 s, initialised at 15 s
    assert by[Criterion.COVERAGE].value == 1.0
    assert by[Criterion.LATERAL].value == pytest.approx(1.0)  # on the epochs GNSS covers: 1 m vs 2 m ...
    assert by[Criterion.LATERAL].limit == pytest.approx(1.2)  # ... single-point: <= 0.6 x 2 m
    assert not by[Criterion.LATERAL_TAIL].applicable
    assert by[Criterion.DIVERGENCE].value == pytest.approx(2.5) and by[Criterion.DIVERGENCE].limit == 10.0
    assert by[Criterion.DRIFT].value == pytest.approx(0.75)  # (2.5 - 1.0) m over 200 m
    assert by[Criterion.RECOVERY].value == pytest.approx(0.5)  # 1 m vs GNSS-only 2 m, 130-140 s
    assert not by[Criterion.SIGMA_USEFUL].applicable  # no h_std series given
    assert fig["n_gnss_returns"] == 1 and fig["gnss_lat_mean_m"] == pytest.approx(2.0)


def test_score_series_rules_tail_sigma_and_oracle():
    """The dgps rule's p95 tail, the lying rule's 3 m max, h_std usefulness, and an oracle that lifts the drift bound."""
    s = _series()
    t = s.t_s
    lat = np.where((t > 50) & (t < 65), 3.5, 1.0)  # a 15 s lie passed on: 3.5 m (8 % of the epochs), mean 1.21 m
    dgps = C.lateral_rule("dgps-1hz")
    by = {x.criterion: x for x in R.score_series(_series(fused_lat_m=lat), dgps)[0]}
    assert by[Criterion.LATERAL].passed and by[Criterion.LATERAL].limit == pytest.approx(2.05)
    assert by[Criterion.LATERAL_TAIL].value == pytest.approx(3.5) and by[Criterion.LATERAL_TAIL].limit == pytest.approx(2.0)
    assert not by[Criterion.LATERAL_TAIL].passed  # p95 3.5 m > the fixes' 2 m
    by = {x.criterion: x for x in R.score_series(_series(fused_lat_m=lat), C.lateral_rule("lying-multipath"))[0]}
    assert by[Criterion.LATERAL_TAIL].value == pytest.approx(3.5) and not by[Criterion.LATERAL_TAIL].passed  # > 3 m
    assert by[Criterion.LATERAL].value == pytest.approx(1.0 + 2.5 * 149 / 1795, abs=0.01) and not by[Criterion.LATERAL].passed
    assert by[Criterion.LATERAL].limit == pytest.approx(1.0)  # 0.5 x the fixes' 2 m
    by = {x.criterion: x for x in R.score_series(_series(fused_h_std_m=np.full(len(t), 2.0)), dgps)[0]}
    assert by[Criterion.SIGMA_USEFUL].value == pytest.approx(2.0) and by[Criterion.SIGMA_USEFUL].passed  # 2 m / 1 m
    by = {x.criterion: x for x in R.score_series(_series(fused_h_std_m=np.full(len(t), 4.0)), dgps)[0]}
    assert not by[Criterion.SIGMA_USEFUL].passed  # honest, but 4 x the error
    big = _series(fused_h_m=np.where((t >= 100) & (t <= 120), 1.0 + 3.0 * (t - 100) / 20, 1.0),
                  drift=(DriftStats(label="outage", t_start_s=100.0, t_end_s=120.0, length_m=200.0, max_error_m=4.0,
                                      end_error_m=4.0, drift_pct=2.0, coverage=1.0),))
    by = {x.criterion: x for x in R.score_series(big, dgps)[0]}
    assert by[Criterion.DRIFT].value == pytest.approx(1.5) and not by[Criterion.DRIFT].passed  # 3 m over 200 m > 1 %
    oracle = R.score_series(R.RunSeries(**{**big.__dict__, "drift_oracle_m": (2.5,)}), dgps)[0]
    d = {x.criterion: x for x in oracle}[Criterion.DRIFT]
    assert d.limit == pytest.approx(100 * 1.5 * 2.5 / 200) and d.passed  # the gyro walk no estimator knows: 1.875 %


def test_score_series_catches_each_failure():
    s = _series()
    t = s.t_s
    bad = s.fused_h_m.copy()
    bad[(t > 150) & (t < 151)] = 50.0  # a divergence with GNSS present
    bad[(t > 60) & (t < 70)] = NAN  # a dropout: coverage 1 - 99/1900
    bad[(t >= 130) & (t <= 135)] = 9.0  # not back 10 s after the outage
    scores, _ = R.score_series(_series(fused_h_m=bad, fused_lat_m=np.full(len(t), 1.8), track_initialised=t >= 50.0,
                                       max_step_excess_m=1.2, within_3sigma=0.5), SINGLE)
    by = {x.criterion: x for x in scores}
    assert by[Criterion.COVERAGE].value == pytest.approx(1 - 99 / 1590) and not by[Criterion.COVERAGE].passed
    assert by[Criterion.INIT].value == pytest.approx(39.0) and not by[Criterion.INIT].passed
    assert by[Criterion.LATERAL].value == pytest.approx(1.8) and not by[Criterion.LATERAL].passed  # > 0.6 x 2 m
    assert by[Criterion.DIVERGENCE].value == 50.0 and not by[Criterion.DIVERGENCE].passed
    assert by[Criterion.RECOVERY].value == pytest.approx(4.5) and not by[Criterion.RECOVERY].passed
    assert not by[Criterion.STEPS].passed and not by[Criterion.SIGMA].passed
    assert by[Criterion.DRIFT].passed  # the outage itself is unchanged


def test_no_tunnel_and_no_outage_are_not_applicable():
    t = np.round(np.arange(0.0, 200.0, 0.1), 6)
    scores, _ = R.score_series(_series(fix_t_s=np.arange(0.0, 200.0), gnss_lat_m=np.full(len(t), 2.0),
                                       gnss_h_m=np.full(len(t), 2.0), drift=()), C.lateral_rule("rtk-10hz"))
    by = {x.criterion: x for x in scores}
    assert not by[Criterion.DRIFT].applicable and not by[Criterion.RECOVERY].applicable
    assert all(x.passed for x in scores)


# --------------------------------------------------------------------------- aggregation, table, JSON, exit codes
FAKE = (R.make_cell("parking", "rtk-10hz", "can-50hz"), R.make_cell("hills", "dgps-1hz", "can-5hz-noimu", rate_hz=0.5))


def _record(cell: R.Cell, seed: int, bad: frozenset = frozenset()) -> R.RunRecord:
    good = {c: 1.0 for c in Criterion}
    scores = tuple(score(c, (0.5 if c in bad else 1.0) if C.HIGHER_IS_BETTER.get(c, False) else (3.0 if c in bad else 0.1 * (seed + 1)),
                         good[c] * (0.9 if C.HIGHER_IS_BETTER.get(c, False) else 1.0)) for c in Criterion)
    return R.RunRecord(cell=cell.name, seed=seed, scores=scores)


def fake_runner_factory(failing: dict):
    def runner(cell, seed, overrides):
        return _record(cell, seed, failing.get((cell.name, seed), frozenset()))
    return runner


def test_cell_names_and_limits():
    assert FAKE[1].name == "hills/dgps-1hz@0.5Hz/can-5hz-noimu"
    assert FAKE[1].lateral_rule == C.DGPS_RULE and FAKE[0].lateral_rule == C.RTK_RULE
    names = [c.name for c in R.MATRIX]
    assert len(names) == len(set(names)) >= 20
    assert R.select_cells(["hills/*"], FAKE) == (FAKE[1],)
    with pytest.raises(R.CellSelectionError, match="no cell matches nope"):
        R.select_cells(["nope"], FAKE)


def test_worst_seed_and_cell_verdict():
    runner = fake_runner_factory({(FAKE[0].name, 1): frozenset({Criterion.LATERAL})})
    results = R.run_matrix(FAKE, (0, 1, 2), runner=runner)
    assert [r.cell for r in results] == list(FAKE)
    first, second = results
    assert not first.passed and second.passed and not R.all_passed(results)
    worst = dict((s.criterion, (seed, s)) for seed, s in first.worst)
    assert worst[Criterion.LATERAL][0] == 1 and not worst[Criterion.LATERAL][1].passed
    assert worst[Criterion.STEPS][0] == 2  # 0.3 is the largest of 0.1, 0.2, 0.3
    table = format_table(results, wall_s=12.0)
    assert "parking/rtk-10hz/can-50hz" in table and "3.000/1.000 FAIL" in table
    assert "1/2 cells PASS (6 runs, 12 s)" in table and "lateral 1" in table and "-> FAIL" in table
    assert "p90 of 3, worst seed" in table and "3.000/1.000 s1" in table  # nearest rank of 3 seeds: the worst
    doc = json.loads(json.dumps(to_json(results)))
    assert doc["passed"] is False and doc["n_cells_passed"] == 1
    assert doc["cells"][0]["runs"][1]["passed"] is False
    assert [p["seed"] for p in doc["cells"][0]["p90"]][:3] == [2, 2, 1]  # ties (coverage): the last of the order


def test_p90_is_the_ninth_of_ten_seeds():
    """Ten seeds: the worst decides PASS, the 90th percentile (nearest rank) is the second worst; '-' seeds left out."""
    cell = R.make_cell("tunnel-1km", "dgps-1hz", "can-5hz-noimu")
    steps = [0.05, 0.29, 0.1, 0.2, 0.31, 0.15, 0.12, 0.02, 0.25, 0.07]  # seed 4 fails, seed 1 is the p90
    runs = []
    for seed, step in enumerate(steps):
        scores = tuple(score(c, step, C.STEP_EXCESS_MAX_M) if c == Criterion.STEPS else
                       score(c, NAN, 1.0, applicable=seed in (3, 8)) if c == Criterion.DRIFT else
                       score(c, 1.0, 0.9) if C.HIGHER_IS_BETTER.get(c, False) else score(c, 0.1, 1.0) for c in Criterion)
        runs.append(R.RunRecord(cell=cell.name, seed=seed, scores=scores))
    (res,) = R.collect((cell,), runs)
    worst, p90 = dict((s.criterion, k) for k, s in res.worst), dict((s.criterion, (k, s)) for k, s in res.p90)
    assert worst[Criterion.STEPS] == 4 and not res.passed
    assert p90[Criterion.STEPS][0] == 1 and p90[Criterion.STEPS][1].value == pytest.approx(0.29)
    assert np.percentile(steps, 90, method="inverted_cdf") == pytest.approx(0.29)  # the same as numpy's nearest rank
    assert p90[Criterion.DRIFT][0] in (3, 8) and p90[Criterion.DRIFT][1].applicable  # over the 2 seeds with a tunnel


def test_parse_seeds():
    assert R.parse_seeds("0-9") == tuple(range(10)) == R.SEEDS
    assert R.parse_seeds("3") == (3,) and R.parse_seeds(" 7 - 9 ") == (7, 8, 9)
    assert R.parse_seeds("0-2,7,1") == (0, 1, 2, 7)
    for bad in ("9-0", "a", "-1", "1-", "", "1-2-3"):
        with pytest.raises(R.SeedRangeError):
            R.parse_seeds(bad)


def test_error_record_fails_every_criterion():
    rec = R.RunRecord(cell="x", seed=0, scores=R.failed_scores("RuntimeError: boom"), error="RuntimeError: boom")
    assert not rec.passed and len(rec.scores) == len(Criterion)
    res = R.collect((R.make_cell("x"),), [])  # no runs at all is no pass
    assert not res[0].passed


@pytest.fixture
def fake_matrix(monkeypatch):
    failing: dict = {}
    monkeypatch.setattr(R, "MATRIX", FAKE)
    monkeypatch.setattr(R, "run_one", fake_runner_factory(failing))
    return failing


def _cli(*args):
    from rtkdr.cli.main import app

    return CliRunner().invoke(app, ["bench", "robustness", *args])


def test_cli_exit_codes_and_json(fake_matrix, tmp_path):
    ok = _cli("--seed", "0", "--json", str(tmp_path / "r.json"))
    assert ok.exit_code == 0, ok.output
    assert "2/2 cells PASS" in ok.output
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["passed"] is True and [c["cell"] for c in doc["cells"]] == [c.name for c in FAKE]
    fake_matrix[(FAKE[1].name, 0)] = frozenset({Criterion.SIGMA})
    bad = _cli("--seed", "0", "--cell", "hills/*")
    assert bad.exit_code == 1 and "0/1 cells PASS" in bad.output and "50.0 FAIL" in bad.output
    assert _cli("--cell", "no-such-cell").exit_code == 2
    fake_matrix.clear()
    ranged = _cli("--seeds", "0-2", "--seed", "7")
    assert ranged.exit_code == 0 and "2/2 cells PASS (8 runs" in ranged.output and "p90 of 4, worst seed" in ranged.output
    default = _cli("--cell", "parking/*")
    assert default.exit_code == 0 and "(10 runs" in default.output  # seeds 0-9 by default
    for bad in ("9-0", "x"):
        res = _cli("--seeds", bad)
        assert res.exit_code == 2 and "--seeds" in res.output, res.output
    listed = _cli("--list")
    assert listed.exit_code == 0 and listed.output.split() == [c.name for c in FAKE]


def test_cli_accuracy_exits_1_on_a_fail(monkeypatch):
    from rtkdr.bench import accuracy as A
    from rtkdr.cli.main import app

    def suite(passed):
        return [A.ScenarioSummary("parking", 1, {}, {}, {}, [A.Check("x", 1.0, "<= 2", True), A.Check("y", 3.0, "<= 2", passed)])]

    monkeypatch.setattr(A, "format_table", lambda s: "table")
    for passed, code in ((True, 0), (False, 1)):
        monkeypatch.setattr(A, "run_suite", lambda *a, passed=passed, **k: suite(passed))
        res = CliRunner().invoke(app, ["bench", "accuracy", "--scenario", "parking", "--seed", "0"])
        assert res.exit_code == code, res.output
    assert not A.all_passed([]) and A.all_passed(suite(True)) and not A.all_passed(suite(False))


def test_script_rejects_an_unknown_cell():
    res = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "robustness.py"), "--cell", "no-such-cell"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "no cell matches no-such-cell" in res.stderr


# --------------------------------------------------------------------------- one real cell, end to end
REAL = R.make_cell("parking", "dgps-1hz", "can-5hz-noimu")


def test_real_cell_complete_finite_and_same_in_two_processes():
    results = R.run_matrix((REAL,), (0, 1), jobs=2)
    runs = results[0].runs
    assert [r.seed for r in runs] == [0, 1]
    for rec in runs:
        assert rec.error == "", rec.error
        assert [s.criterion for s in rec.scores] == list(Criterion)
        for s in rec.scores:
            assert isinstance(s, Score) and math.isfinite(s.limit)
            if s.applicable:
                assert not math.isnan(s.value), s
        assert all(math.isfinite(v) for v in (rec.fused_lat_mean_m, rec.gnss_lat_mean_m, rec.fused_h_max_m, rec.gnss_h_p95_m))
        assert rec.gnss_lat_mean_m > 0.3  # a metre-level receiver really was simulated
    in_process = R.run_one(REAL, 0)
    assert repr(in_process.scores) == repr(runs[0].scores)  # deterministic whichever process ran it (repr: nan == nan)


def test_series_of_run_on_a_perfect_track(tmp_path):
    """The evaluator wiring with known answers: the reference itself as the track, initialised at 20 s, with a
    2 m jump at 3-4 s while initialising (counted in the whole-track steps, not in the judged ones)."""
    from rtkdr.io.drive import load_drive
    from rtkdr.io.track import Track
    from rtkdr.sim import simulate, write_drive

    drive = load_drive(write_drive(simulate("parking", seed=0, gnss_profile="dgps-1hz", vehicle_profile="can-5hz-noimu"),
                                   tmp_path / "d"))
    ref = drive.reference
    rel = ref.t_s - ref.t_s[0]
    lat = np.where((rel >= 3.0) & (rel < 4.0), ref.lat_deg + 2.0 / 111_320.0, ref.lat_deg)
    track = Track.minimal(ref.t_s, lat, ref.lon_deg, h_std_m=np.full(len(rel), 0.1),
                          mode=np.where(rel < 20.0, "init", "gnss"))
    series, ev = R.series_of_run(drive, track)
    scores, fig = R.score_series(series, REAL.lateral_rule)
    by = {s.criterion: s for s in scores}
    t_usable = C.first_usable_motion_s(series.t_s, series.ref_speed_mps, series.fix_t_s) - ref.t_s[0]
    assert 5.0 < t_usable < 10.0  # 5 s lead-in at rest, then the first 1 Hz fix on the move
    assert by[Criterion.INIT].value == pytest.approx(20.0 - t_usable, abs=1e-6)
    assert by[Criterion.COVERAGE].value == 1.0
    assert by[Criterion.LATERAL].value < 0.01 and fig["gnss_lat_mean_m"] > 0.3  # only the 1 s jump is off
    assert by[Criterion.DIVERGENCE].value == pytest.approx(2.0, abs=0.05)  # the jump: GNSS was there
    assert by[Criterion.STEPS].value < 0.01 and series.max_step_excess_all_m == pytest.approx(2.0, abs=0.1)
    assert by[Criterion.SIGMA].value > 0.99
    assert by[Criterion.SIGMA_USEFUL].value > 100 and not by[Criterion.SIGMA_USEFUL].passed  # 10 cm claimed, ~0 error
    assert by[Criterion.LATERAL_TAIL].passed and by[Criterion.LATERAL_TAIL].limit > 0.3  # dgps: p95 vs the fixes' p95
    assert all(s.passed for s in scores if s.criterion != Criterion.SIGMA_USEFUL), [s for s in scores if not s.passed]


def test_the_oracle_lifts_the_drift_bound_of_a_long_slow_tunnel(tmp_path):
    """series_of_run with the SimDrive: every tunnel/outage gets its oracle drift, and in the 2.5 km, 181 s tunnel
    of tunnel-2km with a 5 Hz logger the gyro walk alone (39 m, seed 0) puts the bound above 1 %. The track is the
    reference moved 30 m sideways by the end of the tunnel: growth 1.2 %, a FAIL in v1, a PASS against the oracle."""
    from rtkdr.io.drive import load_drive
    from rtkdr.io.track import Track
    from rtkdr.sim import simulate, write_drive

    sim = simulate("tunnel-2km", seed=0, gnss_profile="dgps-1hz", vehicle_profile="can-5hz-noimu")
    drive = load_drive(write_drive(sim, tmp_path / "d"))
    ref = drive.reference
    (tunnel,) = [s for s in drive.segments if s.label == "tunnel"]
    inside = np.clip((ref.t_s - tunnel.t_start_s) / (tunnel.t_end_s - tunnel.t_start_s), 0.0, 1.0)
    off_m = np.where(ref.t_s <= tunnel.t_end_s, 30.0 * inside, 0.0)
    track = Track.minimal(ref.t_s, ref.lat_deg + off_m / 111_320.0, ref.lon_deg, h_std_m=np.full(len(ref.t_s), 1.0),
                          mode=np.full(len(ref.t_s), "gnss"))
    series, ev = R.series_of_run(drive, track, sim)
    assert len(series.drift_oracle_m) == len(ev.fused.drift) >= 2  # the tunnel and its outage
    oracle = dict(zip((d.label for d in ev.fused.drift), series.drift_oracle_m, strict=True))
    assert 20.0 < oracle["tunnel"] < 60.0  # measured 38.5 m
    by = {s.criterion: s for s in R.score_series(series, REAL.lateral_rule)[0]}
    d = by[Criterion.DRIFT]
    assert 1.0 < d.value < d.limit and d.passed and "oracle" in d.detail, d
    without = {s.criterion: s for s in R.score_series(R.RunSeries(**{**series.__dict__, "drift_oracle_m": ()}),
                                                      REAL.lateral_rule)[0]}[Criterion.DRIFT]
    assert without.limit == 1.0 and not without.passed
