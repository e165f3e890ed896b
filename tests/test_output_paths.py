"""Issue 14: an output path that is a directory is one clear line (before any work); a missing parent folder is created."""

from __future__ import annotations

import dataclasses

import pytest
from typer.testing import CliRunner

from rtkdr.cli.main import app
from rtkdr.io.outputs import OutputPathError, output_file, output_folder
from rtkdr.io.track import write_track_csv


@pytest.fixture(scope="module")
def track_csv(tmp_path_factory, comma_drive):
    from rtkdr.replay import run_drive

    path = tmp_path_factory.mktemp("t") / "track.csv"
    write_track_csv(run_drive(comma_drive).track, path)
    return path


def test_output_file_and_folder(tmp_path):
    with pytest.raises(OutputPathError, match="is a directory; the track CSV needs a file name"):
        output_file(tmp_path, "track CSV")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        output_file(tmp_path / "f" / "x.csv", "track CSV")
    with pytest.raises(OutputPathError, match="is a file; the demo folder must be a folder"):
        output_folder(tmp_path / "f", "demo folder")
    assert output_file(tmp_path / "a" / "b" / "x.csv").parent.is_dir()


@pytest.mark.parametrize(
    "args",
    [
        ["report", "{drive}", "-o", "{dir}"],
        ["report", "{drive}", "{track}", "-o", "{dir}"],
        ["view", "{track}", "--drive", "{drive}", "-o", "{dir}"],
        ["info", "{drive}", "--json", "{dir}"],
        ["export", "{track}", "-o", "{dir}/x.gpx/"],
        ["run", "{drive}", "-o", "{dir}", "--save-calib", "{dir}/car.json"],
        ["run", "{drive}", "-o", "{dir}/t.csv", "--save-calib", "{dir}"],
        ["sweep", "{drive}", "--grid", "validation.max_error_m=[0.3,0.5]", "--out", "{dir}/x.gpx/f"],
    ],
    ids=lambda a: " ".join(a[:1] + [x for x in a if x.startswith("-")]),
)
def test_a_directory_as_output_is_one_clear_line(args, comma_drive_path, track_csv, tmp_path):
    (tmp_path / "x.gpx").mkdir()
    (tmp_path / "x.gpx" / "f").write_text("a file where the sweep wants its folder")
    argv = [a.format(drive=comma_drive_path, track=track_csv, dir=tmp_path) for a in args]
    r = CliRunner().invoke(app, argv)
    assert r.exit_code == 2, r.output
    assert ("is a directory" in r.output or "is a file; the sweep output folder must be a folder" in r.output) and "Traceback" not in r.output


@pytest.mark.parametrize(
    "args, written",
    [
        (["report", "{drive}", "{track}", "-o", "{dir}/new/r.html"], "new/r.html"),
        (["view", "{track}", "--drive", "{drive}", "-o", "{dir}/v/w/view.html"], "v/w/view.html"),
        (["info", "{drive}", "--json", "{dir}/i/inv.json"], "i/inv.json"),
    ],
)
def test_missing_parent_folders_are_created(args, written, comma_drive_path, track_csv, tmp_path):
    argv = [a.format(drive=comma_drive_path, track=track_csv, dir=tmp_path) for a in args]
    r = CliRunner().invoke(app, argv)
    assert r.exit_code == 0, r.output
    assert (tmp_path / written).stat().st_size > 100


def test_view_of_a_track_from_another_time_warns(comma_drive, comma_drive_path, track_csv, tmp_path):
    from rtkdr.io.track import read_track_csv

    t = read_track_csv(track_csv)
    other = tmp_path / "other.csv"
    write_track_csv(dataclasses.replace(t, t_s=t.t_s + 3 * 86400.0), other)
    r = CliRunner().invoke(app, ["view", str(other), "--drive", str(comma_drive_path), "-o", str(tmp_path / "v.html")])
    assert r.exit_code == 0, r.output
    assert "do not overlap in time" in r.output.replace("\n", " ")
