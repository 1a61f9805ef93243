"""The explorer's scene model: the parameters a user sets (they become widgets), the accuracy
presets, the paper's scenes and its reported numbers (the reference lines of the ΔX(t) plot).

:meth:`ExplorerModel.scene` turns the parameters into a validated :class:`solver.scene.Scene`
(or raises its :class:`~solver.scene.SceneError`, whose message names the value and the limit).
Fields of a loaded scene that have no widget (time-scheme details, x2 offsets, contours) are kept
in ``base`` so that a downloaded scene JSON, uploaded again, reproduces the run exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import param

from pairflow.solver.scene import Scene, SceneError

ACCURACY = {
    # N = 64 with a loose tolerance: the default scene's 120 τc in 5.3 s on one core (22.6 τc
    # per second), area error 1.1e-4, ΔX(120) = 2.771 against the standard's 2.779. At N = 48 it
    # is 35 τc/s but the area error, set by N and not by tol, is 5e-3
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
UNITS = ("dimensionless (R, τc)", "red blood cell (µm, s)")
_WIDGET_FIELDS = ("kind", "W", "Ca", "nu", "n_particles", "dx0", "shape", "t_end")


@dataclass(frozen=True)
class Reference:
    """A number the paper reports for a scene: ΔX reaches ``delta_x`` (at ``t`` if given)."""

    delta_x: float
    t: float | None
    text: str


def paper_reference(scene: Scene) -> Reference | None:
    """The paper's reported ΔX for ``scene`` (physics.md's table), if it has one.

    Only for two vesicles of reduced area 0.65 at the paper's Ca = 10; the stationary values hold
    for any initial distance on their branch, the timed ones for the quoted ΔX_init.
    """
    if (scene.kind != "vesicle" or scene.n_particles != 2 or abs(scene.nu - 0.65) > 1e-9
            or abs(scene.Ca - 10.0) > 1e-9):
        return None
    W, dx0 = scene.W, scene.dx0

    def near(a, b):
        return a is not None and abs(a - b) < 1e-9

    if W is None:
        return Reference(2.4, None, "unbounded flow, earlier work: ΔX_f ≈ 2.4")
    if near(W, 2.0):
        return Reference(5.83, None, "paper, W = 2: ΔX_f = 5.83")
    if near(W, 20.0):
        return Reference(2.53, None, "paper, W = 20: ΔX_f ≈ 2.53")
    if near(W, 13.0):
        if dx0 < 8.5:
            return Reference(3.4, None, "paper, W = 13, short branch: ΔX_f ≈ 3.4")
        return Reference(23.0, 25000.0, "paper, W = 13, long branch: ΔX ≈ 23 at 25 000 τc")
    if near(W, 3.0):
        return Reference(5.0, None, "paper, W = 3: ΔX_f ≈ 5")
    if near(W, 6.0):
        return Reference(dx0 - 1.4, 7000.0, "paper, W = 6: ΔX shrinks by ≈ 1.4 in ≈ 7000 τc")
    if near(W, 15.25):
        return Reference(dx0 - 7.2, 120.0, "paper, W = 15.25: ΔX shrinks by ≈ 7.2 in ≈ 120 τc")
    return None


def presets() -> dict[str, Scene]:
    """The paper's scenes (:meth:`Scene.presets`), built once."""
    global _PRESETS
    if _PRESETS is None:
        _PRESETS = Scene.presets()
    return _PRESETS


_PRESETS: dict[str, Scene] | None = None


class ExplorerModel(param.Parameterized):
    """What the user chooses. Limits are loose on purpose: the Scene's validation refuses what
    cannot run, with a message that names the value and the limit."""

    preset = param.Selector(default=DEFAULT_PRESET, objects=[CUSTOM, *Scene.presets()],
                            doc="One of the paper's scenes (physics.md's table)")
    kind = param.Selector(default="vesicle", objects=["vesicle", "drop"], label="Particle")
    unbounded = param.Boolean(default=False, label="Unbounded flow (no walls)")
    W = param.Number(default=15.25, bounds=(0.0, None), inclusive_bounds=(False, True),
                     step=0.25, label="Channel width W (R)")
    Ca = param.Number(default=10.0, bounds=(0.0, None), inclusive_bounds=(False, True),
                      step=0.5, label="Capillary number Ca")
    dx0 = param.Number(default=10.0, bounds=(0.0, None), inclusive_bounds=(False, True),
                       step=0.25, label="Initial separation ΔX_init (R)")
    nu = param.Number(default=0.65, bounds=(0.0, 1.0), step=0.01, label="Reduced area ν")
    n_particles = param.Integer(default=2, bounds=(1, 32), label="Number of particles")
    shape = param.Selector(default="ellipse", objects=["ellipse", "circle", "contour"],
                           label="Initial shape")
    accuracy = param.Selector(default="draft", objects=[*ACCURACY, AS_LOADED],
                              label="Accuracy (N, tol)")
    t_end = param.Number(default=120.0, bounds=(0.0, None), inclusive_bounds=(False, True),
                         label="Pause at t (τc)")
    speed = param.Selector(default="as fast as possible", objects=list(SPEEDS),
                           label="Playback speed")
    field = param.Selector(default="induced (u − u∞)", objects=list(FIELDS_SHOWN),
                           label="Streamlines")
    log_time = param.Boolean(default=False, label="Log time axis")
    units = param.Selector(default=UNITS[0], objects=list(UNITS), label="Units")

    def __init__(self, **params):
        super().__init__(**params)
        self.base: dict = {}
        self._loading = False
        self.param.watch(self._preset_chosen, ["preset"])
        self.param.watch(self._edited, list(_WIDGET_FIELDS) + ["unbounded"])
        if self.preset != CUSTOM:
            self.load(presets()[self.preset], preset=self.preset)

    # ---- scene ↔ parameters ------------------------------------------------------------------
    def scene(self) -> Scene:
        """The scene the parameters describe; :class:`SceneError` if it cannot run."""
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
        return Scene(**data)

    def load(self, scene: Scene, preset: str = CUSTOM) -> None:
        """Show ``scene``'s values in the parameters (one batched update)."""
        d = scene.to_dict()
        d.pop("version", None)
        values = {k: d[k] for k in _WIDGET_FIELDS}
        values["unbounded"] = d["W"] is None or d["W"] == "inf"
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
                                               "symmetric", "N")}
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
