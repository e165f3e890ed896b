"""Sensor conventions estimated from the data alone: yaw-rate sign and unit, wheel-speed unit and scale, IMU axes
and the sign of gyro z. Each function takes a loaded :class:`rtkdr.io.drive.Drive` (its streams SI) and returns
one :class:`Finding` with the numbers behind it (docs/check.md)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rtkdr.check.fits import Fit, classify_rate, course_windows, rate_vs_course, rate_vs_rate
from rtkdr.check.report import Check, Confidence, Finding, TomlLine, Verdict
from rtkdr.check.signals import Chords, GnssArrays, common_grid, imu_column, on_grid, smooth, vehicle_speed, yaw_sensor
from rtkdr.check.transform import Conventions, axes_text
from rtkdr.core.units import DEG_TO_RAD, STANDARD_GRAVITY_MPS2

MIN_TURN_SPREAD_RAD = 2.0 * DEG_TO_RAD  # windows' yaw changes must spread this much to decide a yaw convention
GRAVITY_MPS2 = STANDARD_GRAVITY_MPS2
UP_BAND_MPS2 = (7.0, 12.5)  # an axis whose median specific force is in this band carries gravity
OTHER_MAX_MPS2 = 4.0  # ... when the other axes' medians stay below this
AXIS_R = 0.5  # |correlation| with the wheel (forward) or centripetal (left) acceleration that names an axis
SPEED_OK = 0.15  # wheel / GNSS speed within this of 1: the unit is right (tyre scale is the estimator's to learn)
SPEED_MATCH = 0.08
SPEED_CANDIDATES: tuple[tuple[float, str], ...] = (
    (1.0, "consistent (m/s)"),
    (3.6, "km/h in the _mps columns"),
    (1.0 / 0.44704, "mph in the _mps columns"),
    (1.0 / 3.6, "m/s divided by 3.6 twice (m/s read as km/h?)"),
    (1.609344, "km/h read as mph"),
    (1.0 / 1.609344, "mph read as km/h"),
)
TICK_CANDIDATES: tuple[tuple[float, str], ...] = (
    (1.0, "consistent"), (2.0, "ticks_per_rev half the true count"), (0.5, "ticks_per_rev twice the true count"),
    (4.0, "ticks_per_rev a quarter of the true count"), (0.25, "ticks_per_rev four times the true count"),
)


def _fit_numbers(fit: Fit) -> dict[str, float]:
    return {"slope": fit.slope, "r": fit.r, "agree": fit.n, "turning": fit.n_all, "rival": fit.n_rival, "offset_dps": math.degrees(fit.offset) if math.isfinite(fit.offset) else math.nan,
            "turn_spread_deg": math.degrees(fit.spread_x)}


def _fit_evidence(fit: Fit, what: str) -> str:
    if fit.n == 0:
        turn = "turning window (3 deg or more)" if "course" in what else "sample turning 0.3 deg/s or more"
        return f"no {turn} agrees with any slope ({fit.n_all} such)" if fit.n_all else f"no {turn}: too little turning to compare with the {what}"
    unit = "windows" if "course" in what else "samples"
    return (f"slope {fit.slope:+.3f} against the {what} (r {fit.r:+.2f}; {fit.n} of {fit.n_all} turning {unit} agree; "
            f"their spread {math.degrees(fit.spread_x):.1f} deg{'' if 'course' in what else '/s'}; best other slope {fit.n_rival})")


def _rate_finding(check: Check, signal: str, fit: Fit, what: str, key: tuple[str, str], current: float) -> Finding:
    """A rate sensor's finding from its fit (the yaw-rate sensor, or gyro z)."""
    cand, text, conf = classify_rate(fit, MIN_TURN_SPREAD_RAD if "course" in what else math.radians(0.3))
    numbers = _fit_numbers(fit)
    evidence = _fit_evidence(fit, what)
    if conf == Confidence.UNDECIDED:
        return Finding(check=check, signal=signal, verdict=Verdict.UNKNOWN, confidence=conf, summary=f"not decided: {text}",
                       evidence=evidence, numbers=numbers)
    if cand is None:
        if 0.5 <= fit.slope <= 2.0 or conf != Confidence.HIGH:
            # the right sign and unit, the scale blurred (a 1 Hz receiver's course lags in gentle curves): no mistake
            # to name; a weak slope of no known mistake is no evidence either way
            verdict = Verdict.OK if 0.5 <= fit.slope <= 2.0 else Verdict.UNKNOWN
            return Finding(check=check, signal=signal, verdict=verdict, confidence=Confidence.LOW,
                           summary="sign and unit consistent (the scale is blurred)" if verdict == Verdict.OK else f"not decided: {text}",
                           evidence=evidence, numbers=numbers)
        return Finding(check=check, signal=signal, verdict=Verdict.SUSPECT, confidence=conf, summary=text, evidence=evidence, numbers=numbers)
    if cand == 1.0:
        return Finding(check=check, signal=signal, verdict=Verdict.OK, confidence=conf, summary=text, evidence=evidence, numbers=numbers)
    scale = 1.0 / cand
    field = "yaw_rate_scale" if key[1] == "yaw_rate_scale" else "gyro_z_scale"
    corr = Conventions(**{field: scale})
    line = TomlLine(section=key[0], key=key[1], value=round(current * scale, 6), why=f"{signal} {text}")
    verdict = Verdict.FIXABLE if conf == Confidence.HIGH else Verdict.SUSPECT
    return Finding(check=check, signal=signal, verdict=verdict, confidence=conf, summary=text, evidence=evidence, numbers=numbers,
                   toml=(line,), correction=corr)


def yaw_rate_check(drive, ch: Chords) -> Finding:
    """The yaw-rate source (the ESC sensor, else gyro z) against the GNSS course change: sign and unit."""
    t, rate, source = yaw_sensor(drive)
    conv = Conventions.from_config(drive.config)
    if source == "none":
        return Finding(check=Check.YAW_RATE, signal="none", verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="no yaw-rate sensor and no gyro z", evidence="nothing to check")
    fit = rate_vs_course(course_windows(ch), t, rate)
    if source == "yaw_rate":
        return _rate_finding(Check.YAW_RATE, "yaw_rate.csv yaw_rate_dps", fit, "GNSS course change", ("vehicle", "yaw_rate_scale"), conv.yaw_rate_scale)
    return _rate_finding(Check.YAW_RATE, "imu.csv gyro_z_dps (the yaw source)", fit, "GNSS course change", ("imu", "gyro_z_scale"), conv.gyro_z_scale)


def wheel_speed_check(drive, g: GnssArrays | None) -> Finding:
    """The vehicle speed from the wheels against the GNSS chord speed: unit (m/s, km/h, mph) or tick count."""
    from rtkdr.eval.plausibility import speed_factor

    t, v, form = vehicle_speed(drive)
    signal = {"four": "wheels.csv rl_mps/rr_mps", "speed": "wheels.csv speed_mps", "ticks": "wheels.csv rl/rr_ticks"}.get(form, "none")
    if form == "none":
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="no wheel stream", evidence="nothing to check")
    if form == "ticks" and len(t) == 0:
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="tick counters without [vehicle] ticks_per_rev and wheel_circumference_m", evidence="no speed to compare")
    if g is None:
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="not decided: fewer than two GNSS fixes", evidence="no GNSS speed to compare with")
    sc = speed_factor(g.t_s, g.east_m, g.north_m, t, v)
    numbers = {"factor": sc.factor, "steady": sc.steady, "chords": sc.n_chords}
    evidence = (f"wheel / GNSS distance {sc.factor:.3f} (median of {sc.n_chords} moving chords, {100 * sc.steady:.0f} % within 15 % of it)"
                if math.isfinite(sc.factor) else f"only {sc.n_chords} moving GNSS chords overlap the wheels")
    if not math.isfinite(sc.factor) or sc.n_chords < 10 or sc.steady < 0.3:
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="not decided", evidence=evidence, numbers=numbers)
    conf = Confidence.HIGH if sc.n_chords >= 30 and sc.steady >= 0.6 else Confidence.LOW
    if abs(sc.factor - 1.0) <= SPEED_OK:
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.OK, confidence=conf,
                       summary="consistent" + (f" (the tyres read {100 * (sc.factor - 1):+.1f} %: learned by the run)" if abs(sc.factor - 1) > 0.02 else ""),
                       evidence=evidence, numbers=numbers)
    candidates = TICK_CANDIDATES if form == "ticks" else SPEED_CANDIDATES
    match = next(((f, text) for f, text in candidates[1:] if abs(sc.factor / f - 1.0) <= SPEED_MATCH), None)
    if match is None:
        return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=Verdict.SUSPECT, confidence=conf,
                       summary=f"{sc.factor:.2f} x the GNSS speed, none of the known units or tick counts", evidence=evidence, numbers=numbers)
    f, text = match
    vehicle = drive.config.get("vehicle", {})
    if form == "ticks":
        tpr = float(vehicle.get("ticks_per_rev", 0.0))
        line = TomlLine(section="vehicle", key="ticks_per_rev", value=round(tpr * f, 3), why=f"wheel ticks read {sc.factor:.2f} x the GNSS speed")
        corr = Conventions(ticks_per_rev_scale=f)
    else:
        current = float(vehicle.get("wheel_speed_scale", 1.0))
        line = TomlLine(section="vehicle", key="wheel_speed_scale", value=round(current / f, 6), why=f"wheel speeds {text}")
        corr = Conventions(wheel_speed_scale=1.0 / f)
    verdict = Verdict.FIXABLE if conf == Confidence.HIGH else Verdict.SUSPECT
    return Finding(check=Check.WHEEL_SPEED, signal=signal, verdict=verdict, confidence=conf, summary=text, evidence=evidence,
                   numbers=numbers, toml=(line,), correction=corr)


def _accel_refs(drive) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grid_s, forward acceleration from the wheels, centripetal v * yaw rate) on a 10 Hz grid [m/s^2], 1 s averages."""
    t, v, _ = vehicle_speed(drive)
    ok = np.isfinite(v)
    t, v = t[ok], np.abs(v[ok])
    ty, yr, _ = yaw_sensor(drive)
    grid = common_grid(t, *( [ty] if len(ty) else []))
    if len(grid) < 50:
        return np.empty(0), np.empty(0), np.empty(0)
    vg = smooth(on_grid(t, v, grid), 10)
    fwd = smooth(np.gradient(vg, grid), 10)
    lat = vg * smooth(on_grid(ty, yr, grid), 10) if len(ty) else np.full(len(grid), np.nan)
    return grid, fwd, lat


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 50 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
        return math.nan
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def imu_axes_check(drive) -> Finding:
    """Which accelerometer axis carries gravity (up), which follows the wheels' acceleration (forward) and which
    the centripetal one (left): the mapping of the file's axes onto the vehicle's."""
    names = ("x", "y", "z")
    acc = {a: imu_column(drive, f"acc_{a}_mps2") for a in names}
    present = [a for a in names if len(acc[a][0]) >= 50]
    signal = "imu.csv " + "/".join(f"acc_{a}_mps2" for a in present)
    if not present:
        return Finding(check=Check.IMU_AXES, signal="imu.csv", verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                       summary="no accelerometer" if not drive.imu else "too few accelerometer samples", evidence="nothing to check")
    med = {a: float(np.median(acc[a][1])) for a in present}
    numbers: dict[str, float] = {f"median_acc_{a}_mps2": med[a] for a in present}
    evidence = "medians " + ", ".join(f"acc_{a} {med[a]:+.2f}" for a in present) + " m/s^2"
    up = [a for a in present if UP_BAND_MPS2[0] <= abs(med[a]) <= UP_BAND_MPS2[1]]
    if len(up) != 1 or any(abs(med[a]) >= OTHER_MAX_MPS2 for a in present if a != up[0]):
        if "z" not in present and len(up) == 0 and all(abs(med[a]) < OTHER_MAX_MPS2 for a in present):
            return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.UNKNOWN, confidence=Confidence.UNDECIDED,
                           summary="no vertical axis in the file", evidence=evidence, numbers=numbers)
        g_units = [a for a in present if 0.8 <= abs(med[a]) <= 1.2]
        hint = f" (acc_{g_units[0]} reads {med[g_units[0]]:+.2f}: in g, not m/s^2?)" if len(g_units) == 1 else ""
        return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.SUSPECT, confidence=Confidence.LOW,
                       summary="no single axis reads gravity" + hint, evidence=evidence, numbers=numbers)
    u = up[0]
    su = 1.0 if med[u] > 0 else -1.0
    grid, fwd_ref, lat_ref = _accel_refs(drive)
    rs: dict[str, float] = {}
    for a in present:
        if a != u and len(grid):
            rs[a] = _corr(smooth(on_grid(acc[a][0], acc[a][1], grid), 10), fwd_ref)
            numbers[f"r_acc_{a}_forward"] = rs[a]
    cands = [a for a in rs if math.isfinite(rs[a])]
    f = max(cands, key=lambda a: abs(rs[a])) if cands else None
    fwd_std = float(np.nanstd(fwd_ref)) if len(grid) else 0.0
    numbers["wheel_accel_std_mps2"] = fwd_std
    forward_known = f is not None and abs(rs[f]) >= AXIS_R and fwd_std >= 0.15
    if forward_known:
        evidence += f"; acc_{f} follows the wheels' acceleration (r {rs[f]:+.2f})"
    if not forward_known:
        if u == "z" and su > 0:
            return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.OK, confidence=Confidence.LOW,
                           summary="acc_z is up (forward axis not observable: too little acceleration)", evidence=evidence, numbers=numbers)
        return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.SUSPECT, confidence=Confidence.LOW,
                       summary=f"acc_{u} reads {med[u]:+.2f} m/s^2 (up should be +acc_z); the forward axis is not observable",
                       evidence=evidence, numbers=numbers)
    sf = 1.0 if rs[f] > 0 else -1.0
    e = {a: np.eye(3)[i] for i, a in enumerate(names)}
    x_vec, z_vec = sf * e[f], su * e[u]
    rest = next(a for a in names if a not in (f, u))
    y_vec = np.cross(z_vec, x_vec)  # right-handed, unless the lateral axis says otherwise
    if rest in present and len(grid):
        r_lat = _corr(smooth(on_grid(acc[rest][0], acc[rest][1], grid), 10), lat_ref)
        numbers[f"r_acc_{rest}_left"] = r_lat
        if math.isfinite(r_lat) and abs(r_lat) >= AXIS_R and np.nanstd(lat_ref) >= 0.3:
            y_vec = (1.0 if r_lat > 0 else -1.0) * e[rest]
            evidence += f"; acc_{rest} follows the centripetal acceleration (r {r_lat:+.2f})"
    mapping = axes_text(np.vstack([x_vec, y_vec, z_vec]))
    if mapping == "x,y,z":
        return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.OK, confidence=Confidence.HIGH,
                       summary="consistent (x forward, z up)", evidence=evidence, numbers=numbers)
    current = Conventions.from_config(drive.config)
    total = current.then(Conventions(imu_axes=mapping))
    line = TomlLine(section="imu", key="axes", value=total.imu_axes, why=f"vehicle x, y, z = file {mapping}")
    return Finding(check=Check.IMU_AXES, signal=signal, verdict=Verdict.FIXABLE, confidence=Confidence.HIGH,
                   summary=f"axes are not the vehicle's: vehicle x, y, z = file {mapping}", evidence=evidence, numbers=numbers,
                   toml=(line,), correction=Conventions(imu_axes=mapping))


def gyro_z_check(drive, ch: Chords, yaw: Finding) -> Finding | None:
    """gyro z against the yaw-rate sensor (when that one is decided) or the GNSS course. None: no gyro z, or
    gyro z is the yaw source (then :func:`yaw_rate_check` covers it)."""
    t, gz = imu_column(drive, "gyro_z_rps")
    if len(t) < 50 or not drive.yaw_rate:
        return None
    conv = Conventions.from_config(drive.config)
    if yaw.verdict == Verdict.OK or yaw.applies:
        ty, yr, _ = yaw_sensor(drive)
        if yaw.applies:
            yr = yr * yaw.correction.yaw_rate_scale
        fit = rate_vs_rate(ty, yr, t, gz)
        what = "yaw-rate sensor"
    else:
        fit = rate_vs_course(course_windows(ch), t, gz)
        what = "GNSS course change"
        if classify_rate(fit, MIN_TURN_SPREAD_RAD)[2] == Confidence.UNDECIDED:
            # the GNSS cannot tell (a straight road): against the yaw-rate sensor as it is, which of the two is
            # wrong stays open, so a disagreement is suspect, never fixed
            ty, yr, _ = yaw_sensor(drive)
            fit = rate_vs_rate(ty, yr, t, gz)
            found = _rate_finding(Check.GYRO_Z, "imu.csv gyro_z_dps", fit, "yaw-rate sensor (itself undecided)", ("imu", "gyro_z_scale"), conv.gyro_z_scale)
            if found.correction is not None:
                return _disagreement(found, fit, ch, conv)
            return found
    return _rate_finding(Check.GYRO_Z, "imu.csv gyro_z_dps", fit, what, ("imu", "gyro_z_scale"), conv.gyro_z_scale)


def _disagreement(found: Finding, fit: Fit, ch: Chords, conv: Conventions) -> Finding:
    """gyro z and the yaw-rate sensor disagree by a known mistake (``found``: gyro z fitted on the sensor) and
    the GNSS course cannot say which one is wrong: either fix is as likely, so both drive.toml lines are named as
    alternatives, neither is added nor applied, and the finding is suspect (`rtkdr run` stops: exit 2)."""
    slope = found.correction.gyro_z_scale  # 1 / the candidate: gyro z = candidate x yaw rate
    _, _, dyaw = course_windows(ch)
    spread_deg = math.degrees(float(np.std(dyaw))) if len(dyaw) >= 2 else 0.0
    sign_only = abs(abs(slope) - 1.0) < 1e-9
    what = "disagree in sign" if sign_only else f"disagree: gyro z {found.summary} against the yaw rate"
    wrong = "flipped" if sign_only else "wrong"
    summary = (f"yaw rate and gyro z {what}; the GNSS course on this drive cannot say which one is {wrong} "
               f"(turn spread {spread_deg:.1f} deg, {math.degrees(MIN_TURN_SPREAD_RAD):g} deg needed)")
    alternatives = (
        TomlLine(section="vehicle", key="yaw_rate_scale", value=round(conv.yaw_rate_scale / slope, 6), why="if the yaw-rate sensor is the wrong one"),
        TomlLine(section="imu", key="gyro_z_scale", value=round(conv.gyro_z_scale * slope, 6), why="if gyro z is the wrong one"),
    )
    return replace(found, signal="yaw_rate.csv yaw_rate_dps vs imu.csv gyro_z_dps", verdict=Verdict.SUSPECT, confidence=Confidence.UNDECIDED,
                   summary=summary, numbers={**found.numbers, "course_turn_spread_deg": spread_deg}, toml=(), correction=None,
                   alternatives=alternatives)
