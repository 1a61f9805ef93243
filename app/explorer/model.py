"""The explorer's scene model: the parameters a user sets (they become widgets) and the accuracy
presets. The scene fields' bounds, steps and labels are solver.fields'; the paper's scenes and
its reported numbers (the reference lines of the ΔX(t) plot) are solver.paper's.

:meth:`ExplorerModel.scene` turns the parameters into a validated :class:`solver.scene.Scene`
(or raises its :class:`~solver.scene.SceneError`, whose message names the value and the limit).
Fields of a loaded scene that have no widget (time-scheme details, x2 offsets, contours) are kept
in ``base`` so that a downloaded scene JSON, uploaded again, reproduces the run exactly.
"""
from __future__ import annotations

import math

import param

from pairflow.solver.fields import TABLE, param_for
from pairflow.solver.greens import is_unbounded
from pairflow.solver.paper import presets as paper_presets
from pairflow.solver.scene import Scene, SceneError
from pairflow.solver.units import UNIT_SYSTEMS

from .limits import LIMITS, TabLimits

__all__ = ["ExplorerModel", "ACCURACY", "AS_LOADED", "CUSTOM", "DEFAULT_PRESET", "SPEEDS",
           "FIELDS_SHOWN", "presets"]

ACCURACY = {
    # N = 64 with a loose tolerance: the default scene's 120 τc in 392 steps, area error 2.2e-4,
    # ΔX(120) = 2.770 against the standard's 2.778 (1015 steps; N = 96: 2.7775), measured with
    # issue 12's solver. At N = 48 it was 35 τc/s but the area error, set by N and not by tol,
    # was 5e-3
    "draft": dict(N=64, tol=1e-3),
    "standard": dict(N=64, tol=1e-4),
    "publication": dict(N=128, tol=1e-5),
}
AS_LOADED = "as loaded"
"""The accuracy entry of an uploaded scene whose N and tol match no preset."""
CUSTOM = "(custom)"
DEFAULT_PRESET = "W=15.25"
SPEEDS = {"as fast as possible": math.inf, "10 τc/s": 10.0, "2 τc/s": 2.0, "0.5 τc/s": 0.5}
FIELDS_SHOWN = {"induced (u − u∞)": "induced", "co-moving (u − U_pair)": "co-moving",
                "total (u)": "total", "none": None}
_WIDGET_FIELDS = ("kind", "W", "Ca", "nu", "n_particles", "dx0", "shape", "t_end")
"""The scene fields that have a widget; their bounds, steps and labels are solver.fields'."""


def presets() -> dict[str, Scene]:
    """The paper's scenes (:func:`solver.paper.presets`), built once."""
    global _PRESETS
    if _PRESETS is None:
        _PRESETS = paper_presets()
    return _PRESETS


_PRESETS: dict[str, Scene] | None = None


def _widget(name: str, **overrides):
    """The parameter of scene field ``name`` (solver.fields), starting at the default preset's
    value; ``W`` never None (the unbounded flow is its own checkbox).

    Numbers get no hard bounds here: a value outside the field's range must reach
    :meth:`ExplorerModel.scene`, whose SceneError the page shows ("Not applied — ..."). With the
    field's bounds on the parameter, ``param`` refused it inside Panel's widget link: a
    traceback in the server's log, the widget snapping back, nothing in the page."""
    value = getattr(presets()[DEFAULT_PRESET], name)
    if name == "W":
        overrides["allow_None"] = False
        value = TABLE["W"].default if is_unbounded(value) else value
    if TABLE[name].type in ("real", "integer"):
        overrides.setdefault("bounds", None)
    return param_for(name, default=value, **overrides)


class ExplorerModel(param.Parameterized):
    """What the user chooses. The scene fields' widgets refuse only what their field refuses on
    its own (solver.fields); the rules linking fields are the Scene's, whose message names the
    value and the limit."""

    preset = param.Selector(default=DEFAULT_PRESET, objects=[CUSTOM, *presets()],
                            doc="One of the paper's scenes (solver.paper)")
    kind = _widget("kind")
    unbounded = param.Boolean(default=False, label="Unbounded flow (no walls)")
    W = _widget("W")
    Ca = _widget("Ca")
    dx0 = _widget("dx0")
    nu = _widget("nu")
    n_particles = _widget("n_particles")
    shape = _widget("shape")
    accuracy = param.Selector(default="draft", objects=[*ACCURACY, AS_LOADED],
                              label="Accuracy (N, tol)")
    t_end = _widget("t_end", label="Pause at t (τc)")
    speed = param.Selector(default="as fast as possible", objects=list(SPEEDS),
                           label="Playback speed")
    field = param.Selector(default="induced (u − u∞)", objects=list(FIELDS_SHOWN),
                           label="Streamlines")
    log_time = param.Boolean(default=False, label="Log time axis")
    units = param.Selector(default=UNIT_SYSTEMS[0], objects=list(UNIT_SYSTEMS), label="Units")

    def __init__(self, limits: TabLimits = LIMITS, **params):
        super().__init__(**params)
        self.limits = limits
        self.base: dict = {}
        self._loading = False
        self.param.watch(self._preset_chosen, ["preset"])
        self.param.watch(self._edited, list(_WIDGET_FIELDS) + ["unbounded"])
        if self.preset != CUSTOM:
            self.load(presets()[self.preset], preset=self.preset)

    # ---- scene ↔ parameters ------------------------------------------------------------------
    def scene(self) -> Scene:
        """The scene the parameters describe; :class:`SceneError` if it cannot run, or if it is
        beyond this server's per-tab ``limits`` (checked first: it costs nothing)."""
        data = dict(self.base)
        data.update({k: getattr(self, k) for k in _WIDGET_FIELDS})
        data["W"] = None if self.unbounded else self.W
        if self.accuracy in ACCURACY:
            data.update(ACCURACY[self.accuracy])
        n = self.n_particles
        # a base made for another number of particles: fall back to the defaults
        if len(data.get("x2_offset", [])) not in (0, n):
            data["x2_offset"] = []
        if data["shape"] == "contour" and len(data.get("contours", [])) not in (1, n):
            raise SceneError(f"shape='contour' needs 1 contour or n_particles={n}: choose "
                             "'ellipse' or 'circle', or load a scene with its contours")
        data.pop("name", None)
        self.limits.check(data)
        return Scene(**data)

    def load(self, scene: Scene, preset: str = CUSTOM) -> None:
        """Show ``scene``'s values in the parameters (one batched update)."""
        d = scene.to_dict()
        d.pop("version", None)
        values = {k: d[k] for k in _WIDGET_FIELDS}
        values["unbounded"] = is_unbounded(scene.W)
        values["W"] = self.W if values["unbounded"] else float(d["W"])
        match = [k for k, v in ACCURACY.items()
                 if v["N"] == scene.N and v["tol"] == scene.tol]
        if preset == CUSTOM:
            values["accuracy"] = match[0] if match else AS_LOADED
        elif self.accuracy == AS_LOADED:
            values["accuracy"] = "draft"
        values["preset"] = preset
        base = {k: getattr(scene, k) for k in ("x2_offset", "contours", "scheme", "dt", "dt_min",
                                               "dt_max", "tol", "output_dt", "kernel_tol",
                                               "tau_tens", "symmetric", "N")}
        self._loading = True
        try:
            self.base = base
            self.param.update(values)
        finally:
            self._loading = False

    def _preset_chosen(self, event) -> None:
        if self._loading or event.new == CUSTOM:
            return
        self.load(presets()[event.new], preset=event.new)

    def _edited(self, *events) -> None:
        if not self._loading and self.preset != CUSTOM:
            self._loading = True
            try:
                self.preset = CUSTOM
            finally:
                self._loading = False

    @property
    def speed_value(self) -> float:
        return SPEEDS[self.speed]

    @property
    def field_mode(self) -> str | None:
        return FIELDS_SHOWN[self.field]
