"""Fault injection on any drive (recorded or simulated): returns a modified copy.

Each fault names the stream it touches and adds a labelled segment to
``segments`` so the evaluator reports the fault's window on its own.
"""

from __future__ import annotations

from rtkdr.io.drive import Drive, Segment

OUTAGE_LABEL = "outage"


def gnss_outage(drive: Drive, t_start_s: float, t_end_s: float) -> Drive:
    """Remove every GNSS fix in [t_start_s, t_end_s] (a tunnel the receiver never saw the end of)."""
    kept = [g for g in drive.gnss if not (t_start_s <= g.t_s <= t_end_s)]
    return drive.replace_streams(gnss=kept, segments=[*drive.segments, Segment(t_start_s, t_end_s, OUTAGE_LABEL)])


def mid_gnss_outage(drive: Drive, duration_s: float) -> Drive:
    """A GNSS outage of ``duration_s`` centred on the middle of the drive's GNSS."""
    t0, t1 = drive.gnss[0].t_s, drive.gnss[-1].t_s
    mid = 0.5 * (t0 + t1)
    return gnss_outage(drive, mid - 0.5 * duration_s, mid + 0.5 * duration_s)
