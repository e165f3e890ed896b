"""Issue 15 point 5: a live record replays row for row even when fixes arrive late.

Live, a fix reaches the estimator after the speed samples that followed its time of validity (a receiver is
20-100 ms late); a replay in time order would feed it before them, and the track would differ by centimetres.
The recorder writes the order the estimator saw the inputs in (arrival.csv) and `rtkdr run` replays in it.
The live loop's two calls are reproduced here exactly: `engine.add_gnss` then `recorder.gnss`, and
`recorder.sample` then `engine.add`.
"""

import numpy as np

from rtkdr.core import Engine
from rtkdr.core.types import GnssPosition, WheelSpeeds
from rtkdr.io.drive import load_drive
from rtkdr.io.projection import Plane, crs_for_drive
from rtkdr.live.record import ARRIVAL_FILE, Recorder
from rtkdr.replay import params_for_drive, run_drive

LATE_BY_SPEED_SAMPLES = 3  # each fix reaches the estimator after this many later wheel samples (~36 ms here)


def _live_session(drive, folder):
    """Feed the drive as a live session would, each fix late; record it. Returns (steps, params)."""
    params = params_for_drive(drive)
    g0 = drive.gnss[0]
    crs = crs_for_drive(params.projection.crs, g0.lat_deg, g0.lon_deg)  # the live loop's plane, from the first fix
    plane = Plane.from_crs(crs)
    east, north = plane.to_grid(np.array([g.lat_deg for g in drive.gnss]), np.array([g.lon_deg for g in drive.gnss]))
    fixes = [(g, GnssPosition(g.t_s, e, n, g.height_m, g.fix, g.h_std_m)) for g, e, n in zip(drive.gnss, east.tolist(), north.tolist())]
    others = sorted([*drive.wheels, *drive.yaw_rate, *drive.imu], key=lambda s: s.t_s)
    engine = Engine(params)
    rec = Recorder(folder, params, crs_srs=crs.srs)
    steps, held, i = [], [], 0
    for s in others:
        while i < len(fixes) and fixes[i][1].t_s <= s.t_s:
            held.append([fixes[i], LATE_BY_SPEED_SAMPLES])
            i += 1
        rec.sample(s)
        out = engine.add(s)
        if out is not None:
            steps.append(out)
        if isinstance(s, WheelSpeeds):
            for h in held:
                h[1] -= 1
            while held and held[0][1] <= 0:
                (g, pos), _ = held.pop(0)
                engine.add_gnss(pos)
                rec.gnss(g)
    rec.close([])
    return steps, params


def _replay_steps(folder, params):
    outs = []
    record = load_drive(folder)
    # as the record's README says: its drive.toml (the live plane) over the session's parameters
    result = run_drive(record, params_for_drive(record, params), on_sample=lambda sample, out: outs.append(out) if out is not None else None)
    return result, outs


def _same(a, b) -> bool:
    """Bit-identical position streams (nan where both have none)."""
    ea, na = np.array([s.east_m for s in a]), np.array([s.north_m for s in a])
    eb, nb = np.array([s.east_m for s in b]), np.array([s.north_m for s in b])
    return len(a) == len(b) and np.array_equal(ea, eb, equal_nan=True) and np.array_equal(na, nb, equal_nan=True)


def test_a_record_with_late_fixes_replays_row_for_row(comma_drive, tmp_path):
    steps, params = _live_session(comma_drive, tmp_path / "rec")
    assert (tmp_path / "rec" / ARRIVAL_FILE).is_file()
    result, replayed = _replay_steps(tmp_path / "rec", params)
    assert any("order the live estimator saw them" in n for n in result.notes)
    assert _same(replayed, steps)
    assert np.array_equal([s.h_std_m for s in replayed], [s.h_std_m for s in steps], equal_nan=True)


def test_time_order_would_differ(comma_drive, tmp_path):
    """Without arrival.csv the same record replays in time order, which is not what the estimator saw."""
    steps, params = _live_session(comma_drive, tmp_path / "rec")
    (tmp_path / "rec" / ARRIVAL_FILE).unlink()
    _, replayed = _replay_steps(tmp_path / "rec", params)
    assert not _same(replayed, steps)
