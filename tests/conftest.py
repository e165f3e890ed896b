import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

# every random thing has a seed: hypothesis searches the same examples on every run (a property failure is then
# reproducible, not a coin toss in CI); HYPOTHESIS_PROFILE=explore searches afresh
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

sys.path.insert(0, str(Path(__file__).parent))  # for the synth helper

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def comma_drive_path() -> Path:
    return DATA / "comma2k19-rav4-highway"


@pytest.fixture(scope="session")
def comma_drive(comma_drive_path):
    from rtkdr.io.drive import load_drive

    return load_drive(comma_drive_path)
