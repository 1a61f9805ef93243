"""The pair's relative velocity ΔU(ΔX) (paper Eq. (20)) without waiting for the pair to drift
(docs/physics.md, "What is measured": ΔU = dΔX/dt, stable where it goes from + to − as ΔX grows).

A free pair drifts with ΔU ~ 1e-4 R/τc and takes thousands of τc to cross a unit of ΔX. Holding
ΔX fixed instead (after every accepted step the two particles are moved back along x1, each by half
of the step's change of ΔX, which is a rigid translation: the dynamics is x1-invariant) lets the
shapes settle in the few τc of their own relaxation at that ΔX; the drift removed per unit time is
then ΔU(ΔX) of the quasi-static pair, the curve the paper reads off its slow transients (its
Figs. 5, 10, 13).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import scipy.optimize

from .cancel import ShouldStop, check
from .simulation import Simulation

SETTLE_MIN_T = 10.0
"""Shortest relaxation (τc) before ΔU is read: a few shape relaxation times (a vesicle parachute
forms in ~5 τc at W = 2, Ca = 10)."""
SETTLE_TOL = 2e-6
"""Absolute ΔU tolerance (R/τc): the relaxation stops when its settling error (``_settling``: the
drift still to come, bounded from the last three quarters of the run) is below this, or below
``SETTLE_RTOL`` times the drift. Near a zero the scans pass a tolerance scaled by the local slope
|dΔU/dΔX| (``solver.branches``: a quarter of what the zero's resolution moves ΔU by)."""
SETTLE_RTOL = 1e-2
"""Relative ΔU tolerance: far from a zero only the sign and size of ΔU matter, not its last
digits, and a drift of 1e-2 R/τc is read to 1e-4 R/τc."""
SETTLE_MAX_T = 200.0
"""Longest relaxation (τc); a run that has not met ``SETTLE_TOL`` by then says so."""


@dataclass
class HeldPair:
    """ΔU at a held ΔX: ``delta_u`` (R/τc, the settled drift: extrapolated from the last three
    quarters of the run, ``_settling``), ``error`` (a bound of how far ``delta_u`` may be from the
    drift of the fully relaxed pair), ``t`` relaxed, ``settled``, and the simulation (final
    shapes)."""

    delta_x: float
    delta_u: float
    error: float
    t: float
    settled: bool
    simulation: Simulation


def _windowed_mean(t: np.ndarray, drift: np.ndarray, lo: float, hi: float) -> float:
    """Time-weighted mean of the per-step drift over steps ending in (lo, hi]."""
    sel = (t > lo) & (t <= hi)
    if not sel.any():
        return math.nan
    dt = np.diff(np.concatenate([[lo], t[sel]]))
    return float((drift[sel] * dt).sum() / dt.sum())


def _settling(t: np.ndarray, drift: np.ndarray, now: float) -> tuple[float, float]:
    """``(ΔU, error)`` from the per-step drift up to ``now``: the means ``m1, m2, m3`` over the
    quarters (¼, ½], (½, ¾], (¾, 1] of the run and their differences ``d1 = m2 − m1``,
    ``d2 = m3 − m2``.

    A relaxation ``ΔU∞ + A e^{−t/τ}`` makes the quarter means a geometric sequence of ratio
    ``r = d2/d1``, and the drift still to come after the last quarter is ``d2·r/(1 − r)``. When the
    differences decay so (same sign, ``|d2| < |d1|``), ΔU is ``m3`` plus that remainder and the
    error is the remainder plus ``|d2|`` (a slower relaxation than the model still lies within
    it). Otherwise (noise, an oscillation, no decay yet) ΔU is ``m3`` and the error is
    ``|d1| + |d2|``. Both add twice the last quarter's standard error (the scatter of its block
    means, ``_standard_error``). Until issue 12 the error was ``|d2|`` alone: a lower bound,
    which let a pair relaxing on ~t/3 be read as settled with ~4τ/t times its error to come.
    """
    m1 = _windowed_mean(t, drift, 0.25 * now, 0.5 * now)
    m2 = _windowed_mean(t, drift, 0.5 * now, 0.75 * now)
    m3 = _windowed_mean(t, drift, 0.75 * now, now)
    d1, d2 = m2 - m1, m3 - m2
    if not (math.isfinite(d1) and math.isfinite(d2)):
        return m3, math.inf
    noise = 2.0 * _standard_error(t, drift, 0.75 * now, now)
    if d1 * d2 > 0 and abs(d2) < abs(d1):
        r = d2 / d1
        rest = d2 * r / (1.0 - r)
        return m3 + rest, abs(rest) + abs(d2) + noise
    return m3, abs(d1) + abs(d2) + noise


def _standard_error(t: np.ndarray, drift: np.ndarray, lo: float, hi: float,
                    blocks: int = 4) -> float:
    """Standard error of :func:`_windowed_mean` over (lo, hi] from the scatter of its ``blocks``
    sub-window means (block averaging: the per-step drift's noise is correlated from step to step,
    so the steps' own scatter would misjudge it). The per-step drift carries the step's error of
    ΔX over Δt: at W = 2, N = 64, tol 1e-4 its 5 τc means scatter by ±4e-6 R/τc about a drift of
    −1e-5, and two flat quarters alone said nothing."""
    edges = np.linspace(lo, hi, blocks + 1)
    means = [_windowed_mean(t, drift, a, b) for a, b in pairwise(edges)]
    if not all(math.isfinite(m) for m in means):
        return math.inf
    return float(np.std(means, ddof=1)) / math.sqrt(blocks)


def hold_pair(scene, delta_x: float | None = None, *, t_min: float = SETTLE_MIN_T,
              t_max: float = SETTLE_MAX_T, tol: float = SETTLE_TOL,
              rtol: float = SETTLE_RTOL, start: HeldPair | None = None,
              should_stop: ShouldStop = None) -> HeldPair:
    """Relax the pair of ``scene`` at fixed ΔX (``delta_x``, default the scene's ``dx0``) and
    return the drift that holding it removed.

    The scene must have exactly two particles. The run stops once ``t ≥ t_min`` and the settling
    error (``_settling``: a bound of the drift still to come) is below ``tol`` or ``rtol`` times
    ΔU, or at ``t_max``; a solver stop (``SimulationStopped``) propagates with its reason.

    ``start``: a held pair of the same scene at another ΔX whose settled shapes (and step size)
    this run starts from, moved rigidly to ``delta_x``: along a scan in ΔX the shapes change
    little, so the relaxation is a fraction of a cold start's (the limit ``tol`` is the same).

    ``should_stop()`` is asked before every step (True raises ``solver.cancel.Cancelled``): a
    held run takes up to ``t_max``, seconds to minutes, a step a fraction of a second.

    ΔU is paper Eq. (20) at a ΔX (Eq. (19)) held fixed.
    """
    if scene.n_particles != 2:
        raise ValueError(f"hold_pair needs a pair, got n_particles={scene.n_particles}")
    target = float(scene.dx0 if delta_x is None else delta_x)
    if start is not None:
        # the scene's own start need not be valid at ΔX (an ellipse along the flow is longer
        # than a parachute): build from the start's scene, then move its shapes
        sim = Simulation(start.simulation.scene)
        _warm_start(sim, start.simulation, target)
    else:
        sim = Simulation(scene.replace(dx0=target, t_end=max(scene.t_end, t_max)))
    sim.state.hold = True
    ts, drifts = [], []
    settled = False
    mean, err = math.nan, math.inf
    while sim.state.t < t_max:
        t0 = sim.state.t
        check(should_stop, f"the held run at ΔX = {target:.4g}")
        if not sim.step(max_dt=t_max - t0):
            assert sim.stopped is not None
            raise sim.stopped
        dt = sim.state.t - t0
        delta = sim.delta_x() - target
        a, b = sim.state.curves
        sim.state.curves = [a.translated((-0.5 * delta, 0.0)), b.translated((0.5 * delta, 0.0))]
        ts.append(sim.state.t)
        drifts.append(delta / dt + sim.state.drift)
        t = sim.state.t
        if t >= t_min:
            mean, err = _settling(np.asarray(ts), np.asarray(drifts), t)
            if err < max(tol, rtol * abs(mean)):
                settled = True
                break
    return HeldPair(target, mean, err, sim.state.t, settled, sim)


def _warm_start(sim: Simulation, prev: Simulation, delta_x: float) -> None:
    """Give ``sim`` the shapes, multipliers and step size of ``prev``, centred at ±ΔX/2."""
    a, b = prev.state.curves
    ca, cb = a.centroid[0], b.centroid[0]
    sim.state.curves = [a.translated((0.5 * delta_x - ca, 0.0)),
                        b.translated((-0.5 * delta_x - cb, 0.0))]
    sim.state.multipliers = [m.copy() for m in prev.state.multipliers]
    sim.dt = prev.dt
    sim._check(sim.state)


@dataclass
class StationaryPoint:
    """A zero of ΔU(ΔX): ``delta_x``, ``error`` (half the final bracket, R), ``stable`` (ΔU goes
    from + to − as ΔX grows) and the samples ``(ΔX, ΔU)`` that located it."""

    delta_x: float
    error: float
    stable: bool
    samples: list


def refine_zero(f, lo: float, hi: float, f_lo: float | None = None, f_hi: float | None = None,
                xtol: float = 0.01, max_evals: int = 20) -> StationaryPoint:
    """The zero of ``f`` in the bracket ``[lo, hi]`` (``f(lo)``, ``f(hi)`` of opposite signs) by
    Brent's method (ΔU(ΔX) is steep on one side of its zeros and flat on the other, where plain
    false position crawls); each evaluation is a held-pair run. The error bar is the distance from
    the returned zero to the far end of the tightest sign-changing pair of evaluated points, so
    the zero lies within it whatever the method did.

    Used for the zeros of ΔU (paper Eq. (20)): the stationary interdistances.
    """
    f_lo = f(lo) if f_lo is None else f_lo
    f_hi = f(hi) if f_hi is None else f_hi
    samples = {lo: f_lo, hi: f_hi}
    if not (np.sign(f_lo) * np.sign(f_hi) < 0):
        raise ValueError(f"ΔU({lo:g}) = {f_lo:.3g} and ΔU({hi:g}) = {f_hi:.3g} do not bracket a "
                         "zero")

    def recorded(x):
        if x not in samples:
            samples[x] = f(x)
        return samples[x]

    x, _ = scipy.optimize.brentq(recorded, lo, hi, xtol=xtol, maxiter=max_evals,
                                 full_output=True, disp=False)
    pts = sorted(samples.items())
    a = max(p for p, v in pts if np.sign(v) == np.sign(f_lo) and p <= x)
    b = min(p for p, v in pts if np.sign(v) != np.sign(f_lo) and p >= x)
    return StationaryPoint(float(x), float(max(x - a, b - x)), bool(f_lo > 0), pts)


def stationary_points(f, delta_xs, xtol: float = 0.01, max_evals: int = 8):
    """Every zero of ``f`` (ΔU as a function of ΔX; in practice ``hold_pair``'s drift) that the
    samples ``delta_xs`` bracket: ``f`` is evaluated on the sorted samples, each sign change is
    refined by :func:`refine_zero`, and the zeros come back in increasing ΔX, alternately stable
    and unstable as ΔU changes sign. Returns ``(points, samples)``; ``samples`` holds every
    ``(ΔX, ΔU)`` evaluated. A zero between two samples of the same sign is not seen: the sample
    spacing is the resolution of the scan.

    The zeros of ΔU (paper Eq. (20)) are the stationary interdistances.
    """
    xs = sorted(float(x) for x in delta_xs)
    if len(xs) < 2:
        raise ValueError(f"need at least two ΔX samples, got {len(xs)}")
    scan = [(x, f(x)) for x in xs]
    samples = list(scan)
    points = []
    for i, ((a, fa), (b, fb)) in enumerate(pairwise(scan)):
        if fa == 0.0:
            points.append(StationaryPoint(a, 0.0, _stable_at(samples, a), [(a, fa)]))
        elif fb == 0.0 and i == len(xs) - 2:  # an exact zero at the last sample
            points.append(StationaryPoint(b, 0.0, _stable_at(samples, b), [(b, fb)]))
        elif np.sign(fa) * np.sign(fb) < 0:
            p = refine_zero(f, a, b, fa, fb, xtol=xtol, max_evals=max_evals)
            points.append(p)
            samples.extend(s for s in p.samples if s not in samples)
    return points, sorted(samples)


def _stable_at(samples, x) -> bool:
    """Stability of a zero hit exactly by a sample: ΔU falls through it (+ below, − above)."""
    below = [(s, v) for s, v in samples if s < x]
    above = [(s, v) for s, v in samples if s > x]
    return bool(below and above and max(below)[1] > 0 > min(above)[1])


RELAXATION_SPANS = 3.0
"""The initial shape relaxation lasts about this many max(τc, τc/Ca) (``relaxation_time``): the
explorer's ΔU(ΔX) plot draws it faded and scales its axis to the pair's own ΔU after it, and
:func:`distance_to_stationary` fits only after it. Measured (draft accuracy, tol 1e-3): the
default scene (vesicles, W = 15.25, Ca = 10) swings to |ΔU| = 0.75 and
stays within the pair's 0.024 from t = 3; vesicles at W = 6, Ca = 1 from 0.05 to 0.005 by t = 1
(the rule: 3); drops at W = 6, Ca = 0.3 from 0.055 to 0.0036 by t = 8 (the rule: 10)."""


def relaxation_time(Ca: float) -> float:
    """How long (τc) the initial shapes relax at capillary number ``Ca``: a few τc when the flow
    deforms them faster than the membrane restores them (Ca ≥ 1), a few τc/Ca otherwise."""
    return RELAXATION_SPANS * max(1.0, 1.0 / Ca)


STEADY_WINDOW = 0.25
"""Share of the run since its shape relaxation over which :func:`distance_to_stationary` fits
ΔU against ΔX: recent enough to be in the linear regime of the zero it approaches, long enough
(at least ``STEADY_MIN_SPAN``) to average the step-to-step scatter of ΔU out."""
STEADY_MIN_SPAN = 10.0
"""Shortest window (τc) of that fit: a few shape relaxation times."""


@dataclass
class Approach:
    """Where a free pair is heading, from its recent history: ``remaining`` = ΔX* − ΔX(now) to
    the stationary ΔX* it approaches, ``rate`` = dΔU/dΔX there (< 0: a stable zero, the pair's
    rate of approach in 1/τc), ``span`` the τc fitted and ``travel`` the ΔX covered in them.
    NaN where the history is too short."""

    remaining: float
    rate: float
    span: float
    travel: float = math.nan

    @property
    def credible(self) -> bool:
        """A stable zero no farther than the fitted stretch's own travel: an interpolation of
        ΔU's line, not its extrapolation far beyond (far from the zero ΔU(ΔX) bends, and the
        line's zero is where the pair is not going: at W = 13 from 10, "15.8" at t = 100)."""
        return self.rate < 0 and abs(self.remaining) <= self.travel

    def settled(self, tol: float) -> bool:
        """Within ``tol`` (R) of a stable stationary ΔX, by a fit over ≥ ``STEADY_MIN_SPAN``."""
        return (self.span >= STEADY_MIN_SPAN and self.rate < 0
                and abs(self.remaining) <= tol)


def distance_to_stationary(t: np.ndarray, delta_x: np.ndarray, delta_u: np.ndarray,
                           t_from: float) -> Approach:
    """How far a free pair is from the stationary ΔX* it approaches. Near a zero of ΔU (paper
    Eq. (20)), ΔU = b (ΔX − ΔX*) with b = dΔU/dΔX, so ΔX relaxes exponentially at rate −b and a
    least-squares line ΔU ≈ a + b ΔX over the recent history (the last ``STEADY_WINDOW`` of the
    run after ``t_from``, its shape relaxation, and at least ``STEADY_MIN_SPAN``) gives
    ΔX* = −a/b. Far from any zero ΔU barely varies with ΔX, |b| is small and the remaining
    distance large: the estimate only says "settled" where the linear regime holds."""
    nan = Approach(math.nan, math.nan, 0.0)
    if len(t) < 8 or t[-1] <= t_from:
        return nan
    span = max(STEADY_MIN_SPAN, STEADY_WINDOW * (t[-1] - t_from))
    sel = t >= max(t_from, t[-1] - span)
    x, u = delta_x[sel], delta_u[sel]
    if len(x) < 8:
        return nan
    covered = float(t[-1] - t[sel][0])
    spread = float(np.ptp(x))
    if spread == 0.0:  # not moving at all: held exactly at a zero
        return Approach(0.0, -math.inf if abs(u).max() == 0 else math.nan, covered, 0.0)
    b, a = np.polyfit(x - x[-1], u, 1)  # about the current ΔX: a is the fitted ΔU now
    if b == 0.0:
        return Approach(math.inf, 0.0, covered, spread)
    return Approach(float(-a / b), float(b), covered, spread)
