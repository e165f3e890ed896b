"""The accuracy benchmark: simulated scenarios with known truth, scored against targets.

For every scenario and seed: simulate a drive (``rtkdr.sim``), run the
estimator (``rtkdr.replay``), evaluate RTK-only beside RTK+DR (``rtkdr.eval``),
and compare the calibrations at 5 minutes of driving with the injected errors
(``truth_sensors.json``). Targets are the issue's (the paper's and u-blox's
figures to beat); each gets PASS or FAIL.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from rtkdr.core import Params
from rtkdr.eval import Evaluation, evaluate_drive
from rtkdr.io.drive import Drive, load_drive
from rtkdr.replay import params_for_drive, run_drive

SCENARIOS: tuple[str, ...] = ("open-highway", "urban-canyon", "tunnel-1km", "hills", "parking")
CALIBRATION_AFTER_S = 300.0  # calibrations are judged after 5 minutes of driving
MOVING_MPS = 0.5  # speed above which the car counts as driving

# targets (issue "Drive simulator with ground truth"); the reference figures to beat in comments
HIGHWAY_LAT_RMS_M = 0.10  # paper 0.48 m; u-blox ZED-F9K 0.20 m cross-track (68 %)
URBAN_LAT_MEAN_M = 1.0  # paper 1.5 m
URBAN_LAT_MAX_M = 3.0  # paper 5.2 m
URBAN_RTK_MEAN_M = 2.5  # the scenario must be hard: RTK-only worse than this mean ...
URBAN_RTK_MAX_M = 12.0  # ... and this max
TUNNEL_DRIFT_PCT = 0.5  # u-blox 1 % of distance
MAX_STEP_EXCESS_M = 0.3  # no output step beyond the distance driven + 0.3 m
WITHIN_3SIGMA = 0.95
YAW_OFFSET_TOL_DPS = 0.02
MOUNT_TOL_DEG = 0.3
SCALE_TOL_PCT = 0.2  # issue "Beyond the paper": wheel scale within 0.2 % after 5 minutes


@dataclass(frozen=True)
class CalibrationErrors:
    """Estimated minus true, at ``CALIBRATION_AFTER_S`` of driving (nan: never reached / not observable)."""

    yaw_offset_dps: float
    mount_pitch_deg: float
    wheel_scale_pct: float


@dataclass(frozen=True)
class CaseResult:
    scenario: str
    seed: int
    evaluation: Evaluation
    calibration: CalibrationErrors
    tunnel_drift_pct: float  # worst tunnel: max horizontal error / tunnel length x 100 (nan: no tunnel)


@dataclass(frozen=True)
class Check:
    name: str
    value: float
    target: str
    passed: bool
    note: str = ""


@dataclass(frozen=True)
class ScenarioSummary:
    scenario: str
    n_seeds: int
    rtk: dict[str, float]
    fused: dict[str, float]
    calibration: dict[str, float]
    checks: list[Check] = field(default_factory=list)


def _truth(drive: Drive) -> dict:
    path = drive.folder / "truth_sensors.json"
    return json.loads(path.read_text()) if path.exists() else {}


def calibration_errors(drive: Drive, track, truth: dict, after_s: float = CALIBRATION_AFTER_S) -> CalibrationErrors:
    """Calibration estimate minus truth at the first track row after ``after_s`` of driving."""
    t = track.t_s
    moving = np.abs(track.speed_mps) > MOVING_MPS
    driving_s = np.concatenate([[0.0], np.cumsum(np.diff(t) * moving[1:])])
    idx = np.searchsorted(driving_s, after_s)
    if idx >= len(t) or not truth:
        return CalibrationErrors(math.nan, math.nan, math.nan)
    yaw = truth.get("yaw_rate", {})
    knots_t, knots = yaw.get("offset_knots_t_s"), yaw.get("offset_knots_dps")
    true_offset = float(np.interp(t[idx], knots_t, knots)) if knots_t else yaw.get("offset_start_dps", math.nan)
    yaw_err = math.degrees(track.yaw_offset_rps[idx]) - true_offset
    mount_true = truth.get("imu", {}).get("mount_pitch_deg", math.nan)
    mount_err = math.degrees(track.mount_pitch_rad[idx]) - mount_true if drive.imu else math.nan
    factors = truth.get("wheels", {}).get("scale_factor", {})
    if isinstance(factors, dict) and {"rl", "rr"} <= set(factors):
        rear = 0.5 * (factors["rl"] + factors["rr"])
    else:
        rear = truth.get("wheels", {}).get("scale_factor_common", math.nan)
    scale_err = (track.wheel_scale[idx] * rear - 1.0) * 100.0
    return CalibrationErrors(yaw_err, mount_err, scale_err)


def run_case(scenario: str, seed: int, params_overrides: dict | None = None, workdir: Path | None = None) -> CaseResult:
    """Simulate, run, evaluate one scenario/seed."""
    from rtkdr.sim import simulate, write_drive

    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        folder = Path(tmp) / f"{scenario}-{seed}"
        write_drive(simulate(scenario, seed=seed), folder)
        drive = load_drive(folder)
        result = run_drive(drive, params_for_drive(drive, None, params_overrides))
        ev = evaluate_drive(result.track, drive)
        cal = calibration_errors(drive, result.track, _truth(drive))
    tunnels = [d.drift_pct for d in ev.fused.drift if d.label == "tunnel"]
    return CaseResult(scenario, seed, ev, cal, max(tunnels) if tunnels else math.nan)


def _agg(values: list[float], how: str) -> float:
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    if len(v) == 0:
        return math.nan
    return float({"mean": v.mean(), "max": v.max(), "min": v.min(), "absmax": np.abs(v).max()}[how])


def summarise(scenario: str, cases: list[CaseResult]) -> ScenarioSummary:
    """Aggregate seeds (worst case for maxima and shares, mean for means/RMS) and score the targets."""

    def metrics(side: str) -> dict[str, float]:
        m = [getattr(c.evaluation, side) for c in cases]
        return {
            "lat_mean_m": _agg([x.lateral.mean_m for x in m], "mean"),
            "lat_rms_m": _agg([x.lateral.rms_m for x in m], "mean"),
            "lat_p95_m": _agg([x.lateral.p95_m for x in m], "mean"),
            "lat_max_m": _agg([x.lateral.max_m for x in m], "max"),
            "coverage": _agg([x.coverage for x in m], "min"),
            "max_step_excess_m": _agg([x.max_step_excess_m for x in m], "max"),
            "within_3sigma": _agg([x.within_3sigma for x in m], "min"),
        }

    rtk, fused = metrics("rtk_only"), metrics("fused")
    fused["tunnel_drift_pct"] = _agg([c.tunnel_drift_pct for c in cases], "max")
    cal = {
        "yaw_offset_err_dps": _agg([c.calibration.yaw_offset_dps for c in cases], "absmax"),
        "mount_err_deg": _agg([c.calibration.mount_pitch_deg for c in cases], "absmax"),
        "scale_err_pct": _agg([c.calibration.wheel_scale_pct for c in cases], "absmax"),
    }
    checks: list[Check] = []

    def check(name: str, value: float, op: str, target: float, note: str = "") -> None:
        ok = math.isfinite(value) and (value <= target if op == "<=" else value >= target)
        checks.append(Check(name, value, f"{op} {target:g}", ok, note))

    if scenario == "open-highway":
        check("lateral RMS [m]", fused["lat_rms_m"], "<=", HIGHWAY_LAT_RMS_M, "paper 0.48, ZED-F9K 0.20")
    if scenario == "urban-canyon":
        check("lateral mean [m]", fused["lat_mean_m"], "<=", URBAN_LAT_MEAN_M, "paper 1.5")
        check("lateral max [m]", fused["lat_max_m"], "<=", URBAN_LAT_MAX_M, "paper 5.2")
        check("RTK-only lateral mean [m] (scenario is hard)", rtk["lat_mean_m"], ">=", URBAN_RTK_MEAN_M)
        check("RTK-only lateral max [m] (scenario is hard)", rtk["lat_max_m"], ">=", URBAN_RTK_MAX_M)
    if scenario == "tunnel-1km":
        check("coverage [%]", 100 * fused["coverage"], ">=", 100.0)
        check("tunnel max error [% of length]", fused["tunnel_drift_pct"], "<=", TUNNEL_DRIFT_PCT, "u-blox 1 %")
    check("largest step - driven [m]", fused["max_step_excess_m"], "<=", MAX_STEP_EXCESS_M)
    check("within 3x h_std [%]", 100 * fused["within_3sigma"], ">=", 100 * WITHIN_3SIGMA)
    if math.isfinite(cal["yaw_offset_err_dps"]):
        check("yaw offset error at 5 min [deg/s]", cal["yaw_offset_err_dps"], "<=", YAW_OFFSET_TOL_DPS)
    if math.isfinite(cal["mount_err_deg"]) and scenario != "parking":
        check("mount pitch error at 5 min [deg]", cal["mount_err_deg"], "<=", MOUNT_TOL_DEG, "vertical 3.4.2")
    if math.isfinite(cal["scale_err_pct"]) and scenario != "parking":
        check("wheel scale error at 5 min [%]", cal["scale_err_pct"], "<=", SCALE_TOL_PCT, "beyond the paper")
    return ScenarioSummary(scenario, len(cases), rtk, fused, cal, checks)


def run_suite(
    seeds: list[int],
    scenarios: tuple[str, ...] = SCENARIOS,
    params_overrides: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[ScenarioSummary]:
    Params().with_overrides(params_overrides or {})  # fail early on a bad key
    out = []
    for scenario in scenarios:
        cases = []
        for seed in seeds:
            if progress:
                progress(f"{scenario} seed {seed}")
            cases.append(run_case(scenario, seed, params_overrides))
        out.append(summarise(scenario, cases))
    return out


def all_passed(summaries: list[ScenarioSummary]) -> bool:
    """True when every target of every scenario is met (what the benchmark's exit code says)."""
    return bool(summaries) and all(ch.passed for s in summaries for ch in s.checks)


def format_table(summaries: list[ScenarioSummary]) -> str:
    """One plain-text table: metrics RTK-only beside RTK+DR, then the targets with PASS/FAIL."""

    def f(v: float, scale: float = 1.0, fmt: str = "{:.3f}") -> str:
        return "-" if v is None or not math.isfinite(v) else fmt.format(v * scale)

    head = f"{'scenario':<13} {'side':<8} {'lat mean':>9} {'lat RMS':>8} {'lat p95':>8} {'lat max':>8} {'cover %':>8} {'step-drv':>9} {'3sig %':>7} {'tunnel %':>9}"
    lines = [head, "-" * len(head)]
    for s in summaries:
        for side, m in (("RTK", s.rtk), ("RTK+DR", s.fused)):
            lines.append(
                f"{s.scenario:<13} {side:<8} {f(m['lat_mean_m']):>9} {f(m['lat_rms_m']):>8} {f(m['lat_p95_m']):>8} {f(m['lat_max_m']):>8} "
                f"{f(m['coverage'], 100, '{:.1f}'):>8} {f(m['max_step_excess_m']):>9} {f(m['within_3sigma'], 100, '{:.1f}'):>7} "
                f"{f(m.get('tunnel_drift_pct', math.nan), 1, '{:.2f}'):>9}"
            )
        c = s.calibration
        lines.append(f"{'':<13} {'calib':<8} yaw offset err {f(c['yaw_offset_err_dps'], 1, '{:.4f}')} deg/s, mount err {f(c['mount_err_deg'], 1, '{:.3f}')} deg, scale err {f(c['scale_err_pct'], 1, '{:.3f}')} %  ({s.n_seeds} seeds, worst)")
    lines.append("")
    lines.append(f"{'scenario':<13} {'target':<46} {'value':>9} {'goal':>10}  result")
    lines.append("-" * 90)
    for s in summaries:
        for ch in s.checks:
            lines.append(f"{s.scenario:<13} {ch.name:<46} {f(ch.value):>9} {ch.target:>10}  {'PASS' if ch.passed else 'FAIL'}" + (f"  ({ch.note})" if ch.note else ""))
    n_pass = sum(ch.passed for s in summaries for ch in s.checks)
    n_all = sum(len(s.checks) for s in summaries)
    lines.append(f"\n{n_pass}/{n_all} targets met" + ("" if n_pass == n_all else "  -> FAIL"))
    return "\n".join(lines)
