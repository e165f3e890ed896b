"""Sweep building blocks without running anything: grids, job ids, journal lines, ranking, objective."""

from __future__ import annotations

import math

import pytest

from rtkdr.core.config import ConfigError
from rtkdr.sweep.grid import GridAxis, cartesian, combination_at, n_combinations, parse_grid, random_combinations
from rtkdr.sweep.jobs import STATUS_FAILED, STATUS_OK, JobResult, job_id_for, make_jobs
from rtkdr.sweep.metrics import metric_order_key, slug
from rtkdr.sweep.results import ObjectiveError, check_objective, rank_combinations


def test_parse_grid_coerces_values_like_the_parameters():
    axis = parse_grid("validation.max_error_m=[0.3, 1, 2.5]")
    assert axis == GridAxis("validation.max_error_m", (0.3, 1.0, 2.5))
    assert all(isinstance(v, float) for v in axis.values)
    assert parse_grid("validation.fit_points=[3,5]").values == (3, 5)
    assert parse_grid("drift.enabled=[true,false]").values == (True, False)
    assert parse_grid("projection.crs=[tm,utm]").values == ("tm", "utm")  # bare words, like --set
    assert parse_grid("gnss.position_fixes=[[4,5],[1,2,4,5]]").values == ((4, 5), (1, 2, 4, 5))
    assert parse_grid("fusion.blend_time_s=0.7").values == (0.7,)  # a single value: a one-value axis


@pytest.mark.parametrize(
    "text, message",
    [
        ("validation.max_eror_m=[1,2]", "unknown parameter"),
        ("validation.max_error_m=[]", "empty"),
        ("validation.max_error_m", "expected key="),
        ("validation.max_error_m=[a,b]", "must be float"),
        ("validation.max_error_m=[1,1.0]", "repeated"),
        ("gnss.position_fixes=[4,5]", "list of lists"),
    ],
)
def test_parse_grid_errors_name_the_problem(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_grid(text)


def test_cartesian_is_the_product_in_order():
    axes = [GridAxis("a.x", (1, 2)), GridAxis("b.y", ("p", "q", "r"))]
    combos = cartesian(axes)
    assert n_combinations(axes) == 6 == len(combos)
    assert combos[0] == (("a.x", 1), ("b.y", "p")) and combos[1] == (("a.x", 1), ("b.y", "q"))
    assert combos[-1] == (("a.x", 2), ("b.y", "r"))
    assert [combination_at(axes, i) for i in range(6)] == combos


def test_random_combinations_are_seeded_distinct_and_from_the_grid():
    axes = [GridAxis("a.x", tuple(range(10))), GridAxis("b.y", tuple(range(10))), GridAxis("c.z", tuple(range(10)))]
    first = random_combinations(axes, 5, seed=1)
    assert first == random_combinations(axes, 5, seed=1)
    assert first != random_combinations(axes, 5, seed=2)
    assert len(set(first)) == 5 and set(first) <= set(cartesian(axes))
    # more than the grid has: every combination once
    small = [GridAxis("a.x", (1, 2))]
    assert random_combinations(small, 5, seed=0) == cartesian(small)
    with pytest.raises(ConfigError):
        random_combinations(small, 0, seed=0)


def test_job_ids_are_stable_and_ignore_override_order():
    a = job_id_for("/d/x", {"validation.max_error_m": 0.5, "drift.enabled": False})
    b = job_id_for("/d/x", {"drift.enabled": False, "validation.max_error_m": 0.5})
    assert a == b and len(a) == 16
    assert a != job_id_for("/d/y", {"validation.max_error_m": 0.5, "drift.enabled": False})
    assert a != job_id_for("/d/x", {"validation.max_error_m": 0.6, "drift.enabled": False})
    # the fixed (--params/--set) overrides are part of the id: changing them never reuses old results
    combos = [(("validation.max_error_m", 0.5),)]
    plain = make_jobs(["/d/x"], combos)
    fixed = make_jobs(["/d/x"], combos, fixed=(("fusion.blend_time_s", 2.0),))
    assert plain[0].job_id != fixed[0].job_id
    assert plain[0].drive_path == "/d/x" and plain[0].drive == "x"


def test_job_result_json_round_trip_keeps_nan_and_tuples():
    r = JobResult("id1", "c1", "x", "/d/x", (("gnss.position_fixes", (4, 5)), ("validation.max_error_m", 0.5)), STATUS_OK, "", 1.25,
                  {"lat_rms_m": 0.3, "within_1sigma": math.nan})
    line = r.to_json()
    assert "NaN" not in line  # strict JSON
    back = JobResult.from_json(line)
    assert back.combination == r.combination
    assert back.metrics["lat_rms_m"] == 0.3 and math.isnan(back.metrics["within_1sigma"])


def _result(jid, cid, combo, value, status=STATUS_OK):
    return JobResult(jid, cid, "d", "/d", combo, status, "" if status == STATUS_OK else "boom", 0.1, {} if status != STATUS_OK else {"lat_rms_m": value})


def test_ranking_means_over_drives_and_skips_incomplete_combinations():
    c1, c2, c3 = (("k", 1),), (("k", 2),), (("k", 3),)
    results = [
        _result("a", "c1", c1, 0.4), _result("b", "c1", c1, 0.2),  # mean 0.3
        _result("c", "c2", c2, 0.1), _result("d", "c2", c2, math.nan, STATUS_FAILED),  # a failed drive: not ranked
        _result("e", "c3", c3, 0.35), _result("f", "c3", c3, 0.35),
    ]
    ranking = rank_combinations(results, [c1, c2, c3], ["c1", "c2", "c3"], "lat_rms_m")
    assert [s.combo_id for s in ranking] == ["c1", "c3", "c2"]
    assert ranking[0].score == pytest.approx(0.3) and ranking[0].n_drives == 2
    assert not ranking[2].ranked and "failed" in ranking[2].reason
    best_max = rank_combinations(results, [c1, c2, c3], ["c1", "c2", "c3"], "lat_rms_m", maximize=True)
    assert best_max[0].combo_id == "c3"


def test_objective_names_are_checked_with_suggestions():
    check_objective("lat_rms_m")
    check_objective("rtk_hz_p95_m")
    check_objective("seg_tunnel_lat_max_m")  # per-segment: checked again against the table after the run
    with pytest.raises(ObjectiveError, match="did you mean lat_rms_m"):
        check_objective("lat_rsm_m")
    with pytest.raises(ObjectiveError, match="not a metric column"):
        check_objective("seg_tunnel_lat_max_m", ["lat_rms_m", "seg_highway_lat_max_m"])


def test_metric_columns_are_ordered_per_segment():
    names = ["rtk_lat_rms_m", "seg_b_lat_mean_m", "seg_a_hz_max_m", "seg_a_coverage", "lat_rms_m", "cal_wheel_scale", "coverage"]
    assert sorted(names, key=metric_order_key) == [
        "coverage", "lat_rms_m", "seg_a_coverage", "seg_a_hz_max_m", "seg_b_lat_mean_m", "cal_wheel_scale", "rtk_lat_rms_m",
    ]
    assert slug("Tunnel 2 (north)") == "tunnel_2_north"
