"""Every fault on the comma2k19 drive and on a short simulated drive: the measured table of docs/faults.md.

    .venv/bin/python benchmarks/faults.py

Damage = max distance of the faulty track from the same drive's clean track (window + recovery);
error = max horizontal error against the reference (window + 10 s; the clean run's in brackets);
recovery = from the window's end to the first epoch within 0.3 m of the clean run with the flag gone.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from rtkdr.data import COMMA2K19_DRIVE
from rtkdr.eval.faults_eval import measure
from rtkdr.faults import Fault
from rtkdr.io.drive import load_drive
from rtkdr.replay import params_for_drive, run_drive
from rtkdr.sim import simulate, write_drive

COMMA_OVERRIDES = {"gnss.latency_s": -0.17}  # the drive's own GNSS-vs-CAN clock offset, compensated (docs/faults.md)
CASES = [
    ("gnss-off", {}, "gnss-stale", None),
    ("gnss-jump", {"jump_m": 15.0}, "gnss-rejected", None),
    ("gnss-frozen", {}, "gnss-frozen", None),
    ("yaw-spike", {}, "yaw-spike", None),
    ("yaw-stuck", {"value_dps": 3.0}, "yaw-stuck", None),
    ("wheel-dropout", {}, "wheel-dropout", None),
    ("wheel-glitch", {}, "wheel-glitch", None),
    ("imu-saturation", {}, "imu-saturated", None),
    ("nan", {"stream": "wheels"}, "nan-input", None),
    ("nan", {"stream": "yaw_rate"}, "nan-input", None),
    ("nan", {"stream": "gnss"}, "nan-input", None),
    ("nan", {"stream": "imu"}, "nan-input", None),
    ("duplicates", {}, "duplicate", None),
    ("out-of-order", {}, "out-of-order", None),
    ("time-jump", {}, "time-jump", None),
    ("time-jump", {"stream": "yaw_rate"}, "time-jump", None),
    ("stream-stops", {"stream": "wheels"}, "wheels-stale", "end"),
    ("stream-stops", {"stream": "yaw_rate"}, "yaw-stale", "end"),
    ("stream-stops", {"stream": "imu"}, "imu-stale", "end"),
    ("stream-stops", {"stream": "gnss"}, "gnss-stale", "end"),
    ("clock-offset", {"offset_s": 0.3}, "clock-offset", "long"),
]


def _fmt(x: float, unit: str = "") -> str:
    return "never" if x == math.inf else "-" if not math.isfinite(x) else f"{x:.2f}{unit}"


def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    sim = load_drive(write_drive(simulate("parking", seed=0, overrides={"route.parked_s": 5.0}), tmp / "parking"))
    comma = load_drive(COMMA2K19_DRIVE)
    drives = [("comma", comma, COMMA_OVERRIDES, (25.0, 35.0)), ("sim", sim, None, (40.0, 50.0))]
    cleans = {name: run_drive(d, params_for_drive(d, overrides=ov)) for name, d, ov, _ in drives}
    print("| fault | drive | flag | flagged | max damage [m] | max error [m] (clean) | recovery [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, params, flag, window in CASES:
        for dname, d, ov, win in drives:
            t0, t1 = win
            if window == "end":
                t1 = t0
            elif window == "long":
                t0, t1 = 10.0, 1e4
            m = measure(d, Fault(name, t0, t1, params), flag, clean=cleans[dname], overrides=ov)
            label = name + (f" {params['stream']}" if "stream" in params else "")
            rec = "-" if window in ("end", "long") else _fmt(m.recovery_s)
            print(f"| {label} | {dname} | {flag} | {m.flagged_share:.0%} | {_fmt(m.max_damage_m)} | "
                  f"{_fmt(m.max_error_m)} ({_fmt(m.clean_max_error_m)}) | {rec} |")


if __name__ == "__main__":
    main()
