"""Real drives bundled with the package (each folder has its README and licence)."""

from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent
COMMA2K19_DRIVE = DATA_DIR / "comma2k19-rav4-highway"
