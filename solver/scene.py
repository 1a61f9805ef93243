"""The full, validated, JSON-serialisable description of a run: :class:`Scene`.

A scene is everything a run needs and nothing it produces: the particles (kind, number, initial
shape and positions), the channel (width ``W`` or unbounded), the flow strength ``Ca``, the
discretisation (``N`` nodes per particle, the time scheme and its tolerances) and the output times.
Units are physics.md's: lengths in ``R`` (every particle encloses area ``π``), times in ``τc``.

Contents
--------
- :class:`Scene` (a ``param.Parameterized``: the explorer turns its parameters into widgets),
  :class:`SceneError` (a ``ValueError``), the constants that name the valid choices and limits;
- :meth:`Scene.to_json` / :meth:`Scene.from_json` (and ``to_dict`` / ``from_dict``): an exact round
  trip, ``"version": 1``, unknown keys refused;
- :meth:`Scene.initial_curves`: the lab-frame :class:`~solver.curve.Curve` of every particle;
- :meth:`Scene.presets`: the paper's scenes (physics.md's table);
- :func:`physical_units`: conversion to red-blood-cell units (display only).

Validity is an invariant
------------------------
A ``Scene`` is validated when it is built (constructor, ``from_dict``/``from_json``) and after every
parameter change: a value that is wrong by itself (``Ca = -1``, ``N = 63``, an unknown ``kind``) is
refused before it is stored; a change that breaks a rule linking several parameters (``W`` too
narrow for the particle, overlapping particles, ``dt_min > dt_max``) is undone and refused. Either
way :class:`SceneError` says which value broke which limit. Change linked parameters together with
:meth:`Scene.update` (atomic) or ``scene.param.update(...)`` (batched; undone as a whole if the
result is invalid). Lists (``x2_offset``, ``contours``) must be replaced, not edited in place;
:meth:`initial_curves` re-validates anyway, so an edited-in-place invalid scene still cannot run.

Geometry rules (``ds`` is a particle's mean node spacing ``perimeter/N``)
-----------------------------------------------------------------------
- every particle keeps a gap of at least ``2 ds`` to each wall (its ``x2`` extent, measured on the
  4× Fourier-refined contour, plus its offset): the channel kernel's image part is summed with the
  N-node trapezoid rule, whose error for a source ``g`` from the wall is ``~exp(−4π g/ds)``,
  ``≈ 1e-11`` at ``g = 2 ds``;
- every two particles are at least ``2·max(ds_i, ds_j)`` apart (closest points of the refined
  contours) and neither lies inside the other.
"""
from __future__ import annotations

import difflib
import json
import math
import numbers
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import param
from scipy.spatial import cKDTree

from .curve import Curve, ellipse_axes_for_reduced_area, fourier_resample

__all__ = [
    "Scene",
    "SceneError",
    "PhysicalUnits",
    "physical_units",
    "SCENE_VERSION",
    "FIELDS",
    "KINDS",
    "SHAPES",
    "SCHEMES",
    "MIN_NODES",
    "MAX_NODES",
    "MAX_PARTICLES",
    "GAP_IN_DS",
    "AREA_RTOL",
    "CENTRE_TOL",
    "SYMMETRY_TOL",
    "MIN_KERNEL_TOL",
]

SCENE_VERSION = 1
"""The ``"version"`` written by :meth:`Scene.to_dict`; ``from_dict`` refuses any other."""
KINDS = ("vesicle", "drop")
SHAPES = ("ellipse", "circle", "contour")
SCHEMES = ("implicit", "paper")
MIN_NODES = 16
"""Smallest ``N`` (nodes per particle); ``N`` must also be even (the spectral quadratures)."""
MAX_NODES = 4096
"""Largest ``N``: far beyond any run on these machines, and keeps validation instantaneous."""
MAX_PARTICLES = 32
GAP_IN_DS = 2.0
"""Smallest gap, in mean node spacings ``ds = perimeter/N``, to a wall and between particles."""
VESICLE_NU_MAX = 0.99
"""Largest reduced area of a vesicle's initial ellipse: an inextensible membrane enclosing nearly
a circle's area cannot deform, and the tension that holds it is then undetermined (the implicit
step's matrix becomes singular: rcond 1e-16 at ν = 1)."""
AREA_RTOL = 1e-6
"""A contour's area (after resampling to ``N`` nodes) must be ``π`` to this relative tolerance."""
CENTRE_TOL = 1e-6
"""A contour's area centroid must lie within this distance (in R) of its frame's origin."""
SYMMETRY_TOL = 1e-6
"""With ``symmetric=True`` a contour's nodes must map onto its nodes under ``x2 → −x2`` to this
distance (in R)."""
MIN_KERNEL_TOL = 1e-16
"""Smallest channel-kernel cut-off tolerance (``solver.greens.decay_cutoff`` refuses less)."""
_REFINE = 4  # contours are Fourier-refined by this factor to measure extents and distances


class SceneError(ValueError):
    """An invalid scene; the message names the offending value and the limit it breaks."""


# --- single-value checks ----------------------------------------------------------------------
# Each returns the normalised value or raises SceneError. They run before a value is stored.


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _real(name: str, v, *, allow_none: bool = False) -> float | None:
    if v is None and allow_none:
        return None
    if not _is_real(v):
        none = " or None" if allow_none else ""
        raise SceneError(f"{name}={v!r} must be a real number{none}")
    v = float(v)
    if not math.isfinite(v):
        raise SceneError(f"{name}={v!r} must be a finite number")
    return v


def _positive(name: str, v, what: str, *, allow_none: bool = False) -> float | None:
    v = _real(name, v, allow_none=allow_none)
    if v is not None and not v > 0.0:
        raise SceneError(f"{name}={v!r} must be > 0 ({what})")
    return v


def _integer(name: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise SceneError(f"{name}={v!r} must be an integer")
    return int(v)


def _choice(name: str, v, valid: tuple[str, ...]) -> str:
    if not isinstance(v, str) or v not in valid:
        raise SceneError(f"{name}={v!r} is not one of the valid values "
                         f"{', '.join(map(repr, valid))}")
    return v


def _check_kind(v):
    return _choice("kind", v, KINDS)


def _check_shape(v):
    return _choice("shape", v, SHAPES)


def _check_scheme(v):
    return _choice("scheme", v, SCHEMES)


def _check_W(v):
    if v is None or (isinstance(v, str) and v.strip().lower() in ("inf", "+inf", "infinity")):
        return None
    if _is_real(v) and float(v) == math.inf:
        return None
    return _positive("W", v, "channel width in R; None or inf for unbounded flow")


def _check_Ca(v):
    return _positive("Ca", v, "the capillary number")


def _check_nu(v):
    v = _real("nu", v)
    if not 0.0 < v <= 1.0:
        raise SceneError(f"nu={v!r} must lie in (0, 1] (reduced area 4π·area/perimeter²)")
    return v


def _check_n_particles(v):
    v = _integer("n_particles", v)
    if not 1 <= v <= MAX_PARTICLES:
        raise SceneError(f"n_particles={v} must lie in [1, {MAX_PARTICLES}]")
    return v


def _check_dx0(v):
    return _positive("dx0", v, "distance in R between consecutive centres; particle 1 leads")


def _check_x2_offset(v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"x2_offset={v!r} must be a list of numbers (one per particle, or empty)")
    return [_real(f"x2_offset[{i}]", x) for i, x in enumerate(v)]


def _check_contours(v):
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"contours must be a list of (M, 2) arrays, got {type(v).__name__}")
    out = []
    for i, c in enumerate(v):
        try:
            a = np.array(c, dtype=float)
        except (TypeError, ValueError) as e:
            raise SceneError(f"contours[{i}] is not an (M, 2) array of numbers: {e}") from None
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 8:
            raise SceneError(f"contours[{i}] has shape {a.shape}: it must be (M, 2) with M >= 8")
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            raise SceneError(
                f"contours[{i}] node {int(bad[0])} = {a[bad[0]].tolist()} is not finite"
            )
        a.flags.writeable = False
        out.append(a)
    return out


def _check_N(v):
    v = _integer("N", v)
    if v < MIN_NODES:
        raise SceneError(f"N={v} nodes per particle is too few: N >= {MIN_NODES}")
    if v > MAX_NODES:
        raise SceneError(f"N={v} nodes per particle is too many: N <= {MAX_NODES}")
    if v % 2:
        raise SceneError(f"N={v} must be even (the spectral quadratures want even N); "
                         f"use N={v + 1}")
    return v


def _check_dt(v):
    return _positive("dt", v, "fixed time step in τc; None = adaptive", allow_none=True)


def _check_dt_min(v):
    return _positive("dt_min", v, "smallest adaptive step in τc")


def _check_dt_max(v):
    return _positive("dt_max", v, "largest adaptive step in τc")


def _check_tol(v):
    v = _real("tol", v)
    if not 0.0 < v < 1.0:
        raise SceneError(f"tol={v!r} must lie in (0, 1) (local error tolerance of the adaptive "
                         "step)")
    return v


def _check_t_end(v):
    return _positive("t_end", v, "end time in τc")


def _check_output_dt(v):
    return _positive("output_dt", v, "time between saved frames in τc")


def _check_kernel_tol(v):
    v = _real("kernel_tol", v)
    if not MIN_KERNEL_TOL <= v < 1.0:
        raise SceneError(f"kernel_tol={v!r} must lie in [{MIN_KERNEL_TOL:g}, 1) (channel kernel "
                         "decay cut-off tolerance)")
    return v


def _check_symmetric(v):
    if isinstance(v, str) and v == "auto":
        return v
    if not isinstance(v, (bool, np.bool_)):
        raise SceneError(f"symmetric={v!r} must be true, false or 'auto'")
    return bool(v)


_CHECKS = {
    "kind": _check_kind,
    "W": _check_W,
    "Ca": _check_Ca,
    "nu": _check_nu,
    "n_particles": _check_n_particles,
    "dx0": _check_dx0,
    "x2_offset": _check_x2_offset,
    "shape": _check_shape,
    "contours": _check_contours,
    "N": _check_N,
    "scheme": _check_scheme,
    "dt": _check_dt,
    "dt_min": _check_dt_min,
    "dt_max": _check_dt_max,
    "tol": _check_tol,
    "t_end": _check_t_end,
    "output_dt": _check_output_dt,
    "kernel_tol": _check_kernel_tol,
    "symmetric": _check_symmetric,
}
FIELDS = tuple(_CHECKS)
"""The scene's parameters, in the order ``to_dict`` writes them (after ``"version"``)."""


# --- geometry helpers -------------------------------------------------------------------------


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
class _Particle:
    curve: Curve  # lab frame, N nodes
    fine: np.ndarray  # the refined nodes (REFINE·N, 2)
    ds: float  # mean node spacing perimeter/N
    lo: np.ndarray  # bounding box of fine
    hi: np.ndarray


# --- the scene --------------------------------------------------------------------------------


class Scene(param.Parameterized):
    """Everything a run needs: particles, channel, flow, discretisation, time stepping, output.

    Build with keywords (``Scene(W=13.0, dx0=10.0)``), from JSON (:meth:`from_json`) or from a
    preset (:meth:`presets`). Always valid (see the module docstring); compare two scenes by
    their :meth:`to_dict`.
    """

    kind = param.Selector(
        default="vesicle", objects=list(KINDS),
        doc="Particle kind: 'vesicle' (inextensible membrane, bending rigidity) or 'drop' (line "
            "tension). Default 'vesicle'.")
    W = param.Number(
        default=20.0, allow_None=True, bounds=(0.0, None), inclusive_bounds=(False, True),
        softbounds=(1.5, 40.0), step=0.25,
        doc="Channel width, walls at x2 = ±W/2, in R. None = unbounded flow (written 'inf' in "
            "JSON). Default 20.0. Must fit each particle's height plus 2 ds on each side.")
    Ca = param.Number(
        default=10.0, bounds=(0.0, None), inclusive_bounds=(False, True), softbounds=(0.1, 100.0),
        doc="Capillary number (dimensionless, physics.md: u∞ = Ca (W²/4 − x2²) e1 in R/τc), "
            "> 0. Default 10.0 (the paper's vesicles; its drops use 0.3).")
    nu = param.Number(
        default=0.65, bounds=(0.0, 1.0), inclusive_bounds=(False, True), step=0.01,
        doc="Reduced area 4π·area/perimeter² (dimensionless) of the initial ellipse, in (0, 1]. "
            "Default 0.65. Fixes vesicles' perimeter; drops only take their initial shape from "
            "it; ignored for shape 'circle' and 'contour'.")
    n_particles = param.Integer(
        default=2, bounds=(1, MAX_PARTICLES),
        doc=f"Number of particles (dimensionless), 1 to {MAX_PARTICLES}. Default 2.")
    dx0 = param.Number(
        default=4.0, bounds=(0.0, None), inclusive_bounds=(False, True), softbounds=(1.0, 40.0),
        step=0.1,
        doc="Initial distance between consecutive centres along x1 (ΔX_init), in R, > 0. "
            "Default 4.0. Particle 1 (index 0) leads: centre i at x1 = (n−1−i)·dx0 − mean.")
    x2_offset = param.List(
        default=[], item_type=float,
        doc="Initial x2 of each particle's centre, in R: one per particle, or empty = all 0 "
            "(centred). Default [].")
    shape = param.Selector(
        default="ellipse", objects=list(SHAPES),
        doc="Initial shape: 'ellipse' (major axis along the flow, area π, reduced area nu), "
            "'circle' (radius 1 R) or 'contour' (the arrays in `contours`). Default 'ellipse'.")
    contours = param.List(
        default=[], item_type=np.ndarray, precedence=-1,
        doc="Initial shapes for shape='contour': (M, 2) arrays in R in each particle's own frame "
            "(area centroid at 0, area π to 1e-6 relative, counter-clockwise), one per particle "
            "or one for all; resampled to N nodes. Default []. Ignored for other shapes.")
    N = param.Integer(
        default=64, bounds=(MIN_NODES, MAX_NODES), softbounds=(16, 256), step=2,
        doc=f"Nodes per particle (dimensionless), even, >= {MIN_NODES}. Default 64 (the paper: "
            "120).")
    scheme = param.Selector(
        default="implicit", objects=list(SCHEMES),
        doc="Time scheme: 'implicit' (semi-implicit spectral; adaptive step doubling with "
            "Richardson extrapolation, second order; a fixed dt gives the same second-order "
            "step) or 'paper' (the paper's explicit baseline, physics.md). Default 'implicit'.")
    dt = param.Number(
        default=None, allow_None=True, bounds=(0.0, None), inclusive_bounds=(False, True),
        doc="Fixed time step in τc, > 0; None = adaptive (dt_min, dt_max, tol). Default None.")
    dt_min = param.Number(
        default=1e-6, bounds=(0.0, None), inclusive_bounds=(False, True),
        doc="Smallest adaptive time step in τc, > 0 and <= dt_max. Default 1e-6.")
    dt_max = param.Number(
        default=0.5, bounds=(0.0, None), inclusive_bounds=(False, True),
        doc="Largest adaptive time step in τc, > 0 and >= dt_min. Default 0.5.")
    tol = param.Number(
        default=1e-4, bounds=(0.0, 1.0), inclusive_bounds=(False, False),
        doc="Local error tolerance of the adaptive step (dimensionless), in (0, 1). Default 1e-4.")
    t_end = param.Number(
        default=100.0, bounds=(0.0, None), inclusive_bounds=(False, True),
        softbounds=(1.0, 25000.0),
        doc="End time in τc, > 0. Default 100.0 (the paper's 10⁶ steps of 1e-4).")
    output_dt = param.Number(
        default=0.5, bounds=(0.0, None), inclusive_bounds=(False, True),
        doc="Time between saved frames in τc, > 0. Default 0.5.")
    kernel_tol = param.Number(
        default=1e-12, bounds=(MIN_KERNEL_TOL, 1.0), inclusive_bounds=(True, False),
        doc="Channel kernel's decay cut-off tolerance (dimensionless, |G| below it is dropped), "
            f"in [{MIN_KERNEL_TOL:g}, 1). Default 1e-12.")
    symmetric = param.Selector(
        default="auto", objects=["auto", True, False],
        doc="Mirror symmetry x2 → −x2: True enforces it (needs centred, mirror-symmetric "
            "particles) and halves the step's work (solver.mirror); False lets it break "
            "(centred pairs at W = 2 turn into tank-treading slippers within ~10 τc); 'auto' "
            "enforces it when the initial scene has it — the paper's parachute regime "
            "(physics.md: slippers excluded). Default 'auto'.")

    def __init__(self, **params):
        object.__setattr__(self, "_scene_quiet", False)
        super().__init__(**params)
        self.validate()
        self.param.watch(self._revalidate, list(FIELDS))

    # -- validation ----------------------------------------------------------------------------

    def __setattr__(self, name, value):
        check = _CHECKS.get(name)
        if check is not None:
            try:
                value = check(value)
            except SceneError:
                self._undo_pending()
                raise
        super().__setattr__(name, value)

    def _undo_pending(self) -> None:
        """Undo the values a batched update (``param.update``) stored before one was refused.

        Param stores a batch's values one by one and queues their events; when one is refused
        the earlier ones would stay, unchecked. Restore their old values (the first old value
        of each name) and drop the queue, so the batch fails as a whole.
        """
        params = self.__dict__.get("_param__private")
        if params is None:  # still inside param's own __init__: nothing to undo
            return
        events = [e for e in self.param._events if e.what == "value" and e.name in _CHECKS]
        if not events:
            return
        old = {}
        for e in events:
            old.setdefault(e.name, e.old)
        with self._quiet():
            for k, v in old.items():
                super().__setattr__(k, v)
        self.param._events = []
        self.param._state_watchers = []

    @contextmanager
    def _quiet(self):
        object.__setattr__(self, "_scene_quiet", True)
        try:
            yield
        finally:
            object.__setattr__(self, "_scene_quiet", False)

    def _revalidate(self, *events):
        if self._scene_quiet:
            return
        try:
            self.validate()
        except SceneError:
            with self._quiet():
                self.param.update({e.name: e.old for e in events})
            raise

    def validate(self) -> None:
        """Raise :class:`SceneError` unless this scene can be run (see the module docstring)."""
        for name, check in _CHECKS.items():
            check(getattr(self, name))
        if self.dt_min > self.dt_max:
            raise SceneError(f"dt_min={self.dt_min!r} must not exceed dt_max={self.dt_max!r} "
                             "(the adaptive step's range, in τc)")
        if self.kind == "vesicle" and self.shape != "contour" and (
                self.shape == "circle" or self.nu > VESICLE_NU_MAX):
            what = "shape='circle'" if self.shape == "circle" else f"nu={self.nu!r}"
            raise SceneError(f"{what} cannot be a vesicle: reduced area {VESICLE_NU_MAX} at most "
                             "(an inextensible membrane around a circle's area cannot deform and "
                             "its tension is undetermined); use a drop for a circle")
        self._particles()

    def _offsets(self) -> list[float]:
        n, off = self.n_particles, self.x2_offset
        if len(off) not in (0, n):
            raise SceneError(f"x2_offset has {len(off)} entries for n_particles={n}: give one per "
                             "particle, or none (all centred)")
        return list(off) if off else [0.0] * n

    def centres(self) -> np.ndarray:
        """Initial area centroids (n, 2) in R; row 0 is the leading particle (largest x1)."""
        n, dx0 = self.n_particles, self.dx0
        x1 = (np.arange(n - 1, -1, -1, dtype=float) - 0.5 * (n - 1)) * dx0
        return np.column_stack((x1, self._offsets()))

    def _shapes(self) -> list[Curve]:
        """Each particle's initial shape in its own frame (area centroid at the origin)."""
        n, N = self.n_particles, self.N
        if self.shape == "ellipse":
            return [Curve.ellipse_with_reduced_area(self.nu, N, area=math.pi)] * n
        if self.shape == "circle":
            return [Curve.circle(1.0, N)] * n
        cs = self.contours
        if len(cs) not in (1, n):
            raise SceneError(f"shape='contour' needs 1 contour or n_particles={n}, got "
                             f"{len(cs)} contours")
        shapes = []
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
            shapes.append(curve.translated(-g))
        return shapes * n if len(shapes) == 1 else shapes

    def _particles(self) -> list[_Particle]:
        """Build the lab-frame particles and check the geometry rules on them."""
        shapes = self._shapes()
        centres = self.centres()
        parts = []
        for shape, c in zip(shapes, centres):
            curve = shape.translated(c)
            fine = fourier_resample(curve.nodes, _REFINE * curve.N, axis=0)
            parts.append(_Particle(curve, fine, curve.perimeter / curve.N,
                                   fine.min(axis=0), fine.max(axis=0)))
        if self.symmetric is True:
            self._check_symmetric(shapes)
        if self.W is not None:
            self._check_walls(parts)
        self._check_neighbours(parts)
        return parts

    def mirror_symmetric(self) -> bool:
        """Whether a run of this scene enforces the mirror symmetry (``symmetric``, with 'auto'
        resolved: True when every particle is centred and mirror-symmetric)."""
        if self.symmetric != "auto":
            return bool(self.symmetric)
        try:
            self._check_symmetric(self._shapes())
        except SceneError:
            return False
        return True

    def _check_symmetric(self, shapes: list[Curve]) -> None:
        off = self._offsets()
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

    def _check_walls(self, parts: list[_Particle]) -> None:
        W, half = self.W, 0.5 * self.W
        off = self._offsets()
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

    def _check_neighbours(self, parts: list[_Particle]) -> None:
        n = len(parts)
        for i in range(n):
            for j in range(i + 1, n):
                a, b = parts[i], parts[j]
                gap = GAP_IN_DS * max(a.ds, b.ds)
                if np.any(a.lo > b.hi + gap) or np.any(b.lo > a.hi + gap):
                    continue
                # a sufficient dx0: the x1 projections (leader a right of b) gap by 2 ds
                x1_gap = float(a.lo[0] - b.hi[0])
                enough = self.dx0 + (gap - x1_gap) / (j - i)
                hint = (f"increase dx0 (now {self.dx0!r}; dx0 >= {enough:.6g} is enough) or "
                        "the x2 offsets, or raise N")
                if _inside(a.fine, b.fine).any() or _inside(b.fine, a.fine).any():
                    raise SceneError(f"particles {i} and {j} overlap at dx0={self.dx0!r}: {hint}")
                d = float(cKDTree(b.fine).query(a.fine)[0].min())
                if d < gap:
                    raise SceneError(
                        f"particles {i} and {j} are {d:.6g} R apart at dx0={self.dx0!r}, less "
                        f"than {GAP_IN_DS:g} ds = {gap:.6g} R (ds = perimeter/N): {hint}")

    # -- changes -------------------------------------------------------------------------------

    def update(self, **changes) -> Scene:
        """Apply ``changes`` atomically (validated together first); returns ``self``."""
        d = self.to_dict()
        d.update(changes)
        new = Scene.from_dict(d)
        with self._quiet():
            self.param.update({k: getattr(new, k) for k in changes})
        return self

    def replace(self, **changes) -> Scene:
        """A new scene: this one with ``changes`` (like ``dataclasses.replace``)."""
        d = self.to_dict()
        d.update(changes)
        return Scene.from_dict(d)

    def copy(self) -> Scene:
        return Scene.from_dict(self.to_dict())

    # -- serialisation -------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Plain JSON-ready data: ``W=None`` as ``"inf"``, contours as nested lists of floats."""
        d = {"version": SCENE_VERSION}
        for k in FIELDS:
            v = getattr(self, k)
            if k == "W" and v is None:
                v = "inf"
            elif k == "x2_offset":
                v = [float(x) for x in v]
            elif k == "contours":
                v = [np.asarray(c, dtype=float).tolist() for c in v]
            d[k] = v
        return d

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        """The scene ``data`` describes; missing keys take their defaults, unknown keys are
        refused, ``W`` may be ``"inf"``, ``null`` or ``Infinity`` for unbounded flow."""
        if not isinstance(data, dict):
            raise SceneError(f"a scene must be a JSON object, got {type(data).__name__}")
        data = dict(data)
        version = data.pop("version", SCENE_VERSION)
        if isinstance(version, bool) or version != SCENE_VERSION:
            raise SceneError(f"scene version={version!r} is not supported (this code reads "
                             f"version {SCENE_VERSION})")
        unknown = [k for k in data if k not in _CHECKS]
        if unknown:
            k = unknown[0]
            close = difflib.get_close_matches(str(k), FIELDS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SceneError(f"unknown scene key {k!r}{hint}; valid keys: version, "
                             f"{', '.join(FIELDS)}")
        return cls(**data)

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> Scene:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise SceneError(f"scene JSON does not parse: {e}") from None
        return cls.from_dict(data)

    # -- what a run starts from ----------------------------------------------------------------

    def initial_curves(self, equal_arclength: bool = False) -> list[Curve]:
        """The particles' initial contours in the lab frame, leading particle first.

        Counter-clockwise, ``N`` nodes each, area centroids at :meth:`centres`. Ellipses and
        circles are sampled at equispaced ellipse parameters (area exact to rounding);
        ``equal_arclength=True`` moves the nodes to equal arclength spacing
        (:meth:`Curve.redistribute`: same shape to the interpolant's accuracy).
        """
        self.validate()  # lists edited in place are not seen by the watchers
        curves = [p.curve for p in self._particles()]
        if equal_arclength:
            curves = [c.redistribute() for c in curves]
        return curves

    # -- the paper's scenes --------------------------------------------------------------------

    @classmethod
    def presets(cls) -> dict[str, Scene]:
        """The paper's scenes (physics.md's table), with N = 64 (the paper: 120), Ca = 10.

        Choices where the paper gives no number: ``dx0 = 4`` unless stated, ``t_end`` the time
        the paper quotes a result at (else 100 τc), drops in ``W = 6``. The paper's
        ``ΔX_init = 2.2`` at ``W = 13`` cannot start from ellipses along the flow (2a = 3.51
        > 2.2: they would overlap); that preset starts from the same ellipse turned across the
        flow (a contour).
        """
        a, b = ellipse_axes_for_reduced_area(0.65)
        across = Curve.ellipse(b, a, 64).nodes  # semi-axis a along x2
        specs = {
            "accuracy W=2": dict(W=2.0),
            "W=20": dict(W=20.0),
            "unbounded": dict(W=None),
            "W=13 short branch": dict(W=13.0, dx0=2.2, shape="contour", contours=[across]),
            "W=13 long branch": dict(W=13.0, dx0=10.0, t_end=25000.0, output_dt=10.0),
            "W=3": dict(W=3.0, dx0=3.9),
            "W=6": dict(W=6.0, t_end=7000.0, output_dt=5.0),
            "W=15.25": dict(W=15.25, dx0=10.0, t_end=120.0),
            "drops Ca=0.3": dict(kind="drop", W=6.0, Ca=0.3),
        }
        base = dict(kind="vesicle", Ca=10.0, nu=0.65, n_particles=2, N=64)
        return {name: cls(name=name, **{**base, **spec}) for name, spec in specs.items()}

    def __repr__(self) -> str:
        W = "inf" if self.W is None else f"{self.W:g}"
        return (f"Scene(kind={self.kind!r}, W={W}, Ca={self.Ca:g}, n_particles={self.n_particles}, "
                f"dx0={self.dx0:g}, shape={self.shape!r}, N={self.N}, scheme={self.scheme!r})")


# --- physical units ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PhysicalUnits:
    """Red-blood-cell units (display only; physics.md): ``R`` in m, ``τc`` in s.

    ``τc = 0.25 s`` by default is a **choice** inside physics.md's 0.2–0.3 s (``μR³/κ`` with
    ``μ = 1e-3 Pa·s``, ``κ = 1e-19 J``, ``R = 3 µm`` gives 0.27 s; the paper also quotes 0.1 s).
    """

    R_m: float = 3e-6
    tau_c_s: float = 0.25

    @property
    def length_um(self) -> float:
        """Micrometres per unit length R."""
        return self.R_m * 1e6

    @property
    def velocity_um_per_s(self) -> float:
        """µm/s per unit velocity R/τc."""
        return self.length_um / self.tau_c_s

    def seconds(self, t: float) -> float:
        """Time ``t`` (τc) in s."""
        return t * self.tau_c_s

    def micrometres(self, x: float) -> float:
        """Length ``x`` (R) in µm."""
        return x * self.length_um

    def shear_rate_per_s(self, Ca: float) -> float:
        """The shear rate γ̇ (1/s) of capillary number ``Ca``: ``Ca = μR³γ̇/κ = γ̇ τc``."""
        return Ca / self.tau_c_s


def physical_units(R_um: float = 3.0, tau_c_s: float = 0.25) -> PhysicalUnits:
    """Conversion factors for red blood cells: ``R = 3 µm``, ``τc = 0.25 s`` (a choice)."""
    for name, v in (("R_um", R_um), ("tau_c_s", tau_c_s)):
        if not (_is_real(v) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v!r} must be a positive finite number")
    return PhysicalUnits(R_m=float(R_um) * 1e-6, tau_c_s=float(tau_c_s))
