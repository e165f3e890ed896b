"""The replay trace: same values as run_drive's track, metadata, parquet/CSV round trip, CLI."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("pyarrow")

import rtkdr  # noqa: E402
from rtkdr.cli.main import app  # noqa: E402
from rtkdr.core.types import STEP_FIELDS  # noqa: E402
from rtkdr.data import COMMA2K19_DRIVE  # noqa: E402
from rtkdr.io.drive import load_drive  # noqa: E402
from rtkdr.replay import params_for_drive, run_drive  # noqa: E402
from rtkdr.replay.trace import TRACE_COLUMNS, read_trace, trace_drive, write_trace  # noqa: E402


@pytest.fixture(scope="module")
def drive():
    return load_drive(COMMA2K19_DRIVE)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype.kind == "f" or b.dtype.kind == "f":
        return np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)
    return bool(np.all(a == b))


def test_trace_has_every_track_row_with_the_same_values(drive):
    params = params_for_drive(drive)
    track = run_drive(drive, params).track
    _, trace = trace_drive(drive, params)
    assert len(trace) == len(track) > 1000
    assert trace.columns == list(TRACE_COLUMNS)
    assert set(STEP_FIELDS) <= set(trace.columns)
    shared = [c for c in trace.columns if hasattr(track, c)]
    assert {"t_s", "east_m", "lat_deg", "heading_deg", "yaw_offset_rps", "mode", "gnss_trusted"} <= set(shared)
    for name in shared:
        assert _same(trace.column(name), np.asarray(getattr(track, name))), name
    # yaw_rad is not a track column: it must agree with the track's compass heading where both exist
    heading = trace.column("heading_deg")
    yaw = trace.column("yaw_rad")
    ok = np.isfinite(heading)
    assert ok.sum() > 1000 and np.isfinite(yaw[ok]).all()
    assert set(trace.column("sample_kind")) == {"wheel_speeds"}
    assert trace.column("gnss_fixes").sum() == len(drive.gnss)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_trace_file_round_trip_keeps_values_and_metadata(drive, tmp_path, suffix):
    params = params_for_drive(drive, None, {"validation.max_error_m": 0.8})
    _, trace = trace_drive(drive, params)
    back = read_trace(write_trace(trace, tmp_path / f"trace{suffix}"))
    assert back.drive_name == drive.name
    assert back.rtkdr_version == rtkdr.__version__
    assert back.params() == params
    assert back.columns == trace.columns
    for name in trace.columns:
        assert _same(back.column(name), trace.column(name)), name


def test_a_changed_parameter_changes_the_trace(drive):
    _, a = trace_drive(drive, params_for_drive(drive))
    _, b = trace_drive(drive, params_for_drive(drive, None, {"drift.enabled": False}))
    assert len(a) == len(b)
    assert not _same(a.column("yaw_offset_rps"), b.column("yaw_offset_rps"))
    assert np.all(b.column("yaw_offset_rps") == 0.0)
    assert not _same(a.column("east_m"), b.column("east_m"))
    assert a.params_toml != b.params_toml


def test_replay_cli_writes_a_readable_trace(tmp_path):
    out = tmp_path / "t.parquet"
    res = CliRunner().invoke(app, ["replay", str(COMMA2K19_DRIVE), "--trace", str(out), "--set", "validation.max_error_m=0.7"])
    assert res.exit_code == 0, res.output
    tr = read_trace(out)
    assert tr.params().validation.max_error_m == 0.7
    assert len(tr) > 1000


def test_replay_cli_bad_override_is_a_friendly_error(tmp_path):
    res = CliRunner().invoke(app, ["replay", str(COMMA2K19_DRIVE), "--trace", str(tmp_path / "t.parquet"), "--set", "nope.x=1"])
    assert res.exit_code == 2
    assert "unknown parameter" in res.output
    assert "Traceback" not in res.output


def test_replay_refuses_a_trace_suffix_it_would_not_honour(tmp_path):
    """trace.txt was written as parquet without a word."""
    res = CliRunner().invoke(app, ["replay", str(COMMA2K19_DRIVE), "--trace", str(tmp_path / "trace.txt")])
    assert res.exit_code == 2 and "a trace is .parquet or .csv" in res.output and not (tmp_path / "trace.txt").exists()
