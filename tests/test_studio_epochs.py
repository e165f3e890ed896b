"""The engine's record of why a fix was (not) applied (issue 27: StepOutput.fix_*, validation_*, gate_mahalanobis2) and
the epoch debugger's labels over it: a straight synthetic drive with one GNSS jump, known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtkdr.core import Engine, Params
from rtkdr.core.types import (
    VALIDATION_BASE_KINDS,
    Fix,
    GnssPosition,
    Reason,
    WheelSpeed,
    YawRate,
)
from rtkdr.studio.epochs import label_of
from rtkdr.studio.plotdata import _minmax_index, decimate_trace, pack

SPEED_MPS = 10.0
JUMP_T_S, JUMP_M = 20.0, 3.0


def drive(std_m: float, jump: bool = True) -> tuple[list[GnssPosition], list]:
    """25 s due east at 10 m/s: wheels and yaw rate at 50 Hz, RTK fixes at 10 Hz on the truth, one 3 m north at 20 s.
    Returns the fixes and, per fix, the first step output after it was decided (its record)."""
    eng = Engine(Params())
    fixes: list[GnssPosition] = []
    outs: list = []
    for k in range(1, 25 * 50):
        t = k / 50.0
        eng.add(YawRate(t, 0.0))
        out = eng.add(WheelSpeed(t, SPEED_MPS))
        if out is not None:
            outs.append(out)
        if k % 5 == 0:
            north = JUMP_M if jump and abs(t - JUMP_T_S) < 1e-9 else 0.0
            g = GnssPosition(t, SPEED_MPS * t, north, fix=Fix.RTK_FIXED, h_std_m=std_m)
            fixes.append(g)
            eng.add(g)
    by_stamp = {}
    for o in outs:
        if math.isfinite(o.fix_t_s):
            by_stamp.setdefault(o.fix_t_s, o)
    return fixes, [by_stamp.get(g.t_s) for g in fixes]


def test_the_engine_records_why_the_jump_was_refused():
    vp = Params().validation
    fixes, rec = drive(std_m=0.02)
    j = next(i for i, g in enumerate(fixes) if abs(g.t_s - JUMP_T_S) < 1e-9)
    before, jump, after = rec[j - 1], rec[j], rec[j + 1]
    # before the jump: trusted, replayed from a GPS heading lookback_s old, the 10 Hz RTK window is the paper's 5 fixes
    assert before.gnss_reject_reason == Reason.NONE and before.gnss_trusted
    assert VALIDATION_BASE_KINDS[int(before.validation_base_kind)] == "GPS heading"
    assert before.validation_fit_points == vp.fit_points and before.validation_base_age_s >= vp.lookback_s
    assert before.validation_distance_m == pytest.approx(SPEED_MPS * before.validation_base_age_s, rel=1e-6)
    assert before.validation_window == before.validation_passed == vp.consecutive_epochs
    assert before.fix_std_reported == 1.0 and before.fix_std_m == pytest.approx(max(0.02, Params().gnss.min_std_m))
    assert math.isfinite(before.gate_mahalanobis2) and before.gate_mahalanobis2 <= Params().ekf.gate_chi2
    # the jump: interval DR disagrees by the jump itself, at this epoch
    assert jump.fix_t_s == JUMP_T_S and jump.gnss_reject_reason == Reason.NOT_TRUSTED
    assert jump.validation_error_m == pytest.approx(JUMP_M, abs=0.01) and jump.validation_error_m > jump.validation_threshold_m
    assert jump.validation_passed == vp.consecutive_epochs - 1
    # the next fix agrees again, but the trust window still holds the jump: "not yet validated"
    assert after.validation_error_m < after.validation_threshold_m and not after.gnss_trusted
    assert after.validation_passed == vp.consecutive_epochs - 1
    labels = [label_of(o.gnss_reject_reason, o.validation_error_m, o.validation_threshold_m,
                       VALIDATION_BASE_KINDS[int(o.validation_base_kind)], int(o.validation_passed), int(o.validation_window),
                       vp.consecutive_epochs, o.gate_mahalanobis2, Params().ekf.gate_chi2, True) for o in (before, jump, after)]
    assert labels[0] == f"applied (trusted: {vp.consecutive_epochs} of {vp.consecutive_epochs} epochs agree)"
    assert labels[1].startswith("interval DR disagrees at this epoch: 3.0")
    assert labels[2].startswith(f"not yet validated: {vp.consecutive_epochs - 1} of {vp.consecutive_epochs} epochs agree")


def test_an_assumed_std_is_recorded_as_assumed():
    _, rec = drive(std_m=math.nan, jump=False)
    r = [o for o in rec if o is not None][-1]
    assert r.fix_std_reported == 0.0 and r.fix_std_m == pytest.approx(Params().gnss.std_fixed_m)


def test_gate_label_and_unrecorded_fix():
    assert label_of(Reason.GATE, 0.1, 0.5, "GPS heading", 3, 3, 3, 31.4, 13.8, True) == \
        "innovation gate: Mahalanobis^2 31.4 > ekf.gate_chi2 13.8"
    assert label_of(Reason.NOT_TRUSTED, math.nan, 0.5, "none", 1, 3, 3, math.nan, 13.8, True).startswith("not validated at this epoch")
    assert label_of(Reason.NONE, 0.1, 0.5, "GPS heading", 3, 3, 3, 1.0, 13.8, False).startswith("decided in the same step")


def test_level_of_detail_keeps_spikes_gaps_and_values():
    y = np.zeros(100_000)
    y[54_321] = 7.5  # one spike
    y[70_000] = math.nan  # one gap
    tr = {"x": list(range(100_000)), "y": [None if math.isnan(v) else v for v in y], "customdata": list(range(100_000)), "mode": "lines"}
    d = decimate_trace(tr, 4000, minmax=True)
    assert len(d["x"]) <= 4100 and 7.5 in d["y"] and None in d["y"] and d["customdata"] == d["x"]
    assert 54_321 in _minmax_index(y, 4000)
    p = pack([0.5, None, 3.25] * 100)
    got = np.frombuffer(__import__("base64").b64decode(p["bdata"]), dtype=np.float32)
    assert p["dtype"] == "f4" and got[0] == 0.5 and math.isnan(got[1]) and got[2] == 3.25 and len(got) == 300
    assert pack([1.0, 2.0]) == [1.0, 2.0]  # short arrays stay JSON


def test_each_colour_means_one_thing():
    from rtkdr.studio.plotdata import COLOUR_KEY

    colours = [c for _, c in COLOUR_KEY]
    assert len(set(colours)) == len(colours), COLOUR_KEY


def test_the_debugger_shows_the_graphs_residual_and_weight_per_fix(comma_drive):
    """fusion.method = graph (issue 27 point 3): each fix shows the causal factor graph's whitened residual and
    robust weight at the update after it; the Kalman filter's runs show none."""
    pytest.importorskip("gtsam")
    from rtkdr.replay import params_for_drive
    from rtkdr.studio.epochs import EpochReplayer
    from rtkdr.studio.recording import run_recorded

    got = {}
    for method in ("graph", "ekf"):
        result, steps, fixes = run_recorded(comma_drive, params_for_drive(comma_drive, None, {"fusion.method": method}))
        rep = EpochReplayer(steps, fixes, result.params)
        got[method] = [rep.replay(i) for i in range(100, len(fixes.t_s), 25)]
    shown = [r for r in got["graph"] if math.isfinite(r.graph_weight)]
    assert len(shown) >= 0.8 * len(got["graph"])
    for r in shown:  # the bundled drive's fixes agree with the graph: full weight, residuals of a sigma or two
        assert 0.0 < r.graph_weight <= 1.0 and r.graph_residual_sigma >= 0.0
    assert np.median([r.graph_residual_sigma for r in shown]) < 3.0
    assert all(math.isnan(r.graph_weight) for r in got["ekf"])
