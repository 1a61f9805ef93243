"""Branches of stationary interdistances against the channel width: the paper's phase diagram
(its Figs. 7, 11, 14, 16 and 19; docs/physics.md, "Numbers from the paper").

For one channel width a *scan* samples ΔU(ΔX) with held pairs (:func:`solver.analysis.hold_pair`),
each sample starting from the settled shapes of its neighbour, brackets every sign change and
refines it (:func:`solver.analysis.refine_zero`): the stationary interdistances at that W, stable
where ΔU goes from + to −. Scans at a sequence of widths are then *continued*: the zeros of
neighbouring widths are matched into branches (order-preserving, same stability, nearest in
log ΔX), and where an adjacent stable–unstable pair exists at one width and has vanished at the
next, a saddle-node *fold* lies between (:mod:`solver.folds` locates it; :mod:`solver.phase_diagram`
holds the whole diagram). The same matching continues branches in Ca
(``link_branches(..., along="Ca")``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from itertools import pairwise
from typing import cast

import numpy as np

from .analysis import HeldPair, StationaryPoint, hold_pair, refine_zero
from .cancel import Cancelled, ShouldStop
from .greens import is_unbounded
from .particles import make_kind
from .simulation import SimulationStopped

SCAN_DX_MIN = 2.4
"""Closest ΔX a scan samples (R): settled parachutes are about 2 R long, so pairs closer than
this touch (the scan stops early, with the reason, where they do)."""
SCAN_DX_MAX = 10.0
"""Farthest ΔX a scan samples is ``max(SCAN_DX_MAX, SCAN_DX_MAX_W · W)`` (R)."""
SCAN_DX_MAX_W = 2.4
"""The strong-confinement branch lies near 1.6–1.8 W (paper: ≈ 23 at W = 13, ≈ 32 at W = 20);
beyond ~2.4 W the drift falls below ~1e-7 R/τc, where held pairs no longer resolve its sign."""
SCAN_RATIO = 1.15
"""Consecutive ΔX samples differ by this factor (ΔU varies on a scale ∝ ΔX near contact and
∝ W far away) ..."""
SCAN_MAX_STEP_W = 1.0 / 3.0
"""... and by at most this fraction of W."""
SCAN_ATOL = 1e-9
"""Absolute ΔU settling tolerance of the scan's samples (R/τc; relative:
``analysis.SETTLE_RTOL``)."""
SCAN_T_MIN = 5.0
"""Shortest held relaxation of one sample (τc) at Ca ≤ 10, half of ``analysis.SETTLE_MIN_T``:
the scan's samples start from their settled neighbour's shapes (measured at W = 13: the three
zeros moved by ≤ 1e-3 R between 10, 5 and 3 τc, within their error bars)."""
SCAN_T_MAX = 40.0
"""Longest held relaxation of one sample (τc) at Ca ≤ 10. Both limits scale with the flow's time
(:func:`flow_time_scale`)."""


def flow_time_scale(scene) -> float:
    """How much shorter than at Ca = 10 the scene's held pair relaxes
    (``ParticleKind.flow_time_scale``: vesicles ``min(1, 10/Ca)``, drops 1)."""
    return make_kind(scene.kind).flow_time_scale(scene.Ca)
ZERO_XTOL = 0.01
"""Bracket width (R) at which a zero is refined enough, or ``ZERO_XTOL_REL · ΔX`` if larger."""
ZERO_XTOL_REL = 2e-3


def scan_grid(W: float | None, dx_min: float = SCAN_DX_MIN, dx_max: float | None = None,
              ratio: float = SCAN_RATIO, max_step_w: float = SCAN_MAX_STEP_W) -> np.ndarray:
    """The ΔX samples of a scan at width ``W``, increasing (see the ``SCAN_*`` defaults)."""
    width = None if is_unbounded(W) else float(cast(float, W))
    if dx_max is None:
        dx_max = SCAN_DX_MAX if width is None else max(SCAN_DX_MAX, SCAN_DX_MAX_W * width)
    if not (0 < dx_min < dx_max) or ratio <= 1:
        raise ValueError(f"need 0 < dx_min={dx_min!r} < dx_max={dx_max!r} and ratio={ratio!r} > 1")
    step = math.inf if width is None else max_step_w * width
    xs = [float(dx_min)]
    while xs[-1] < dx_max:
        xs.append(min(xs[-1] * ratio, xs[-1] + step, dx_max))
    return np.array(xs)


@dataclass
class Sample:
    """ΔU (R/τc) of a held pair at ΔX, with its settling error, relaxation time (τc) and relative
    area error at its end (a warm-started chain of runs inherits its predecessors' drift)."""

    delta_x: float
    delta_u: float
    error: float
    t: float
    settled: bool
    area_err: float = math.nan

    def to_dict(self) -> dict:
        return {"delta_x": self.delta_x, "delta_u": self.delta_u, "error": _num(self.error),
                "t": self.t, "settled": bool(self.settled), "area_err": _num(self.area_err)}


@dataclass
class Zero:
    """A stationary interdistance of one scan: ``delta_x`` ± ``error`` (R), ``stable``, and
    ``slope`` = dΔU/dΔX there (1/τc; < 0 where stable): ``1/|slope|`` is the time a pair takes
    to relax back to it. Far out in strong confinement zeros exist where |slope| ~ 1e-7 /τc —
    stationary points, but ones no pair would reach in any run. ``slope_error``: what the
    settling errors of the two samples it is the difference quotient of allow it (their sum
    over their distance; the quotient's own truncation, a secant for a derivative, is not in
    it)."""

    delta_x: float
    error: float
    stable: bool
    slope: float = math.nan
    slope_error: float = math.nan

    def to_dict(self) -> dict:
        return {"delta_x": self.delta_x, "error": _num(self.error), "stable": bool(self.stable),
                "slope": _num(self.slope), "slope_error": _num(self.slope_error)}

    @classmethod
    def from_dict(cls, d: dict) -> Zero:
        return cls(float(d["delta_x"]), _inf(d["error"]), bool(d["stable"]), _nan(d.get("slope")),
                   _nan(d.get("slope_error")))


@dataclass
class WidthScan:
    """ΔU(ΔX) at one (kind, Ca, W): the held samples, the zeros, the wall time, and why the scan
    ended short of its range (``stopped``, e.g. pairs touching at small ΔX), if it did."""

    kind: str
    Ca: float
    W: float | None
    samples: list[Sample]
    zeros: list[Zero]
    wall_s: float
    stopped: str | None = None
    scene: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "Ca": self.Ca, "W": _w_out(self.W),
                "samples": [s.to_dict() for s in self.samples],
                "zeros": [z.to_dict() for z in self.zeros], "wall_s": self.wall_s,
                "stopped": self.stopped, "scene": self.scene}

    @classmethod
    def from_dict(cls, d: dict) -> WidthScan:
        return cls(d["kind"], float(d["Ca"]), _w_in(d["W"]),
                   [Sample(**{**s, "error": _inf(s["error"]),
                              "area_err": _nan(s.get("area_err"))}) for s in d["samples"]],
                   [Zero.from_dict(z) for z in d["zeros"]], float(d["wall_s"]), d.get("stopped"),
                   d.get("scene", {}))


def _num(x):
    """A float for JSON: non-finite values (an error never estimated) as None."""
    return float(x) if x is not None and math.isfinite(x) else None


def _nan(x):
    return math.nan if x is None else float(x)


def _inf(x):
    return math.inf if x is None else float(x)


def _w_out(W):
    return "inf" if W is None else float(W)


def _w_in(W):
    return None if W == "inf" or is_unbounded(W) else float(W)


class HeldCurve:
    """ΔU(ΔX) of held pairs of one scene, each run warm-started from the nearest settled run;
    :attr:`should_stop` (``scan_width`` sets it) is asked in every step of a run
    (``hold_pair``)."""

    def __init__(self, scene, atol: float, t_max: float):
        scale = flow_time_scale(scene)
        self.scene, self.atol, self.t_max = scene, atol, t_max * scale
        self.should_stop: ShouldStop = None
        self.t_min = SCAN_T_MIN * scale
        self.runs: dict[float, HeldPair] = {}

    def __call__(self, x: float, atol: float | None = None) -> float:
        x = float(x)
        if x not in self.runs:
            start = min(self.runs.values(), key=lambda h: abs(h.delta_x - x), default=None)
            self.runs[x] = hold_pair(self.scene, x, start=start, t_min=self.t_min,
                                     t_max=self.t_max,
                                     tol=self.atol if atol is None else atol,
                                     should_stop=self.should_stop)
        return self.runs[x].delta_u



def scan_width(scene, W=..., *, xs=None, atol: float = SCAN_ATOL, t_max: float = SCAN_T_MAX,
               xtol: float = ZERO_XTOL, xtol_rel: float = ZERO_XTOL_REL,
               should_stop=None, evaluator=None, on_sample=None) -> WidthScan:
    """Scan ΔU(ΔX) of ``scene``'s pair at width ``W`` (default the scene's) over ``xs`` (default
    :func:`scan_grid`), from far to near (the first run starts cold from the scene's shapes, an
    ellipse along the flow being valid only far enough apart), then refine every sign change.

    A zero's ``error`` is the larger of its final bracket's half-width and the settling error of
    its bracketing samples divided by the local slope. A run that stops (``SimulationStopped``,
    typically particles touching at small ΔX) ends the descent there, with the reason in
    ``stopped``. ``should_stop()`` (if given) is asked between runs and, given to an evaluator
    with a ``should_stop`` attribute (as :class:`HeldCurve`), in every time step of its runs; a
    True ends the scan within a step, with the runs finished so far and ``stopped``
    "interrupted".
    ``on_sample(n)`` (if given) is called after each new held run, ``n`` runs so far (progress).
    ``t_max`` is the longest relaxation at Ca ≤ 10 (scaled by :func:`flow_time_scale`).
    ``evaluator(scene, atol, t_max)`` makes the ΔU(ΔX) evaluator (default: held pairs); an
    evaluator is called as ``f(x, atol=None)`` and has ``runs`` (ΔX → object with ``delta_x``,
    ``delta_u``, ``error``, ``t``, ``settled``), as :class:`HeldCurve` does.
    """
    t_wall = time.perf_counter()
    if W is not ...:
        scene = scene.replace(W=W)
    xs = scan_grid(scene.W) if xs is None else np.sort(np.asarray(xs, dtype=float))
    held = (evaluator or HeldCurve)(scene, atol, t_max)
    if hasattr(held, "should_stop"):  # HeldCurve: asked in every step of its runs
        held.should_stop = should_stop

    def f(x, atol=None):
        n = len(held.runs)
        try:
            return held(x, atol)
        finally:
            if on_sample is not None and len(held.runs) != n:
                on_sample(len(held.runs))
    stopped = None
    for x in xs[::-1]:
        if should_stop is not None and should_stop():
            stopped = "interrupted"
            break
        try:
            f(x)
        except Cancelled:
            stopped = "interrupted"
            break
        except SimulationStopped as exc:
            stopped = f"at ΔX = {x:.4g}: {exc}"
            break
    zeros = []
    scan = sorted((h.delta_x, h.delta_u) for h in held.runs.values())
    for (a, fa), (b, fb) in pairwise(scan):
        if should_stop is not None and should_stop():
            stopped = stopped or "interrupted"
            break
        if np.sign(fa) * np.sign(fb) >= 0:
            continue
        slope = abs(fb - fa) / (b - a)
        # ΔU read to a quarter of what the bracket's resolution moves it by: the sign is right
        atol_here = max(atol, 0.25 * slope * max(xtol, xtol_rel * a))
        try:
            p = refine_zero(lambda x, atol_here=atol_here: f(x, atol_here), a, b, fa, fb,
                            xtol=max(xtol, xtol_rel * a), max_evals=12)
        except Cancelled:
            stopped = stopped or "interrupted"
            break
        except SimulationStopped as exc:
            stopped = stopped or f"refining ({a:.4g}, {b:.4g}): {exc}"
            continue
        zeros.append(_zero_with_settling(p, held, slope))
    samples = [Sample(h.delta_x, h.delta_u, h.error, h.t, h.settled, _area_err(h))
               for _, h in sorted(held.runs.items())]
    return WidthScan(scene.kind, float(scene.Ca), scene.W, samples, zeros,
                     time.perf_counter() - t_wall, stopped, scene.to_dict())


def _area_err(h) -> float:
    sim = getattr(h, "simulation", None)
    return float(sim.history.column("area_err")[-1]) if sim is not None else math.nan


def _zero_with_settling(p: StationaryPoint, f: HeldCurve, slope: float) -> Zero:
    """The refined zero with the settling error of two samples beside it as a ΔX error, and
    their difference quotient as its slope dΔU/dΔX: the two closest samples, as a rule.

    The two closest may lie on one side of the zero. Where their ΔU differ by no more than their
    settling errors, or their quotient's sign contradicts the zero's stability, the slope is not
    resolved by them, and the nearest sample below and the nearest above the zero (which bracket
    it) are used instead, for the error as for the slope. Held at Ca = 100, W = 13, two
    unsettled samples 0.009 R apart on the low side of an unstable zero had given
    dΔU/dΔX = −0.101/τc (the bracketing pair: +0.21)."""
    runs = list(f.runs.values())
    near = sorted(runs, key=lambda h: abs(h.delta_x - p.delta_x))[:2]
    a, b = near
    below = [h for h in runs if h.delta_x <= p.delta_x]
    above = [h for h in runs if h.delta_x > p.delta_x]
    same_side = (a.delta_x <= p.delta_x) == (b.delta_x <= p.delta_x)
    if same_side and below and above and b.delta_x != a.delta_x:
        quotient = (b.delta_u - a.delta_u) / (b.delta_x - a.delta_x)
        if abs(b.delta_u - a.delta_u) <= a.error + b.error or (quotient < 0) != p.stable:
            a, b = max(below, key=lambda h: h.delta_x), min(above, key=lambda h: h.delta_x)
    settle = max(a.error, b.error) / slope if slope > 0 else math.inf
    span = abs(b.delta_x - a.delta_x)
    local = (b.delta_u - a.delta_u) / (b.delta_x - a.delta_x) if span else -0.0
    local_error = (a.error + b.error) / span if span else math.inf
    return Zero(p.delta_x, float(max(p.error, settle)), p.stable, float(local),
                float(local_error))


# --- continuation ---------------------------------------------------------------------------

@dataclass
class Branch:
    """Stationary interdistances continued along a parameter (``along``: "W" or "Ca"):
    ``points`` are ``(parameter, ΔX, error)`` in increasing parameter."""

    id: int
    stable: bool
    points: list[tuple[float, float, float]]
    along: str = "W"

    def to_dict(self) -> dict:
        return {"id": self.id, "stable": self.stable, "along": self.along,
                "points": [{self.along: p, "delta_x": x, "error": _num(e)}
                           for p, x, e in self.points]}

    @classmethod
    def from_dict(cls, d: dict) -> Branch:
        along = d.get("along", "W")
        return cls(int(d["id"]), bool(d["stable"]),
                   [(float(q[along]), float(q["delta_x"]), _inf(q["error"])) for q in d["points"]],
                   along)


LINK_PENALTY = math.log(1.35)
"""Cost of leaving a zero unmatched between neighbouring parameter values, against
``|log(ΔX'/ΔX)|`` for matching it: zeros that moved by more than 35 % are different branches."""


def _align(a: list[Zero], b: list[Zero]) -> list[tuple[int, int]]:
    """Order-preserving matching of two increasing zero lists (same stability only) minimising
    Σ|log ΔX ratio| + LINK_PENALTY per unmatched zero: an edit distance."""
    n, m = len(a), len(b)
    cost = np.full((n + 1, m + 1), math.inf)
    cost[0, :] = LINK_PENALTY * np.arange(m + 1)
    cost[:, 0] = LINK_PENALTY * np.arange(n + 1)
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = min(cost[i - 1, j], cost[i, j - 1]) + LINK_PENALTY
            if a[i - 1].stable == b[j - 1].stable:
                c = min(c, cost[i - 1, j - 1] + abs(math.log(b[j - 1].delta_x / a[i - 1].delta_x)))
            cost[i, j] = c
    pairs, i, j = [], n, m
    while i > 0 and j > 0:
        step = abs(math.log(b[j - 1].delta_x / a[i - 1].delta_x))
        if (a[i - 1].stable == b[j - 1].stable
                and math.isclose(cost[i, j], cost[i - 1, j - 1] + step)):
            pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif math.isclose(cost[i, j], cost[i - 1, j] + LINK_PENALTY):
            i -= 1
        else:
            j -= 1
    return pairs[::-1]


def link_branches(scans: list[WidthScan], along: str = "W") -> list[Branch]:
    """Continue the zeros of ``scans`` (one per value of ``along``) into branches."""
    key = width_order if along == "W" else (lambda s: s.Ca)
    scans = sorted(scans, key=key)
    branches: list[Branch] = []
    current: dict[int, int] = {}  # zero index in the previous scan -> branch id
    prev: list[Zero] = []
    for s in scans:
        p = key(s)
        matched = dict((j, i) for i, j in _align(prev, s.zeros))
        nxt = {}
        for j, z in enumerate(s.zeros):
            if j in matched and matched[j] in current:
                bid = current[matched[j]]
            else:
                bid = len(branches)
                branches.append(Branch(bid, z.stable, [], along))
            branches[bid].points.append((p, z.delta_x, z.error))
            nxt[j] = bid
        current, prev = nxt, s.zeros
    return branches


def width_order(s: WidthScan) -> float:
    """The scan's W as a sort key: unbounded flow (``W = None``) sorts last."""
    return math.inf if s.W is None else s.W
