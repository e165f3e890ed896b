"""Drives with a convention broken, for the `rtkdr check` tests: a copy of a drive folder with one column
scaled, axes swapped or stamps rescaled, and optionally cut to its first seconds (fast tests)."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

TABLES = ("gnss.csv", "wheels.csv", "yaw_rate.csv", "imu.csv", "reference.csv")


def _read(path: Path) -> tuple[list[str], list[str], list[list[str]]]:
    comments, rows, header = [], [], []
    with open(path, newline="", encoding="utf-8") as f:
        for line in f:
            if line.startswith("#"):
                comments.append(line.rstrip("\n"))
            elif not header:
                header = next(csv.reader([line]))
            elif line.strip():
                rows.append(next(csv.reader([line])))
    return comments, header, rows


def _write(path: Path, comments: list[str], header: list[str], rows: list[list[str]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        for c in comments:
            f.write(c + "\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def _num(v: str, k: float) -> str:
    return v if v == "" else f"{float(v) * k:.6f}"


def broken_copy(src: Path, dst: Path, *, cut_s: float | None = None, yaw_scale: float = 1.0, wheel_scale: float = 1.0,
                imu_columns: dict[str, tuple[str, float]] | None = None, stamp_scale: dict[str, float] | None = None) -> Path:
    """Copy drive ``src`` to ``dst``: yaw_rate_dps x yaw_scale, every *_mps wheel column x wheel_scale,
    imu_columns {new column: (old column, sign)} (the IMU as a differently mounted unit would log it),
    stamp_scale {table: factor} on its t_s (1000: milliseconds); cut_s keeps the first cut_s seconds."""
    dst.mkdir(parents=True, exist_ok=True)
    for p in src.iterdir():
        if p.is_file() and p.name not in TABLES:
            shutil.copy(p, dst / p.name)
    t_first = None
    for name in TABLES:
        if (src / name).exists():
            _, _, rows = _read(src / name)
            if rows and name != "reference.csv":
                t = float(rows[0][0])
                t_first = t if t_first is None else min(t_first, t)
    for name in TABLES:
        if not (src / name).exists():
            continue
        comments, header, rows = _read(src / name)
        if cut_s is not None:
            rows = [r for r in rows if float(r[0]) <= t_first + cut_s]
        if name == "yaw_rate.csv" and yaw_scale != 1.0:
            i = header.index("yaw_rate_dps")
            for r in rows:
                r[i] = _num(r[i], yaw_scale)
        if name == "wheels.csv" and wheel_scale != 1.0:
            for i, h in enumerate(header):
                if h.endswith("_mps"):
                    for r in rows:
                        r[i] = _num(r[i], wheel_scale)
        if name == "imu.csv" and imu_columns:
            idx = {h: i for i, h in enumerate(header)}
            new_header = ["t_s", *imu_columns]
            rows = [[r[0], *(_num(r[idx[old]], sign) if old in idx else "" for old, sign in imu_columns.values())] for r in rows]
            header = new_header
        if stamp_scale and name.removesuffix(".csv") in stamp_scale:
            k = stamp_scale[name.removesuffix(".csv")]
            for r in rows:
                r[0] = f"{float(r[0]) * k:.3f}"
        _write(dst / name, comments, header, rows)
    if (dst / "segments.csv").exists() and cut_s is not None:
        comments, header, rows = _read(dst / "segments.csv")
        rows = [r for r in rows if float(r[0]) <= t_first + cut_s]
        _write(dst / "segments.csv", comments, header, rows)
    return dst


def simulate(scenario: str, out: Path, seed: int = 0, *args: str) -> Path:
    subprocess.run([sys.executable, "-m", "rtkdr.cli.main", "simulate", scenario, "-o", str(out), "--seed", str(seed), *args],
                   check=True, capture_output=True)
    return out
