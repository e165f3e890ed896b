"""Track time stamps as ISO 8601 UTC (the track's t_s is unix UTC seconds for real drives)."""

from __future__ import annotations

from datetime import datetime, timezone


def iso_utc(t_s: float) -> str:
    """Unix seconds -> ``YYYY-MM-DDTHH:MM:SS.ffffffZ`` (xsd:dateTime, as GPX and KML want)."""
    return datetime.fromtimestamp(t_s, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
