"""The drive's video: which file, and how its time maps to the drive clock (docs/drive_format.md "Video").

A drive folder may hold a browser-playable video: the file named by
drive.toml's top-level ``video`` key, else the first of ``video.mp4``,
``video.webm``, ``video.ogv``, ``video.mov``, ``video.m4v``. ``video_offset_s``
(drive.toml, top level, default 0) is the drive time at the video's first
frame, counted in seconds from the drive's first sample (``Drive.t_range_s[0]``:
the earliest ``t_s`` of the GNSS, wheel, yaw-rate and IMU tables); negative
when the video started before the recording. So::

    t_s = t_range_s[0] + video_offset_s + video_time_s
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from rtkdr.io.drive import Drive
from rtkdr.io.errors import DriveFormatError

VIDEO_NAMES: tuple[str, ...] = ("video.mp4", "video.webm", "video.ogv", "video.mov", "video.m4v")
MEDIA_TYPES: dict[str, str] = {".mp4": "video/mp4", ".m4v": "video/mp4", ".webm": "video/webm", ".ogv": "video/ogg", ".mov": "video/quicktime"}


@dataclass(frozen=True)
class DriveVideo:
    """A drive's video file and the drive-clock time of its first frame (t_s, s)."""

    path: Path
    start_t_s: float
    offset_s: float

    @property
    def media_type(self) -> str:
        return MEDIA_TYPES.get(self.path.suffix.lower(), "application/octet-stream")


def inside_folder(path: Path, folder: Path) -> bool:
    """Whether ``path`` is a file inside ``folder`` once both are resolved (symlinks followed, ``..`` undone)."""
    try:
        return path.resolve(strict=True).is_relative_to(folder.resolve(strict=True)) and path.is_file()
    except (OSError, RuntimeError):  # missing, a symlink loop
        return False


def drive_video(drive: Drive) -> DriveVideo | None:
    """The drive's video, or None; a ``video`` key naming a missing file is an error naming drive.toml.

    The studio serves only files inside the drive folder: a ``video`` naming a file elsewhere (an absolute path,
    ``..``) or a video that is a symlink to a file outside the folder is refused, naming drive.toml or the file.
    """
    folder = Path(drive.folder)
    named = drive.config.get("video")
    if named:
        path = folder / str(named)
        if not path.is_file():
            raise DriveFormatError(folder / "drive.toml", f"top level, key 'video' = {named!r}: no such file in {folder}")
        if not inside_folder(path, folder):
            raise DriveFormatError(folder / "drive.toml", f"top level, key 'video' = {named!r}: {path.resolve()} is outside "
                                   f"the drive folder {folder.resolve()}; the studio serves only files inside it (copy the video there)")
    else:
        path = next((folder / n for n in VIDEO_NAMES if (folder / n).is_file()), None)
        if path is None:
            return None
        if not inside_folder(path, folder):
            raise DriveFormatError(path, f"a symlink to {path.resolve()}, outside the drive folder {folder.resolve()}; "
                                   "the studio serves only files inside it (copy the video there)")
    offset = float(drive.config.get("video_offset_s", 0.0))
    t0 = drive.t_range_s[0]
    return DriveVideo(path, (t0 if math.isfinite(t0) else 0.0) + offset, offset)
