import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # for the synth helper

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def comma_drive_path() -> Path:
    return DATA / "comma2k19-rav4-highway"


@pytest.fixture(scope="session")
def comma_drive(comma_drive_path):
    from rtkdr.io.drive import load_drive

    return load_drive(comma_drive_path)
