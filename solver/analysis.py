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
              rtol: float = SETTLE_RTOL, start: HeldPair | None = None) -> HeldPair:
    """Relax the pair of ``scene`` at fixed ΔX (``delta_x``, default the scene's ``dx0``) and
    return the drift that holding it removed.

    The scene must have exactly two particles. The run stops once ``t ≥ t_min`` and the settling
    error (``_settling``: a bound of the drift still to come) is below ``tol`` or ``rtol`` times
    ΔU, or at ``t_max``; a solver stop (``SimulationStopped``) propagates with its reason.

    ``start``: a held pair of the same scene at another ΔX whose settled shapes (and step size)
    this run starts from, moved rigidly to ``delta_x``: along a scan in ΔX the shapes change
    little, so the relaxation is a fraction of a cold start's (the limit ``tol`` is the same).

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
    ts, drifts = [], []
    settled = False
    mean, err = math.nan, math.inf
    while sim.state.t < t_max:
        t0 = sim.state.t
        if not sim.step(max_dt=t_max - t0):
            assert sim.stopped is not None
            raise sim.stopped
        dt = sim.state.t - t0
        delta = sim.delta_x() - target
        a, b = sim.state.curves
        sim.state.curves = [a.translated((-0.5 * delta, 0.0)), b.translated((0.5 * delta, 0.0))]
        ts.append(sim.state.t)
        drifts.append(delta / dt)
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
