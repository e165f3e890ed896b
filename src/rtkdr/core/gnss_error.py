"""How a GNSS fix errs, for the Kalman fusion (docs/algorithm.md "Fusion"; beyond the paper).

A fix's variance per axis [m^2] is its std (the receiver's, else the fix type's default) times an inflation
learned from the spread of the fixes 3.3 trusts; ``ekf.corr_share`` of it is a Gauss-Markov bias (the error
states 6, 7 of :mod:`rtkdr.core.ekf`, time constant ``ekf.corr_time_*`` per fix class), the rest white noise.
:class:`GnssErrorModel` keeps that model (the bias estimate, its class, time constant and stationary variance,
the inflations) and changes the bias rows of the filter's covariance ``P`` (8 x 8, lists) it is handed.
"""

from __future__ import annotations

import math
from typing import Final

from rtkdr.core import ekf
from rtkdr.core.config import Params
from rtkdr.core.epochs import Epoch
from rtkdr.core.fmath import isfinite

EKF_FIX_CLASS: Final = {4: "fixed", 5: "float"}  # others: "other" (single, DGNSS, ...)


def fix_class(fix: int) -> str:
    """The error class of a GGA fix code: ``fixed``, ``float`` or ``other``."""
    return EKF_FIX_CLASS.get(fix, "other")


class GnssErrorModel:
    """The GNSS bias states' model and the fix weights (see the module docstring)."""

    def __init__(self, params: Params):
        kp = params.ekf
        self.params = params
        self._corr_time = {"fixed": kp.corr_time_fixed_s, "float": kp.corr_time_float_s, "other": kp.corr_time_other_s}
        self._corr_share = kp.corr_share
        self.cls = ""  # the fix class the bias states describe
        self.tau_s = math.inf  # their time constant [s]
        self.var_m2 = 0.0  # their stationary variance per axis [m^2]
        self.east_m, self.north_m = 0.0, 0.0  # the bias estimate [m]
        self._decay_dt, self._decay_tau, self._decay = 0.0, math.inf, 1.0  # exp(-dt / tau) of the last step
        # observed spread / claimed, per fix class and whether the receiver reported the std (else the fix type's default)
        self._inflation = {(c, reported): 1.0 for c in ("fixed", "float", "other") for reported in (True, False)}
        self._spread_t: dict[tuple[str, bool], float] = {}  # the last fix each inflation observed

    # ------------------------------------------------------------------ start and predict
    def start(self, ep: Epoch) -> tuple[float, float]:
        """The first fix (initialisation): the model takes its class; returns (white, bias) variance [m^2]."""
        cls = fix_class(ep.fix)
        self.claim(ep, cls)
        white_m2, bias_m2 = self.split_variance(ep, cls)
        self.cls, self.tau_s, self.var_m2 = cls, self._corr_time[cls], bias_m2
        return white_m2, bias_m2

    def advance(self, dt_s: float) -> tuple[float, float]:
        """A DR step of dt_s [s]: the estimate decays; returns (decay exp(-dt / tau), the bias process noise [m^2])
        for :func:`rtkdr.core.ekf.predict` (the decay is cached: a stream's steps repeat the same dt)."""
        if dt_s != self._decay_dt or self.tau_s != self._decay_tau:
            self._decay_dt, self._decay_tau = dt_s, self.tau_s
            self._decay = math.exp(-dt_s / self.tau_s) if self.tau_s > 0.0 else 0.0
        decay = self._decay
        self.east_m *= decay
        self.north_m *= decay
        return decay, self.var_m2 * (1.0 - decay * decay)

    # ------------------------------------------------------------------ a fix
    def split_variance(self, ep: Epoch, cls: str) -> tuple[float, float]:
        """A fix's variance per axis [m^2] (its std, inflated by the spread observed for its class) as
        (white part, Gauss-Markov bias part): ekf.corr_share of it stays with the receiver for corr_time."""
        var = ep.std_m * ep.std_m * self._inflation[cls, ep.reported_std]
        share = self._corr_share if self._corr_time[cls] > 0.0 else 0.0
        return (1.0 - share) * var, share * var

    def inflation(self, ep: Epoch) -> float:
        """The factor [1] this fix's std^2 is inflated by now (its class's spread; the graph's front end reads it)."""
        return self._inflation[fix_class(ep.fix), ep.reported_std]

    def claim(self, ep: Epoch, cls: str) -> None:
        """The first reported std of single-point or DGNSS fixes: a claim better than the fix type's default std
        is not believed before the spread confirms it (the inflation starts at (default / claimed)^2, within its
        limits; it comes back over the class's corr_time if the receiver is that good). A 0.3 m claim on a
        single-point fix that errs by 1 m otherwise gave a 0.3 m h_std for the first 5 s. RTK claims of
        centimetres are normal: believed."""
        key = (cls, True)
        if not ep.reported_std or cls != "other" or key in self._spread_t:
            return
        default = self.params.gnss.default_std_m(ep.fix)
        ratio2 = (default / ep.std_m) ** 2 if ep.std_m > 0.0 else 1.0
        self._inflation[key] = min(max(ratio2, 1.0), self.params.ekf.max_inflation)
        self._spread_t[key] = -math.inf

    def kept(self, P: list[list[float]]) -> tuple:
        """The model as it stands (its rows of P, the estimate, class, time constant, variance), to restore."""
        return P[ekf.BIAS_E][:], P[ekf.BIAS_N][:], self.east_m, self.north_m, self.cls, self.tau_s, self.var_m2

    def restore(self, P: list[list[float]], kept: tuple) -> None:
        row_e, row_n, self.east_m, self.north_m, self.cls, self.tau_s, self.var_m2 = kept
        for b, row in ((ekf.BIAS_E, row_e), (ekf.BIAS_N, row_n)):
            P[b] = row[:]
            for j in range(ekf.N_STATES):
                P[j][b] = row[j]

    def bias_for(self, P: list[list[float]], ep: Epoch, cls: str) -> float:
        """Bring the bias states to this fix (class and std) and return the white part of its variance [m^2].

        Another fix class is another error (float -> fixed, DGPS -> single): the bias restarts at 0 with the
        new class's variance. Within a class the stationary variance follows the fix's std; a bias variance
        above it (the receiver now claims better) is capped, its correlations scaled alike."""
        white, bias = self.split_variance(ep, cls)
        if cls != self.cls:
            self.cls, self.tau_s = cls, self._corr_time[cls]
            self.east_m = self.north_m = 0.0
            ekf.set_variance(P, ekf.BIAS_E, bias)
            ekf.set_variance(P, ekf.BIAS_N, bias)
        else:
            for b in (ekf.BIAS_E, ekf.BIAS_N):
                if P[b][b] > bias > 0.0:
                    f = math.sqrt(bias / P[b][b])
                    for j in range(ekf.N_STATES):
                        P[b][j] = P[b][j] * f
                        P[j][b] = P[j][b] * f
        self.var_m2 = bias
        return white

    def observe_spread(self, ep: Epoch, cls: str, d2: float, t_s: float) -> None:
        """A fix 3.3 trusts: what its innovation (the bias model's, so white for an honest receiver) says about
        the weight of its fix class (keyed by class and std reported). A reported std is never taken as too
        large (receivers under-report); a fix type's default is a guess either way, so there the weight may
        also grow (down to ekf.min_inflation_default_std).

        The weight adapts over ekf.adapt_epochs fixes; a reported std's inflation comes back no faster than over
        the class's corr_time: at 10 Hz, 30 fixes are 3 s, and a bias that the bias state has absorbed shows in
        neither statistic while it lasts. (A default std is a guess: its weight follows the spread both ways.)"""
        kp = self.params.ekf
        key = (cls, ep.reported_std)
        # the spread of the fixes 3.3 trusts against what the filter expects (chi-square 2 dof: mean 2), and the
        # estimated bias against its own stationary variance (also chi-square 2 dof: an under-reported std shows
        # there once the bias state has absorbed it, when the innovations alone look white again), the larger,
        # clipped so one outlier moves it little: a receiver that under-reports its std gets its fixes weighted down
        if self.var_m2 > 0.0:
            d2 = max(d2, (self.east_m ** 2 + self.north_m ** 2) / self.var_m2)
        nis = d2 if d2 < 2.0 * kp.gate_chi2 else 2.0 * kp.gate_chi2
        gain = 1.0 / kp.adapt_epochs
        dt = t_s - self._spread_t.get(key, -math.inf)
        self._spread_t[key] = t_s
        if nis < 2.0 and key[1] and 0.0 < dt < math.inf:
            gain = min(gain, dt / self._corr_time[cls]) if self._corr_time[cls] > 0.0 else gain
        infl = self._inflation[key] * (1.0 + (0.5 * nis - 1.0) * gain)
        low = 1.0 if key[1] else kp.min_inflation_default_std
        self._inflation[key] = min(max(infl, low), kp.max_inflation)

    def heading_var(self, h: Epoch) -> float:
        """The variance [rad^2] the bias gives a fitted heading (ekf.bias_heading_variance).

        The same fixes also correct the heading through the position updates, where the bias state accounts for
        this; without it, the heading followed the bias's slow drift (synthetic 1 Hz DGPS, 1.5 m across the
        road over 40 s, 3 seeds: fused lateral error 1.00 x the fixes' own on average, 0.93 x with it)."""
        span_s = h.fit_span_s if isfinite(h.fit_span_s) else 0.0
        return ekf.bias_heading_variance(self.var_m2, self.tau_s, span_s, h.fit_span_m)

    # ------------------------------------------------------------------ the filter's changes
    def inject(self, d_east_m: float, d_north_m: float) -> None:
        self.east_m += d_east_m
        self.north_m += d_north_m

    def restart(self, P: list[list[float]]) -> None:
        """A re-anchor: the bias learned against a wrong DR is not the receiver's (0, stationary variance)."""
        self.east_m = self.north_m = 0.0
        ekf.set_variance(P, ekf.BIAS_E, self.var_m2)
        ekf.set_variance(P, ekf.BIAS_N, self.var_m2)
