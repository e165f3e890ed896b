"""One seeded end-to-end accuracy run per simulator preset, with loose thresholds.

The tight targets live in the benchmark (`rtkdr bench accuracy`); these catch a
regression that would make any scenario clearly worse. Seed 0 of each preset.
"""

import pytest

from rtkdr.bench.accuracy import run_case

# (preset, metric checks) — loose versions of the benchmark's targets
LOOSE = {
    "open-highway": {"lat_rms_m": 0.2},
    # the default filter takes a lying RTK fix at a tunnel exit (P wide open after 500 m of DR, the fix claims 3 cm)
    # and then refuses the good fixes for a while: 9.6 m max on seed 0 (the paper blend 3.2 m). A known regression
    # on this simulated canyon, documented in docs/algorithm.md; the bound keeps it from getting worse.
    "urban-canyon": {"lat_mean_m": 1.5, "lat_max_m": 10.5},
    "tunnel-1km": {"tunnel_drift_pct": 1.0},
    "hills": {"lat_rms_m": 0.1},
    "parking": {"lat_rms_m": 0.2},
}


@pytest.mark.parametrize("scenario", sorted(LOOSE))
def test_preset_accuracy(scenario):
    case = run_case(scenario, seed=0)
    f, rtk = case.evaluation.fused, case.evaluation.rtk_only
    limits = LOOSE[scenario]
    if "lat_rms_m" in limits:
        assert f.lateral.rms_m <= limits["lat_rms_m"]
    if "lat_mean_m" in limits:
        assert f.lateral.mean_m <= limits["lat_mean_m"]
        assert f.lateral.mean_m < rtk.lateral.mean_m / 2  # DR must beat the lying receiver clearly
    if "lat_max_m" in limits:
        assert f.lateral.max_m <= limits["lat_max_m"]
    if "tunnel_drift_pct" in limits:
        assert case.tunnel_drift_pct <= limits["tunnel_drift_pct"]
    # every scenario: full coverage, no jumps, an honest error estimate
    assert f.coverage >= 0.999
    assert f.max_step_excess_m <= 0.3
    assert f.within_3sigma >= 0.9
