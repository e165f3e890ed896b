"""The optional compiled engine (rtkdr.compiled, issue 13): the build's bookkeeping, and bit-identical tracks."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import rtkdr.compiled as C
from rtkdr.core import Engine
from rtkdr.core.types import STEP_FIELDS
from rtkdr.io.drive import load_drive
from rtkdr.replay import params_for_drive
from rtkdr.replay.run import merged_samples, plane_for

BUNDLED = Path(__file__).resolve().parents[1] / "src" / "rtkdr" / "data" / "comma2k19-rav4-highway"
CORE = Path(C.__file__).resolve().parent / "core"


def test_imports_of_compiled_modules_are_renamed_and_the_rest_left_alone():
    src = (
        "from rtkdr.core.ekf_fusion import EkfFusion\n"
        "from rtkdr.core import ekf\n"
        "    from rtkdr.core.epochs import Epoch\n"  # inside `if TYPE_CHECKING:`
        "from rtkdr.core.types import Reason\n"
        "from rtkdr.core.config import Params\n"
        "from rtkdr.core.smoother import SmootherRecord\n"
        "from rtkdr.core.dr import OdoPose, dr_step\n"
    )
    assert C.renamed_source(src) == (
        "from rtkdr._compiled.core.ekf_fusion import EkfFusion\n"
        "from rtkdr._compiled.core import ekf\n"
        "    from rtkdr._compiled.core.epochs import Epoch\n"
        "from rtkdr.core.types import Reason\n"
        "from rtkdr.core.config import Params\n"
        "from rtkdr.core.smoother import SmootherRecord\n"
        "from rtkdr._compiled.core.dr import OdoPose, dr_step\n"
    )


def test_records_config_and_smoother_are_never_compiled():
    # they cross the engine's boundary: a compiled copy would be a second StepOutput / Params / Calibration type
    assert not {"types", "config", "sections", "ranges", "smoother", "units"} & set(C.COMPILED)
    assert all((CORE / f"{name}.py").is_file() for name in C.COMPILED)


def test_a_build_is_stale_once_a_compiled_source_changes(tmp_path):
    core, out = tmp_path / "core", tmp_path / "_compiled"
    shutil.copytree(CORE, core)
    out.mkdir()
    assert C.status(core, out) == C.ABSENT
    (out / "STAMP").write_text(C.source_stamp(core) + "\n")
    assert C.status(core, out) == C.CURRENT
    (core / "ekf.py").write_text((core / "ekf.py").read_text() + "\n# an edit\n")
    assert C.status(core, out) == C.STALE
    (core / "ekf.py").write_text((CORE / "ekf.py").read_text())
    (core / "types.py").write_text("# not compiled: no effect on the stamp\n")
    assert C.status(core, out) == C.CURRENT


def test_a_stale_build_is_not_used_and_the_run_says_so(monkeypatch):
    monkeypatch.delenv(C.PURE_ENV, raising=False)
    monkeypatch.setattr(C, "status", lambda *a: C.STALE)
    cls, note = C.select_engine()
    assert cls is Engine and "stale" in note
    monkeypatch.setattr(C, "status", lambda *a: C.ABSENT)
    assert C.select_engine() == (Engine, None)
    monkeypatch.setenv(C.PURE_ENV, "1")
    monkeypatch.setattr(C, "status", lambda *a: C.CURRENT)
    assert C.select_engine() == (Engine, None)


def _steps(engine_cls, drive, params):
    engine = engine_cls(params)
    return [out for out in map(engine.add, merged_samples(drive, plane_for(drive, params), [])) if out is not None], engine


def _drives(tmp_path):
    from rtkdr.bench.robustness import select_cells
    from rtkdr.sim import simulate, write_drive

    yield "bundled", load_drive(BUNDLED)
    # a 5 Hz CAN car without IMU through a tunnel with 1 Hz DGPS: bridging, re-anchoring, the fallback validation
    cell = select_cells(["tunnel-1km/dgps-1hz/can-5hz-noimu"])[0]
    sim = simulate(cell.scenario, seed=1, gnss_profile=cell.gnss_profile, vehicle_profile=cell.vehicle_profile)
    yield "tunnel-1km/dgps", load_drive(write_drive(sim, tmp_path / "tunnel"))


@pytest.mark.skipif(C.status() != C.CURRENT, reason="compiled engine not built (make fast)")
def test_the_compiled_engine_gives_bit_identical_outputs(tmp_path, monkeypatch):
    monkeypatch.delenv(C.PURE_ENV, raising=False)
    fast = C.engine_class()
    assert fast is not Engine and fast.__module__ == "rtkdr._compiled.core.engine"
    for name, drive in _drives(tmp_path):
        params = params_for_drive(drive)
        (pure, e_pure), (comp, e_comp) = _steps(Engine, drive, params), _steps(fast, drive, params)
        assert len(pure) == len(comp) > 1000, name
        for field in STEP_FIELDS:
            a = [getattr(s, field) for s in pure]
            b = [getattr(s, field) for s in comp]
            if isinstance(a[0], float):
                assert np.array_equal(np.array(a), np.array(b), equal_nan=True), (name, field)
            else:
                assert a == b, (name, field)
        assert e_pure.calibration() == e_comp.calibration(), name
        assert dict(e_pure.rejections) == dict(e_comp.rejections), name
