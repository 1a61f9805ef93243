"""The scene's fields in one table: name, type, default, valid values, unit, doc, widget hints.

Every scene parameter is one :class:`Field` of :data:`TABLE`; the table drives

- the :class:`~solver.scene.Scene`'s ``param`` declarations (:func:`param_for`),
- the check of each value on its own, before it is stored (:func:`check`: the message names the
  value and the limit it breaks),
- the explorer's widgets (``app/explorer/model.py`` calls :func:`param_for` with its own defaults),
- the reference page ``docs/scene.md`` (:func:`markdown`; ``python -m pairflow.solver.fields``
  prints it, ``tests/test_fields.py`` checks the file matches).

Rules that link several fields (the particles fit between the walls and keep apart, symmetry,
``dt_min <= dt_max``, a vesicle's largest reduced area) live in :mod:`solver.scene`.
Units are docs/physics.md's: lengths in ``R`` (every particle encloses area ``π``), times in ``τc``.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
import param

from . import particles

__all__ = ["Field", "TABLE", "FIELDS", "SceneError", "check", "param_for", "markdown",
           "max_reduced_area", "SCENE_VERSION", "KINDS", "SHAPES", "SCHEMES", "MIN_NODES",
           "MAX_NODES", "MAX_PARTICLES", "MAX_WIDTH", "MIN_KERNEL_TOL", "INEXTENSIBLE_NU_MAX"]

SCENE_VERSION = 1
"""The ``"version"`` a scene's JSON carries; raise it when a field changes meaning."""
KINDS = tuple(particles.KINDS)
SHAPES = ("ellipse", "circle", "contour")
SCHEMES = ("implicit", "bdf2", "paper")
MIN_NODES = 16
"""Smallest ``N`` (nodes per particle); ``N`` must also be even (the spectral quadratures)."""
MAX_NODES = 4096
"""Largest ``N``: far beyond any run on these machines, and keeps validation instantaneous."""
MAX_PARTICLES = 32
MAX_WIDTH = 1e4
"""Widest channel, in R: at 10⁴ R the walls' effect on a pair is below the kernel's tolerance
for any separation a run reaches, and wider values only overflow (W = 1e308 broke the plots'
ranges and made the solve singular from W ≈ 1e200). Wider: choose unbounded flow."""
MIN_KERNEL_TOL = 1e-16
"""Smallest channel-kernel cut-off tolerance (``solver.greens.decay_cutoff`` refuses less)."""
INEXTENSIBLE_NU_MAX = 0.99
"""Largest reduced area of an inextensible particle's (a vesicle's) initial ellipse: a membrane
that keeps its length around nearly a circle's area cannot deform, and the tension that holds it
is then undetermined (the implicit step's matrix becomes singular: rcond 1e-16 at ν = 1)."""


class SceneError(ValueError):
    """An invalid scene; the message names the offending value and the limit it breaks."""


def max_reduced_area(kind: str) -> float:
    """Largest initial reduced area of a particle of ``kind``: :data:`INEXTENSIBLE_NU_MAX` when
    the kind is ``inextensible`` (solver.particles), else 1 (a circle)."""
    return INEXTENSIBLE_NU_MAX if particles.KINDS[kind].inextensible else 1.0


@dataclass(frozen=True)
class Field:
    """One scene parameter.

    ``type`` is ``"real"``, ``"integer"``, ``"choice"``, ``"reals"`` (a list of finite reals) or
    ``"contours"`` (a list of (M, 2) arrays). ``low``/``high`` bound a real or an integer
    (``None``: no bound; ``*_open``: the bound itself is refused). ``what`` is the short phrase
    the error message ends with; ``label``, ``step``, ``softbounds`` and ``precedence`` are widget
    hints.
    """

    name: str
    type: str
    default: Any
    unit: str
    doc: str
    what: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    even: str = ""  # non-empty: the value must be even, for this reason
    choices: tuple = ()
    allow_none: bool = False  # None is a valid value (its meaning is in ``doc``)
    inf_is_none: bool = False  # inf, "inf", "Infinity" are read as None
    label: str = ""
    step: float | None = None
    softbounds: tuple[float, float] | None = None
    precedence: float | None = None

    def interval(self) -> str:
        """The bounds as text: ``(0, 1]``, ``[16, 4096]``, ``> 0``; empty when unbounded."""
        lo, hi = self.low, self.high
        if lo is None and hi is None:
            return ""
        if hi is None:
            return f"{'>' if self.low_open else '>='} {lo:g}"
        if lo is None:
            return f"{'<' if self.high_open else '<='} {hi:g}"
        return f"{'(' if self.low_open else '['}{lo:g}, {hi:g}{')' if self.high_open else ']'}"

    def valid_values(self) -> str:
        """The valid values as text (docs/scene.md's column)."""
        if self.type == "choice":
            return ", ".join(f"`{c!r}`" for c in self.choices)
        if self.type == "reals":
            return "list of finite reals"
        if self.type == "contours":
            return "list of (M, 2) arrays, M >= 8"
        text = (self.interval() or "any finite") + (", even" if self.even else "")
        if self.allow_none:
            text += ", or None" + (" (inf, \"inf\" read as None)" if self.inf_is_none else "")
        return text

    def param_doc(self, default: Any = None) -> str:
        """``doc`` with the unit and the default (``self.default`` unless given): the ``param``
        docstrings."""
        unit = f" Unit: {self.unit}." if self.unit else ""
        return f"{self.doc}{unit} Default {self.default if default is None else default!r}."


TABLE: dict[str, Field] = {f.name: f for f in (
    Field("kind", "choice", "vesicle", "", choices=KINDS, label="Particle",
          doc="Particle kind: 'vesicle' (inextensible membrane, bending rigidity) or 'drop' "
              "(line tension)."),
    Field("W", "real", 20.0, "R", low=0.0, high=MAX_WIDTH, low_open=True, allow_none=True,
          inf_is_none=True,
          what="channel width in R; None or inf for unbounded flow", label="Channel width W (R)",
          step=0.25, softbounds=(1.5, 40.0),
          doc="Channel width, walls at x2 = ±W/2. None = unbounded flow (written 'inf' in "
              "JSON). Must fit each particle's height plus 2 ds on each side."),
    Field("Ca", "real", 10.0, "dimensionless", low=0.0, low_open=True, what="the capillary number",
          label="Capillary number Ca", step=0.5, softbounds=(0.1, 100.0),
          doc="Capillary number (docs/physics.md: u∞ = Ca (W²/4 − x2²) e1 in R/τc). The paper's "
              "vesicles use 10, its drops 0.3."),
    Field("nu", "real", 0.65, "dimensionless", low=0.0, high=1.0, low_open=True,
          what="reduced area 4π·area/perimeter²", label="Reduced area ν", step=0.01,
          doc="Reduced area 4π·area/perimeter² of the initial ellipse (the paper: 0.65). Fixes "
              "vesicles' perimeter; drops only take their initial shape from it; ignored for "
              "shape 'circle' and 'contour'."),
    Field("n_particles", "integer", 2, "dimensionless", low=1, high=MAX_PARTICLES,
          what="number of particles", label="Number of particles",
          doc="Number of particles."),
    Field("dx0", "real", 4.0, "R", low=0.0, low_open=True,
          what="distance in R between consecutive centres; particle 1 leads",
          label="Initial separation ΔX_init (R)", step=0.25, softbounds=(1.0, 40.0),
          doc="Initial distance between consecutive centres along x1 (ΔX_init). Particle 1 "
              "(index 0) leads: centre i at x1 = (n−1−i)·dx0 − mean."),
    Field("x2_offset", "reals", [], "R", what="one per particle, or empty",
          label="Initial x2 offsets (R)",
          doc="Initial x2 of each particle's centre: one per particle, or empty = all 0 "
              "(centred)."),
    Field("shape", "choice", "ellipse", "", choices=SHAPES, label="Initial shape",
          doc="Initial shape: 'ellipse' (major axis along the flow, area π, reduced area nu), "
              "'circle' (radius 1 R) or 'contour' (the arrays in `contours`)."),
    Field("contours", "contours", [], "R", precedence=-1, label="Initial contours (R)",
          doc="Initial shapes for shape='contour': (M, 2) arrays in each particle's own frame "
              "(area centroid at 0, area π to 1e-6 relative, counter-clockwise), one per "
              "particle or one for all; resampled to N nodes. Ignored for other shapes."),
    Field("N", "integer", 64, "dimensionless", low=MIN_NODES, high=MAX_NODES,
          even="the spectral quadratures want even N", what="nodes per particle",
          label="Nodes per particle N", step=2, softbounds=(16, 256),
          doc="Nodes per particle (the paper: 120)."),
    Field("scheme", "choice", "implicit", "", choices=SCHEMES, label="Time scheme",
          doc="Time scheme: 'implicit' (semi-implicit spectral; adaptive step doubling with "
              "Richardson extrapolation, second order; a fixed dt gives the same second-order "
              "step), 'bdf2' (the same semi-implicit spectral step as a variable-step BDF2: one "
              "operator build and one solve per step instead of two and three, error by Milne's "
              "device; docs/stepper.md) or 'paper' (the paper's explicit baseline, "
              "docs/physics.md)."),
    Field("dt", "real", None, "τc", low=0.0, low_open=True, allow_none=True,
          what="fixed time step in τc; None = adaptive", label="Fixed time step dt (τc)",
          doc="Fixed time step; None = adaptive (dt_min, dt_max, tol)."),
    Field("dt_min", "real", 1e-6, "τc", low=0.0, low_open=True,
          what="smallest adaptive step in τc", label="Smallest step dt_min (τc)",
          doc="Smallest adaptive time step, <= dt_max."),
    Field("dt_max", "real", 0.5, "τc", low=0.0, low_open=True,
          what="largest adaptive step in τc", label="Largest step dt_max (τc)",
          doc="Largest adaptive time step, >= dt_min."),
    Field("tol", "real", 1e-4, "dimensionless", low=0.0, high=1.0, low_open=True,
          high_open=True, what="local error tolerance of the adaptive step",
          label="Error tolerance tol",
          doc="Local error tolerance of the adaptive step: the shape error per step relative to "
              "how far the particle moves through its fluid (or changes shape) in 1 τc, in R for "
              "particles faster than 1 R/τc (docs/stepper.md, Adaptivity). The steady velocity's "
              "error is proportional to it."),
    Field("t_end", "real", 100.0, "τc", low=0.0, low_open=True, what="end time in τc",
          label="End time t_end (τc)", softbounds=(1.0, 25000.0),
          doc="End time (the paper's runs: 10⁶ steps of 1e-4 = 100 τc)."),
    Field("output_dt", "real", 0.5, "τc", low=0.0, low_open=True,
          what="time between saved frames in τc", label="Frame interval (τc)",
          doc="Time between saved frames."),
    Field("tau_tens", "real", 1e-4, "τc", low=0.0, low_open=True, high=1.0,
          what="penalty time of the paper scheme's springs in τc",
          label="Spring time τ_tens (τc, paper scheme)",
          doc="scheme='paper' only: the time scale τ_tens = μ/(T_tens R) of the springs that "
              "stand in for inextensibility (the paper: 1e-4–1e-3 τc 'largely sufficient'); "
              "1e-4 is the stiff end. Its explicit step is bounded by 4.53 ds·τ_tens "
              "(solver.paper_scheme.stable_dt)."),
    Field("kernel_tol", "real", 1e-12, "dimensionless", low=MIN_KERNEL_TOL, high=1.0,
          high_open=True, what="channel kernel decay cut-off tolerance",
          label="Kernel cut-off tolerance",
          doc="Channel kernel's decay cut-off tolerance (|G| below it is dropped)."),
    Field("symmetric", "choice", "auto", "", choices=("auto", True, False),
          label="Mirror symmetry",
          doc="Mirror symmetry x2 → −x2: True enforces it (needs centred, mirror-symmetric "
              "particles) and halves the step's work (solver.mirror); False lets it break "
              "(centred pairs at W = 2 turn into tank-treading slippers within ~10 τc); 'auto' "
              "enforces it when the initial scene has it — the paper's parachute regime "
              "(docs/physics.md: slippers excluded)."),
)}
FIELDS = tuple(TABLE)
"""The scene's parameters, in the order ``Scene.to_dict`` writes them (after ``"version"``)."""


# --- the check of one value ------------------------------------------------------------------


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _real(name: str, v, allow_none: bool = False) -> float:
    if not _is_real(v):
        none = " or None" if allow_none else ""
        raise SceneError(f"{name}={v!r} must be a real number{none}")
    v = float(v)
    if not math.isfinite(v):
        raise SceneError(f"{name}={v!r} must be a finite number")
    return v


def _in_range(f: Field, v) -> None:
    low_ok = f.low is None or (v > f.low if f.low_open else v >= f.low)
    high_ok = f.high is None or (v < f.high if f.high_open else v <= f.high)
    if not (low_ok and high_ok):
        verb = "be" if f.high is None or f.low is None else "lie in"
        raise SceneError(f"{f.name}={v!r} must {verb} {f.interval()} ({f.what})")


def _check_real(f: Field, v):
    if v is None and f.allow_none:
        return None
    if f.inf_is_none and (
            (isinstance(v, str) and v.strip().lower() in ("inf", "+inf", "infinity"))
            or (_is_real(v) and float(v) == math.inf)):
        return None
    v = _real(f.name, v, f.allow_none)
    _in_range(f, v)
    return v


def _check_integer(f: Field, v):
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise SceneError(f"{f.name}={v!r} must be an integer")
    v = int(v)
    _in_range(f, v)
    if f.even and v % 2:
        raise SceneError(f"{f.name}={v} must be even ({f.even}); use {f.name}={v + 1}")
    return v


def _check_choice(f: Field, v):
    if isinstance(v, np.bool_):
        v = bool(v)
    elif isinstance(v, str):
        v = str(v)
    # compare types too: 1 == True, but 1 is not a valid `symmetric`
    if not any(type(c) is type(v) and c == v for c in f.choices):
        raise SceneError(f"{f.name}={v!r} is not one of the valid values "
                         f"{', '.join(map(repr, f.choices))}")
    return v


def _check_reals(f: Field, v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"{f.name}={v!r} must be a list of numbers ({f.what})")
    return [_real(f"{f.name}[{i}]", x) for i, x in enumerate(v)]


def _check_contours(f: Field, v):
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"{f.name} must be a list of (M, 2) arrays, got {type(v).__name__}")
    out = []
    for i, c in enumerate(v):
        try:
            a = np.array(c, dtype=float)
        except (TypeError, ValueError) as e:
            raise SceneError(f"{f.name}[{i}] is not an (M, 2) array of numbers: {e}") from None
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 8:
            raise SceneError(f"{f.name}[{i}] has shape {a.shape}: it must be (M, 2) with M >= 8")
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            raise SceneError(
                f"{f.name}[{i}] node {int(bad[0])} = {a[bad[0]].tolist()} is not finite")
        a.flags.writeable = False
        out.append(a)
    return out


_CHECKERS = {"real": _check_real, "integer": _check_integer, "choice": _check_choice,
             "reals": _check_reals, "contours": _check_contours}


def check(name: str, value):
    """``value`` for the field ``name``, normalised (ints to float, inf to None, arrays to
    read-only float arrays), or :class:`SceneError` naming the value and the limit."""
    f = TABLE[name]
    return _CHECKERS[f.type](f, value)


# --- param declarations and widgets ----------------------------------------------------------


def param_for(name: str, **overrides) -> Any:
    """The ``param.Parameter`` of field ``name`` (``overrides``: e.g. the explorer's own default
    or label). Typed ``Any`` so that the class attribute's annotation states the value's type."""
    f = TABLE[name]
    kw: dict[str, Any] = dict(default=f.default, doc=f.param_doc(overrides.get("default")),
                              label=f.label or None)
    if f.precedence is not None:
        kw["precedence"] = f.precedence
    if f.type in ("real", "integer"):
        kw.update(bounds=(f.low, f.high), inclusive_bounds=(not f.low_open, not f.high_open),
                  allow_None=f.allow_none, step=f.step, softbounds=f.softbounds)
    elif f.type == "choice":
        kw["objects"] = list(f.choices)
    else:
        kw.update(default=list(f.default),
                  item_type=float if f.type == "reals" else np.ndarray)
    kw.update(overrides)
    kind = {"real": param.Number, "integer": param.Integer, "choice": param.Selector}
    return kind.get(f.type, param.List)(**kw)


# --- docs/scene.md ---------------------------------------------------------------------------


def markdown() -> str:
    """The table as Markdown: the text of docs/scene.md."""
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = [
        "# Scene fields",
        "",
        "<!-- Generated from solver/fields.py by `python -m pairflow.solver.fields > "
        "docs/scene.md`; tests/test_fields.py checks that it matches. Do not edit by hand. -->",
        "",
        f"A scene (`solver.scene.Scene`, JSON `\"version\": {SCENE_VERSION}`) is every field "
        "below; a JSON scene may leave any out (it takes the default) and may not add others. "
        "Lengths are in R (every particle encloses area π), times in τc (docs/physics.md). "
        "Values are shown as in Python; JSON writes None as null, except `W`'s: \"inf\". "
        "Each value is checked on its own when it is set; the rules that link fields (the "
        "particles fit between the walls with a gap of 2 ds and keep 2 ds apart, `symmetric` "
        "needs centred mirror-symmetric particles, `dt_min <= dt_max`, an inextensible "
        f"particle's (a vesicle's) reduced area at most {INEXTENSIBLE_NU_MAX}) are checked on "
        "the whole scene (solver/scene.py, solver/placement.py).",
        "",
        "| field | type | default | valid values | unit | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for f in TABLE.values():
        lines.append(f"| `{f.name}` | {f.type} | `{f.default!r}` | {cell(f.valid_values())} | "
                     f"{f.unit or '—'} | {cell(f.doc)} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown(), end="")
