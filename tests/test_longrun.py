"""20 minutes of a looping drive 1e6 m east / 4e6 m north of the plane origin (rtkdr.bench.longrun).

The fast version of benchmarks/longrun.py (10 hours): heading wrapped, unix stamps kept to the
microsecond, the far run equal to the origin run to well under a millimetre, memory flat.
"""

from rtkdr.bench.longrun import run_pair

MINUTES = 20.0


def test_twenty_minutes_far_from_the_origin():
    run = run_pair(MINUTES / 60.0, checkpoints_h=(5.0 / 60.0,), trace=False)
    assert run.fused_share > 0.99
    assert run.yaw_in_range and run.heading_in_range  # the circuit turns 2 pi per lap: 26 laps of wrapping
    assert run.max_time_error_s < 1e-6
    assert run.max_far_minus_origin_m < 1e-3
    # against the exact arcs: the GNSS is the truth there, the output converges on it (blend lag at turn entries)
    assert run.max_error_origin_m < 0.05 and run.max_error_far_m < 0.05
    first, last = run.checkpoints
    assert last.peak_rss_mib - first.peak_rss_mib < 5.0  # flat: nothing kept per sample
