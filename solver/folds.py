"""Saddle-node folds of the branches of :mod:`solver.branches`: where a stable and an unstable
stationary interdistance meet and vanish as W changes (the paper's fold, W ≈ 12–14 at Ca = 10).

:func:`fold_brackets` finds, between two scanned widths, an adjacent stable–unstable pair of zeros
that exists at one width and not at the next; :func:`locate_fold` narrows the fold to its W by
following the depth of that pair (the extremum of ΔU between its zeros) to zero.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from . import branches
from .analysis import refine_zero
from .branches import (
    SCAN_ATOL,
    SCAN_DX_MAX,
    SCAN_DX_MIN,
    SCAN_T_MAX,
    Branch,
    WidthScan,
    Zero,
    width_order,
)

FOLD_LEVELS = 4
"""Widths evaluated inside a fold's bracket, beyond its two ends (see :func:`locate_fold`)."""

@dataclass
class Fold:
    """A saddle-node: the stable branch ``stable_branch`` and the unstable ``unstable_branch``
    meet at ``W`` ± ``W_error``, near ``delta_x`` ± ``delta_x_error``; ``side`` tells on which
    side of it the pair of zeros exists ("below": for W < fold W)."""

    W: float
    W_error: float
    delta_x: float
    delta_x_error: float
    stable_branch: int
    unstable_branch: int
    side: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict) -> Fold:
        return cls(**d)


@dataclass
class FoldBracket:
    """An adjacent stable–unstable pair present at ``W_pair`` and gone at ``W_none``."""

    W_pair: float
    W_none: float
    zeros: tuple[Zero, Zero]
    stable_branch: int
    unstable_branch: int


def fold_brackets(scans: list[WidthScan], branches: list[Branch]) -> list[FoldBracket]:
    """Where a branch ends (or starts) between two scanned widths next to a branch of the
    opposite stability that ends (starts) there too: a saddle-node between them. Branches that
    end by leaving the scanned ΔX range are not folds."""
    scans = sorted((s for s in scans if s.W is not None), key=width_order)
    out = []
    ends: dict[float, list[tuple[str, Branch]]] = {}
    for b in branches:
        if b.along != "W":
            continue
        ends.setdefault(b.points[0][0], []).append(("start", b))
        ends.setdefault(b.points[-1][0], []).append(("end", b))
    widths = [width_order(s) for s in scans]
    for k, s in enumerate(scans):
        W = widths[k]
        for where in ("end", "start"):
            nb = k + 1 if where == "end" else k - 1
            if not 0 <= nb < len(scans):
                continue
            # the branches ending here, in order of their ΔX at this width
            here = [b for _, b in sorted(((_point_at(b, W)[1], b) for w, b in ends.get(W, [])
                                          if w == where), key=lambda xb: xb[0])]
            for b1, b2 in pairwise(here):
                z1, z2 = _zero_of(s, b1), _zero_of(s, b2)
                if b1.stable == b2.stable or not _adjacent(s, z1, z2):
                    continue
                far = max(z1.delta_x, z2.delta_x)
                if far > 0.8 * _scan_top(scans[nb]):
                    continue
                stable, unstable = (b1, b2) if b1.stable else (b2, b1)
                out.append(FoldBracket(W, widths[nb], (z1, z2), stable.id, unstable.id))
    return out


def _scan_top(s: WidthScan) -> float:
    return max((x.delta_x for x in s.samples), default=0.0)


def _point_at(b: Branch, p: float):
    return next(q for q in b.points if q[0] == p)


def _zero_of(s: WidthScan, b: Branch) -> Zero:
    x = _point_at(b, width_order(s))[1]
    return next(z for z in s.zeros if z.delta_x == x)


def _adjacent(s: WidthScan, z1: Zero, z2: Zero) -> bool:
    lo, hi = sorted((z1.delta_x, z2.delta_x))
    return not any(lo < z.delta_x < hi for z in s.zeros)


def locate_fold(scene, bracket: FoldBracket, levels: int = FOLD_LEVELS, atol: float = SCAN_ATOL,
                t_max: float = SCAN_T_MAX, evaluator=None, xatol_rel: float = 2e-3) -> Fold:
    """The saddle-node in ``bracket``: where the extremum of ΔU between the pair's two zeros (a
    minimum when the stable zero is the nearer, a maximum otherwise) passes through zero.

    The pair's *depth* at a width — that extremum, signed so that it is positive while the pair
    exists — is found by a bounded scalar minimisation over held pairs (a window around the pair's
    last position), and its zero in W by :func:`solver.analysis.refine_zero` from the bracket's
    two widths, with at most ``levels`` further widths. Unlike counting sign changes on a grid,
    this does not lose the pair where its two zeros are closer than the grid spacing.
    ``W_error`` is the final sign-changing bracket of the depth; the fold's ΔX is the extremum's
    position at the evaluated width nearest the fold, its error half the spread of the positions
    at the final bracket's ends (plus the minimiser's tolerance).
    """
    import scipy.optimize

    z1, z2 = sorted(bracket.zeros, key=lambda z: z.delta_x)
    sign = -1.0 if z1.stable else 1.0  # ΔU < 0 between a stable and the next unstable zero
    width = z2.delta_x - z1.delta_x
    lo, hi = max(SCAN_DX_MIN, z1.delta_x - 0.2 * width), z2.delta_x + 0.2 * width
    where: dict[float, float] = {}

    def depth(W: float) -> float:
        # looked up at call time: a test (or a caller) may replace branches.HeldCurve
        f = (evaluator or branches.HeldCurve)(scene.replace(W=W), atol, t_max)
        # cold start far away (an ellipse along the flow must fit), then warm steps inwards
        for x in np.geomspace(max(SCAN_DX_MAX, hi), hi, 4):
            f(x)
        r = scipy.optimize.minimize_scalar(lambda x: -sign * f(x), bounds=(lo, hi),
                                           method="bounded",
                                           options={"xatol": xatol_rel * lo, "maxiter": 30})
        where[W] = float(r.x)
        return float(-r.fun)

    d_pair, d_none = depth(bracket.W_pair), depth(bracket.W_none)
    if not (d_pair > 0 >= d_none):
        raise ValueError(f"no fold between W = {bracket.W_pair:g} (depth {d_pair:.3g}) and "
                         f"W = {bracket.W_none:g} (depth {d_none:.3g})")
    (wa, da), (wb, db) = sorted([(bracket.W_pair, d_pair), (bracket.W_none, d_none)])
    p = refine_zero(depth, wa, wb, da, db, xtol=(wb - wa) / 2 ** (levels + 1),
                    max_evals=levels)
    ends = [w for w, _ in p.samples if abs(w - p.delta_x) <= p.error + 1e-12]
    xs = [where[w] for w in ends] or [where[bracket.W_pair]]
    x_fold = where[min(where, key=lambda w: abs(w - p.delta_x))]
    side = "below" if bracket.W_pair < bracket.W_none else "above"
    return Fold(p.delta_x, p.error, x_fold, 0.5 * (max(xs) - min(xs)) + xatol_rel * lo,
                bracket.stable_branch, bracket.unstable_branch, side)
