"""Issue 14: every README code block works as written.

- python blocks run as a script (in a subprocess, in a temp folder);
- sh blocks: each ``rtkdr ...`` line that is safe and quick on the bundled
  drive is run in order in a temp folder (so ``eval track.csv`` finds the track
  ``run`` wrote; ``> file`` redirections are honoured); the lines that need
  devices, minutes or another tool (``live``, ``sweep``, ``bench``,
  ``simulate``, ``make``) are parsed by the real command line (every option
  and argument is checked, nothing runs);
- ``make`` targets named in the README exist in the Makefile.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from rtkdr.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, re.S)
PARSE_ONLY = {"live", "sweep", "bench", "simulate", "receiver", "studio"}  # devices / minutes / a server: argument parsing only


def _commands(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def test_readme_has_python_and_shell_blocks():
    kinds = [k for k, _ in BLOCKS]
    assert kinds.count("python") >= 1 and kinds.count("sh") >= 2


@pytest.mark.parametrize("code", [c for k, c in BLOCKS if k == "python"])
def test_python_blocks_run_as_written(code, tmp_path):
    script = tmp_path / "example.py"
    script.write_text(code, encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip(), "the example prints nothing"


def _parse_only(args: list[str]) -> None:
    """Parse ``rtkdr ARGS`` with the real click command without running it (raises on an unknown option or bad value)."""
    group = typer.main.get_command(app)
    with group.context_class(group, info_name="rtkdr") as ctx:
        cmd = group.get_command(ctx, args[0])
        assert cmd is not None, f"no command {args[0]!r}"
        with cmd.make_context(args[0], list(args[1:]), parent=ctx) as sub:
            assert sub.params is not None


def test_shell_blocks_work_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env: dict[str, str] = {}
    runner = CliRunner()
    ran, parsed = [], []
    for kind, code in BLOCKS:
        if kind != "sh":
            continue
        for line in _commands(code):
            if line.startswith(". ") or line.startswith("source "):
                continue
            m = re.fullmatch(r"([A-Z_]+)=(\S+)", line)
            if m:
                env[m.group(1)] = str(ROOT / m.group(2))
                continue
            assert "/tmp" not in line, f"README writes outside the working folder: {line}"
            for k, v in env.items():
                line = line.replace(f"${k}", v)
            words = shlex.split(line)
            if words[0] == "make":
                makefile = (ROOT / "Makefile").read_text()
                assert re.search(rf"^{re.escape(words[1])}:", makefile, re.M), line
                continue
            assert words[0] == "rtkdr", line
            redirect = None
            if ">" in words:
                i = words.index(">")
                redirect, words = Path(words[i + 1]), words[:i]
            args = words[1:]
            if args and args[0] in PARSE_ONLY:
                _parse_only(args)
                parsed.append(line)
                continue
            r = runner.invoke(app, args)
            assert r.exit_code == 0, f"{line}\n{r.output}"
            if redirect is not None:
                redirect.write_text(r.output)
            ran.append(line)
    assert len(ran) >= 15 and len(parsed) >= 4
    # what the lines promise
    assert Path("track.gpx").stat().st_size > 1000 and Path("report.html").is_file() and Path("car.json").is_file()
    assert Path("a.toml").read_text() != Path("b.toml").read_text()


def test_the_set_example_has_a_visible_effect(comma_drive, comma_drive_path, tmp_path):
    from rtkdr.io.track import read_track_csv

    assert "--set gnss.lever_arm_x_m=1.5" in README
    r0 = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "a.csv")])
    r1 = CliRunner().invoke(app, ["run", str(comma_drive_path), "-o", str(tmp_path / "b.csv"), "--set", "gnss.lever_arm_x_m=1.5"])
    assert r0.exit_code == r1.exit_code == 0
    import numpy as np

    from rtkdr.eval import evaluation_plane
    from rtkdr.eval.metrics import error_series

    plane = evaluation_plane(comma_drive)
    s0, s1 = (error_series(read_track_csv(tmp_path / f), comma_drive.reference, plane) for f in ("a.csv", "b.csv"))
    # what the README says: the track moves back along the road by about the lever arm (signed along-track error)
    shift = np.nanmedian(s1.longitudinal_m - s0.longitudinal_m)
    assert -1.9 < shift < -1.1
    # ... from the first fused row on: the epochs before the first heading are moved too (they were not, and the
    # filter crept to the lever arm over a minute: 0.0 m at the first row, -0.8 m after 4 s)
    both = np.flatnonzero(np.isfinite(s0.longitudinal_m) & np.isfinite(s1.longitudinal_m))
    first = both[s0.t_s[both] < s0.t_s[both[0]] + 5.0]
    assert np.all(np.abs(s1.longitudinal_m[first] - s0.longitudinal_m[first] + 1.5) < 0.3)
    assert abs(np.nanmedian(s1.lateral_m - s0.lateral_m)) < 0.2


def test_parse_only_catches_a_wrong_option():
    with pytest.raises(Exception, match="No such option: --no-such-option"):
        _parse_only(["live", "--gnss", "serial:///dev/ttyACM0", "--no-such-option"])
