"""The optional compiled engine (issue 13): the hot core modules compiled with mypyc. Same source, same results.

    make fast                          # = python -m rtkdr.compiled build (needs mypy and a C compiler)
    python -m rtkdr.compiled status    # current | stale | absent
    from rtkdr.compiled import engine_class
    Engine = engine_class()            # the compiled Engine when built and current, else rtkdr.core.Engine

What is compiled: copies of the modules in :data:`COMPILED` (``rtkdr/core/<name>.py``) under
``rtkdr/_compiled/core/``, their imports of each other renamed. Everything that crosses the engine's
boundary stays the pure package's: the records and enums (``core/types.py``), the configuration
(``core/config.py``, ``core/sections.py``, ``core/ranges.py``) and the
smoother (``core/smoother.py``), so a compiled run returns the very same StepOutput, Params and Calibration types.

mypyc compiles the typed Python as it is (``mypy src/rtkdr/core`` must pass): no second implementation
to keep in step, and the float arithmetic is the same IEEE double arithmetic in the same order, so the
tracks are bit-identical (``tests/test_compiled.py``). Measured (benchmarks/throughput.py, the 26-minute
50 Hz drive): 5.6 x the pure engine's samples/s (60k -> 341k).

Writing core code that compiles to C, not to calls back into Python (each rule measured with callgrind on
the core's instruction count, issue 13; together -48 %):

- a list element is updated as ``x[i] = x[i] + y``: ``x[i] += y`` goes through the generic number protocol;
- ``fmath.isfinite``, not ``math.isfinite`` (mypyc calls the latter through the math module); ``math.isnan``,
  ``isinf``, ``sqrt``, ``sin``, ``cos``, ``floor`` are C primitives, ``hypot``/``atan2``/``radians`` are not;
- no ``sum()`` over a generator of floats in a hot loop (an explicit loop from 0.0: the same additions);
- a NamedTuple sample is unpacked once (``t_s, r = s``): a field read by name is a Python attribute lookup;
  one is built with ``tuple.__new__`` (its keyword constructor is a Python function);
- a Params field read at every sample is copied to an attribute at construction (the config dataclasses are
  pure Python; monitor.Limits mirrors the MonitorConfig fields the checks read);
- an interface the engine calls is a base class, not a ``Protocol``; no ``*args`` calls.

A build writes a stamp: the sha256 of the compiled sources. Once any of them changes the build is stale
and not used (the pure engine runs, and ``rtkdr run`` says so) until ``make fast`` again.
``RTKDR_PURE=1`` in the environment forces the pure engine.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Final

from rtkdr.core.engine import Engine

# the hot path: every module the engine steps through on a speed sample, and what they import from each other
COMPILED = ("angles", "calibration", "calibrator", "dr", "ekf", "ekf_fusion", "engine", "epochs", "fmath", "fusion", "fusion_api", "gnss_chords", "gnss_error",
            "inputs", "monitor", "odometry", "paper_blend", "slope", "validation")
PURE_ENV = "RTKDR_PURE"
PACKAGE = "rtkdr._compiled"
CURRENT, STALE, ABSENT = "current", "stale", "absent"

_PKG_DIR = Path(__file__).resolve().parent  # .../rtkdr
_CORE_DIR = _PKG_DIR / "core"
_OUT_DIR = _PKG_DIR / "_compiled"
_STAMP = "STAMP"
_IMPORT = re.compile(r"\b(from|import) rtkdr\.core\.(" + "|".join(COMPILED) + r")\b")
_IMPORT_PKG = re.compile(r"^(\s*)from rtkdr\.core import (" + "|".join(COMPILED) + r")\b", re.MULTILINE)


def renamed_source(text: str) -> str:
    """A core module's source with its imports of the other compiled modules pointed at their compiled copies
    (``rtkdr.core.ekf`` -> ``rtkdr._compiled.core.ekf``); imports of the pure modules are left as they are."""
    text = _IMPORT.sub(lambda m: f"{m.group(1)} {PACKAGE}.core.{m.group(2)}", text)
    return _IMPORT_PKG.sub(lambda m: f"{m.group(1)}from {PACKAGE}.core import {m.group(2)}", text)


def source_stamp(core_dir: Path = _CORE_DIR) -> str:
    """sha256 over the compiled modules' sources (name and text, in :data:`COMPILED` order)."""
    h = hashlib.sha256()
    for name in COMPILED:
        h.update(name.encode())
        h.update((core_dir / f"{name}.py").read_bytes())
    return h.hexdigest()


def status(core_dir: Path = _CORE_DIR, out_dir: Path = _OUT_DIR) -> str:
    """``current`` (built from today's sources), ``stale`` (a source changed since) or ``absent``."""
    stamp = out_dir / _STAMP
    if not stamp.is_file():
        return ABSENT
    return CURRENT if stamp.read_text().strip() == source_stamp(core_dir) else STALE


STALE_NOTE: Final = "compiled engine is stale (a core source changed since `make fast`): the pure-Python engine ran"


def select_engine() -> tuple[type[Engine], str | None]:
    """(the Engine class to run, a note for the run summary or None), from one look at the build: the compiled
    Engine when it is built and current (and ``RTKDR_PURE`` is not set), else the pure one; the note says when a
    build exists but is stale."""
    if os.environ.get(PURE_ENV):
        return Engine, None
    s = status()
    if s != CURRENT:
        return Engine, STALE_NOTE if s == STALE else None
    try:
        return importlib.import_module(f"{PACKAGE}.core.engine").Engine, None
    except ImportError:  # built for another Python: the pure engine, as if absent
        return Engine, None


def engine_class() -> type[Engine]:
    """The Engine class :func:`select_engine` picks."""
    return select_engine()[0]


def new_engine(params, calibration=None, engine_cls: type[Engine] | None = None, **kwargs):
    """The engine the parameters ask for, built on ``engine_cls`` (default :func:`engine_class`'s):
    ``fusion.method = graph`` wraps it in the causal factor graph (:class:`rtkdr.graph.causal.GraphEngine`,
    needs GTSAM: the ``[graph]`` extra); any other method is that Engine (kwargs: its smoother/record options)."""
    cls = engine_cls or engine_class()
    if params.fusion.method == "graph":
        from rtkdr.graph.causal import GraphEngine

        return GraphEngine(params, calibration, engine_cls=cls)
    return cls(params, calibration, **kwargs)


def build(out_dir: Path = _OUT_DIR, core_dir: Path = _CORE_DIR) -> Path:
    """Copy, rename and compile the hot modules with mypyc into ``out_dir`` (an importable ``rtkdr._compiled``);
    returns the stamp file. Raises RuntimeError with mypyc's output when the build fails."""
    root = out_dir.parent.parent  # the sys.path entry holding rtkdr/
    if out_dir.exists():
        shutil.rmtree(out_dir)
    for old in root.glob("*__mypyc.*"):  # mypyc's shared runtime of an earlier build
        old.unlink()
    (out_dir / "core").mkdir(parents=True)
    (out_dir / "__init__.py").write_text('"""Generated by `python -m rtkdr.compiled build`: do not edit."""\n')
    (out_dir / "core" / "__init__.py").write_text('"""Generated: compiled copies of rtkdr.core modules."""\n')
    stamp = source_stamp(core_dir)  # before copying: what the build is made of
    files = []
    for name in COMPILED:
        dst = out_dir / "core" / f"{name}.py"
        dst.write_text(renamed_source((core_dir / f"{name}.py").read_text()))
        files.append(str(dst.relative_to(root)))
    env = dict(os.environ, MYPY_CACHE_DIR=str(out_dir / ".mypy_cache"))
    cmd = [sys.executable, "-m", "mypyc", "--ignore-missing-imports", *files]
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"mypyc failed ({' '.join(cmd)}):\n{proc.stdout[-4000:]}{proc.stderr[-4000:]}")
    for name in COMPILED:  # the copies' .py stay (tracebacks), but the extension modules must be there
        if not list((out_dir / "core").glob(f"{name}.*.so")) and not list((out_dir / "core").glob(f"{name}.*.pyd")):
            raise RuntimeError(f"mypyc built no extension for {name}:\n{proc.stdout[-4000:]}")
    shutil.rmtree(root / "build", ignore_errors=True)
    (out_dir / _STAMP).write_text(stamp + "\n")
    return out_dir / _STAMP


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["status"]:
        print(status())
        return 0
    if args == ["build"]:
        try:
            import mypyc  # noqa: F401
        except ImportError:
            print("mypyc is not installed: pip install mypy (the compiled engine is optional)", file=sys.stderr)
            return 2
        print(f"compiling {len(COMPILED)} core modules with mypyc (a minute or two) ...", flush=True)
        try:
            path = build()
        except RuntimeError as e:
            print(e, file=sys.stderr)
            return 1
        print(f"built {PACKAGE} ({status()}); stamp {path}")
        return 0
    print("usage: python -m rtkdr.compiled build | status", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
