"""Where a scene's particles start, and the geometry rules they must keep.

The functions take a :class:`~solver.scene.Scene` (its fields already checked one by one) and
build the lab-frame particles, raising :class:`~solver.fields.SceneError` when a rule breaks:

- every particle keeps a gap of at least ``GAP_IN_DS·ds`` (``ds = perimeter/N``) to each wall (its
  ``x2`` extent, measured on the 4× Fourier-refined contour, plus its offset): the channel
  kernel's image part is summed with the N-node trapezoid rule, whose error for a source ``g``
  from the wall is ``~exp(−4π g/ds)``, ``≈ 1e-11`` at ``g = 2 ds``;
- every two particles are at least ``2·max(ds_i, ds_j)`` apart (closest points of the refined
  contours) and neither lies inside the other;
- a contour encloses area π and is centred on its frame's origin; ``symmetric=True`` needs
  centred, mirror-symmetric particles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy.spatial import cKDTree

from .curve import Curve, fourier_resample
from .fields import SceneError
from .greens import is_unbounded

if TYPE_CHECKING:
    from .scene import Scene

__all__ = ["GAP_IN_DS", "AREA_RTOL", "CENTRE_TOL", "SYMMETRY_TOL", "Particle", "offsets",
           "centres", "shapes", "particles", "mirror_symmetric"]

GAP_IN_DS = 2.0
"""Smallest gap, in mean node spacings ``ds = perimeter/N``, to a wall and between particles."""
AREA_RTOL = 1e-6
"""A contour's area (after resampling to ``N`` nodes) must be ``π`` to this relative tolerance."""
CENTRE_TOL = 1e-6
"""A contour's area centroid must lie within this distance (in R) of its frame's origin."""
SYMMETRY_TOL = 1e-6
"""With ``symmetric=True`` a contour's nodes must map onto its nodes under ``x2 → −x2`` to this
distance (in R)."""
_REFINE = 4  # contours are Fourier-refined by this factor to measure extents and distances


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Crossing-number test: which ``points`` (P, 2) lie inside the closed polygon ``poly``."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    straddle = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (straddle & (x < xc)).sum(axis=1) % 2 == 1


@dataclass(frozen=True)
class Particle:
    """A particle at its initial place, with what the geometry rules measure on it."""

    curve: Curve  # lab frame, N nodes
    fine: np.ndarray  # the refined nodes (REFINE·N, 2)
    ds: float  # mean node spacing perimeter/N
    lo: np.ndarray  # bounding box of fine
    hi: np.ndarray


def offsets(scene: Scene) -> list[float]:
    """Each particle's initial x2 (``x2_offset``, or all 0 when it is empty)."""
    n, off = scene.n_particles, scene.x2_offset
    if len(off) not in (0, n):
        raise SceneError(f"x2_offset has {len(off)} entries for n_particles={n}: give one per "
                         "particle, or none (all centred)")
    return list(off) if off else [0.0] * n


def centres(scene: Scene) -> np.ndarray:
    """Initial area centroids (n, 2) in R; row 0 is the leading particle (largest x1)."""
    n, dx0 = scene.n_particles, scene.dx0
    x1 = (np.arange(n - 1, -1, -1, dtype=float) - 0.5 * (n - 1)) * dx0
    return np.column_stack((x1, offsets(scene)))


def shapes(scene: Scene) -> list[Curve]:
    """Each particle's initial shape in its own frame (area centroid at the origin)."""
    n, N = scene.n_particles, scene.N
    if scene.shape == "ellipse":
        return [Curve.ellipse_with_reduced_area(scene.nu, N, area=math.pi)] * n
    if scene.shape == "circle":
        return [Curve.circle(1.0, N)] * n
    cs = scene.contours
    if len(cs) not in (1, n):
        raise SceneError(f"shape='contour' needs 1 contour or n_particles={n}, got "
                         f"{len(cs)} contours")
    out = []
    for i, c in enumerate(cs):
        try:
            curve = Curve(c).resample(N)
        except ValueError as e:
            raise SceneError(f"contours[{i}]: {e}") from None
        rel = abs(curve.area - math.pi) / math.pi
        if rel > AREA_RTOL:
            raise SceneError(
                f"contours[{i}] encloses area {curve.area!r} (resampled to N={N} nodes): it "
                f"must be π = {math.pi!r} to {AREA_RTOL:g} relative (off by {rel:.3g}); "
                "scale it by sqrt(π/area), or raise N if resampling lost area")
        g = curve.centroid
        if float(np.hypot(*g)) > CENTRE_TOL:
            raise SceneError(
                f"contours[{i}] has its area centroid at {g.tolist()}, not within "
                f"{CENTRE_TOL:g} R of the origin of its frame: subtract the centroid")
        out.append(curve.translated(-g))
    return out * n if len(out) == 1 else out


def particles(scene: Scene) -> list[Particle]:
    """Build the lab-frame particles and check the geometry rules on them."""
    own = shapes(scene)
    parts = []
    for shape, c in zip(own, centres(scene), strict=True):
        curve = shape.translated(c)
        fine = fourier_resample(curve.nodes, _REFINE * curve.N, axis=0)
        parts.append(Particle(curve, fine, curve.perimeter / curve.N,
                               fine.min(axis=0), fine.max(axis=0)))
    if scene.symmetric is True:
        check_symmetric(scene, own)
    if not is_unbounded(scene.W):
        check_walls(scene, parts, cast(float, scene.W))
    check_neighbours(scene, parts)
    return parts


def mirror_symmetric(scene: Scene) -> bool:
    """Whether a run of this scene enforces the mirror symmetry (``symmetric``, with 'auto'
    resolved: True when every particle is centred and mirror-symmetric)."""
    if scene.symmetric != "auto":
        return bool(scene.symmetric)
    try:
        check_symmetric(scene, shapes(scene))
    except SceneError:
        return False
    return True


def check_symmetric(scene: Scene, shapes: list[Curve]) -> None:
    """``symmetric=True``: every particle centred on x2 = 0 and mirror-symmetric."""
    off = offsets(scene)
    for i, o in enumerate(off):
        if o != 0.0:
            raise SceneError(f"symmetric=True needs every particle centred on x2 = 0, but "
                             f"x2_offset[{i}]={o!r}")
    for i, s in enumerate(shapes):
        mirrored = s.nodes * np.array([1.0, -1.0])
        d = float(cKDTree(s.nodes).query(mirrored)[0].max())
        if d > SYMMETRY_TOL:
            raise SceneError(
                f"symmetric=True needs mirror-symmetric shapes, but particle {i}'s nodes "
                f"reflected by x2 → −x2 miss its nodes by up to {d:.3g} R (limit "
                f"{SYMMETRY_TOL:g} R)")


def check_walls(scene: Scene, parts: list[Particle], W: float) -> None:
    """Every particle fits between the walls ``x2 = ±W/2`` with a gap of ``GAP_IN_DS·ds``."""
    half = 0.5 * W
    off = offsets(scene)
    for i, p in enumerate(parts):
        gap = GAP_IN_DS * p.ds
        lo, hi = float(p.lo[1]), float(p.hi[1])
        height = hi - lo
        need = height + 2.0 * gap
        if W < need:
            raise SceneError(
                f"W={W!r} is too narrow for particle {i}: its height (x2 extent) is "
                f"{height:.6g} R and it needs a gap of {GAP_IN_DS:g} ds = {gap:.6g} R to "
                f"each wall (ds = perimeter/N = {p.ds:.6g} R), so W >= {need:.6g} is needed "
                "(a larger N shrinks ds)")
        if hi + gap > half or lo - gap < -half:
            o = off[i]
            # offsets that keep both gaps: lo − o − gap ≥ −W/2 and hi − o + gap ≤ W/2
            omin, omax = -half + gap - (lo - o), half - gap - (hi - o)
            wall = "+" if hi + gap > half else "−"
            g_now = half - hi if wall == "+" else lo + half
            raise SceneError(
                f"particle {i} at x2_offset={o!r} comes within {g_now:.6g} R of the wall "
                f"x2 = {wall}{half:g} (W={W!r}); it needs a gap of {GAP_IN_DS:g} ds = "
                f"{gap:.6g} R, so its x2_offset must lie in [{omin:.6g}, {omax:.6g}]")


def check_neighbours(scene: Scene, parts: list[Particle]) -> None:
    """Every two particles keep ``GAP_IN_DS·max(ds)`` apart and neither is inside the other."""
    n = len(parts)
    for i in range(n):
        for j in range(i + 1, n):
            a, b = parts[i], parts[j]
            gap = GAP_IN_DS * max(a.ds, b.ds)
            if np.any(a.lo > b.hi + gap) or np.any(b.lo > a.hi + gap):
                continue
            # a sufficient dx0: the x1 projections (leader a right of b) gap by 2 ds
            x1_gap = float(a.lo[0] - b.hi[0])
            enough = scene.dx0 + (gap - x1_gap) / (j - i)
            hint = (f"increase dx0 (now {scene.dx0!r}; dx0 >= {enough:.6g} is enough) or "
                    "the x2 offsets, or raise N")
            if _inside(a.fine, b.fine).any() or _inside(b.fine, a.fine).any():
                raise SceneError(f"particles {i} and {j} overlap at dx0={scene.dx0!r}: {hint}")
            d = float(cKDTree(b.fine).query(a.fine)[0].min())
            if d < gap:
                raise SceneError(
                    f"particles {i} and {j} are {d:.6g} R apart at dx0={scene.dx0!r}, less "
                    f"than {GAP_IN_DS:g} ds = {gap:.6g} R (ds = perimeter/N): {hint}")
