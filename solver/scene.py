"""The full, validated, JSON-serialisable description of a run: :class:`Scene`.

A scene is everything a run needs and nothing it produces: the particles (kind, number, initial
shape and positions), the channel (width ``W`` or unbounded), the flow strength ``Ca``, the
discretisation (``N`` nodes per particle, the time scheme and its tolerances) and the output times.
Units are docs/physics.md's: lengths in ``R`` (every particle encloses area ``π``), times in ``τc``.
Each field (default, valid values, unit, meaning) is one row of :data:`solver.fields.TABLE`,
rendered in docs/scene.md.

Contents
--------
- :class:`Scene` (a ``param.Parameterized``: the explorer turns its parameters into widgets),
  :class:`SceneError` (a ``ValueError``), the constants that name the valid choices and limits;
- :meth:`Scene.to_json` / :meth:`Scene.from_json` (and ``to_dict`` / ``from_dict``): an exact round
  trip, ``"version": 1``, unknown keys refused;
- :meth:`Scene.initial_curves`: the lab-frame :class:`~solver.curve.Curve` of every particle;
- :meth:`Scene.presets`: the paper's scenes (:func:`solver.paper.presets`).

Validity is an invariant
------------------------
A ``Scene`` is validated when it is built (constructor, ``from_dict``/``from_json``) and after every
parameter change: a value that is wrong by itself (``Ca = -1``, ``N = 63``, an unknown ``kind``) is
refused before it is stored (:func:`solver.fields.check`); a change that breaks a rule linking
several parameters (``W`` too narrow for the particle, overlapping particles, ``dt_min > dt_max``)
is undone and refused. Either way :class:`SceneError` says which value broke which limit. Change
linked parameters together with :meth:`Scene.update` (validated on a copy first, then applied) or
``scene.param.update(...)`` (batched; undone as a whole if a value or the result is invalid; when
a value is refused inside the batch, the watchers hear of the restored values with the next
batch). Under ``param.parameterized.discard_events`` no watcher runs, so the rules linking
parameters are not checked: call :meth:`validate` after it. Lists (``x2_offset``, ``contours``)
must be replaced, not edited in place; :meth:`initial_curves` re-validates anyway, so an
edited-in-place invalid scene still cannot run.

The rules on the particles' geometry (their gaps to the walls and to each other, contours,
symmetry) are :mod:`solver.placement`'s.
"""
from __future__ import annotations

import difflib
import json
from contextlib import contextmanager
from typing import Any

import numpy as np
import param

from . import placement
from .curve import Curve
from .fields import (
    FIELDS,
    INEXTENSIBLE_NU_MAX,
    KINDS,
    MAX_NODES,
    MAX_PARTICLES,
    MIN_KERNEL_TOL,
    MIN_NODES,
    SCENE_VERSION,
    SCHEMES,
    SHAPES,
    TABLE,
    SceneError,
    check,
    max_reduced_area,
    param_for,
)
from .greens import is_unbounded
from .placement import AREA_RTOL, CENTRE_TOL, GAP_IN_DS, SYMMETRY_TOL

__all__ = ["Scene", "SceneError", "parse_json", "SCENE_VERSION", "FIELDS",
           "KINDS", "SHAPES", "SCHEMES", "MIN_NODES", "MAX_NODES", "MAX_PARTICLES", "GAP_IN_DS",
           "AREA_RTOL", "CENTRE_TOL", "SYMMETRY_TOL", "MIN_KERNEL_TOL", "INEXTENSIBLE_NU_MAX"]


# --- the scene --------------------------------------------------------------------------------


class Scene(param.Parameterized):
    """Everything a run needs: particles, channel, flow, discretisation, time stepping, output.

    Build with keywords (``Scene(W=13.0, dx0=10.0)``), from JSON (:meth:`from_json`) or from a
    preset (:meth:`presets`). Always valid (see the module docstring); compare two scenes by
    their :meth:`to_dict`. The parameters and their docs come from :data:`solver.fields.TABLE`.
    """

    kind: str = param_for("kind")
    W: float | None = param_for("W")
    Ca: float = param_for("Ca")
    nu: float = param_for("nu")
    n_particles: int = param_for("n_particles")
    dx0: float = param_for("dx0")
    x2_offset: list[float] = param_for("x2_offset")
    shape: str = param_for("shape")
    contours: list[np.ndarray] = param_for("contours")
    N: int = param_for("N")
    scheme: str = param_for("scheme")
    dt: float | None = param_for("dt")
    dt_min: float = param_for("dt_min")
    dt_max: float = param_for("dt_max")
    tol: float = param_for("tol")
    t_end: float = param_for("t_end")
    output_dt: float = param_for("output_dt")
    tau_tens: float = param_for("tau_tens")
    kernel_tol: float = param_for("kernel_tol")
    symmetric: bool | str = param_for("symmetric")

    def __init__(self, **params):
        params = {k: check(k, v) if k in TABLE else v for k, v in params.items()}
        object.__setattr__(self, "_scene_quiet", False)
        object.__setattr__(self, "_scene_ready", False)
        object.__setattr__(self, "_scene_before", {})
        super().__init__(**params)
        self.validate()
        # onlychanged=False: every set is followed by a check, so `_scene_before` never goes stale
        self.param.watch(self._revalidate, list(FIELDS), onlychanged=False)
        object.__setattr__(self, "_scene_ready", True)

    # -- validation ----------------------------------------------------------------------------
    # A value is checked on its own before it is stored (`__setattr__`), and the value it
    # replaces is kept in `_scene_before` until the scene as a whole has been checked: by the
    # watcher `_revalidate`, at once for a plain assignment, at the end of a batch
    # (`param.update`). A refusal restores `_scene_before`, so a batch fails as a whole.

    _scene_quiet: bool
    _scene_ready: bool
    _scene_before: dict[str, Any]

    def __setattr__(self, name, value):
        if name not in TABLE:
            super().__setattr__(name, value)
            return
        try:
            value = check(name, value)
        except SceneError:
            self._restore(self._take_before())
            raise
        if self._scene_ready:
            self._scene_before.setdefault(name, getattr(self, name))
        super().__setattr__(name, value)

    def _take_before(self) -> dict[str, Any]:
        before = self._scene_before if self._scene_ready else {}
        object.__setattr__(self, "_scene_before", {})
        return before

    def _restore(self, before: dict[str, Any]) -> None:
        """Put back the values a refused change replaced (watchers hear of them)."""
        if before:
            with self._quiet():
                self.param.update(before)
            object.__setattr__(self, "_scene_before", {})

    @contextmanager
    def _quiet(self):
        object.__setattr__(self, "_scene_quiet", True)
        try:
            yield
        finally:
            object.__setattr__(self, "_scene_quiet", False)

    def _revalidate(self, *events):
        before = self._take_before()
        if self._scene_quiet:
            return
        try:
            self.validate()
        except SceneError:
            self._restore(before)
            raise

    def validate(self) -> None:
        """Raise :class:`SceneError` unless this scene can be run (see the module docstring)."""
        for name in FIELDS:
            check(name, getattr(self, name))
        if self.dt_min > self.dt_max:
            raise SceneError(f"dt_min={self.dt_min!r} must not exceed dt_max={self.dt_max!r} "
                             "(the adaptive step's range, in τc)")
        self._check_reduced_area()
        placement.particles(self)  # the geometry rules
        if self._scene_ready:  # this state is now the one a refused change returns to
            object.__setattr__(self, "_scene_before", {})

    def _check_reduced_area(self) -> None:
        """An inextensible kind (a vesicle) limits the initial reduced area
        (:data:`~solver.fields.INEXTENSIBLE_NU_MAX`)."""
        if self.shape == "contour":
            return
        nu_max = max_reduced_area(self.kind)
        nu = 1.0 if self.shape == "circle" else self.nu
        if nu > nu_max:
            what = "shape='circle'" if self.shape == "circle" else f"nu={self.nu!r}"
            free = " or ".join(repr(k) for k in KINDS if max_reduced_area(k) >= 1.0)
            raise SceneError(
                f"{what} cannot be a {self.kind}: reduced area {nu_max:g} at most (an "
                "inextensible membrane around a circle's area cannot deform and its tension is "
                f"undetermined); choose nu <= {nu_max:g}"
                + (f", or kind {free} for a circle" if free else ""))

    def centres(self) -> np.ndarray:
        """Initial area centroids (n, 2) in R; row 0 is the leading particle (largest x1)."""
        return placement.centres(self)

    def mirror_symmetric(self) -> bool:
        """Whether a run of this scene enforces the mirror symmetry (``symmetric``, with 'auto'
        resolved: True when every particle is centred and mirror-symmetric)."""
        return placement.mirror_symmetric(self)

    # -- changes -------------------------------------------------------------------------------

    def update(self, **changes) -> Scene:
        """Apply ``changes`` atomically (validated together on a copy first); returns ``self``."""
        new = self.replace(**changes)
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
        d: dict[str, Any] = {"version": SCENE_VERSION}
        for k in FIELDS:
            v = getattr(self, k)
            if k == "W" and is_unbounded(v):
                v = "inf"
            elif TABLE[k].type == "reals":
                v = [float(x) for x in v]
            elif TABLE[k].type == "contours":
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
        unknown = [k for k in data if k not in TABLE]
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
        return cls.from_dict(parse_json(text))

    # -- what a run starts from ----------------------------------------------------------------

    def initial_curves(self, equal_arclength: bool = False) -> list[Curve]:
        """The particles' initial contours in the lab frame, leading particle first.

        Counter-clockwise, ``N`` nodes each, area centroids at :meth:`centres`. Ellipses and
        circles are sampled at equispaced ellipse parameters (area exact to rounding);
        ``equal_arclength=True`` moves the nodes to equal arclength spacing
        (:meth:`Curve.redistribute`: same shape to the interpolant's accuracy).

        Each encloses the area π that sets the length unit (paper Eq. (4)) and, for vesicles, has
        the reduced area ν of paper Eq. (5).
        """
        self.validate()  # lists edited in place are not seen by the watchers
        curves = [p.curve for p in placement.particles(self)]
        if equal_arclength:
            curves = [c.redistribute() for c in curves]
        return curves

    @classmethod
    def presets(cls) -> dict[str, Scene]:
        """The paper's scenes, new ones at every call (:func:`solver.paper.presets`)."""
        from .paper import presets  # solver.paper builds on this module

        return presets()

    def __repr__(self) -> str:
        W = "inf" if is_unbounded(self.W) else f"{self.W:g}"
        return (f"Scene(kind={self.kind!r}, W={W}, Ca={self.Ca:g}, n_particles={self.n_particles}, "
                f"dx0={self.dx0:g}, shape={self.shape!r}, N={self.N}, scheme={self.scheme!r})")


def parse_json(text: str):
    """The value a scene JSON text holds, or a :class:`SceneError` that says why there is none:
    bad JSON, an integer literal beyond Python's 4300 digits (ValueError), or nesting too deep
    for the parser (RecursionError), which would otherwise escape as other exceptions."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneError(f"scene JSON does not parse: {e}") from None
    except ValueError as e:  # int('9' * 5000): "Exceeds the limit (4300 digits)..."
        raise SceneError(f"scene JSON holds a number that cannot be read: {e}") from None
    except RecursionError:
        raise SceneError("scene JSON is nested too deeply to read (a scene is an object of "
                         "numbers, strings and lists of points)") from None
