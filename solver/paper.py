"""The paper's scenes and the numbers it reports, each with the place in the paper it comes from.

Aouane, Farutin, Thiébaud, Benyoussef, Wagner, Misbah, "Hydrodynamic pairing of soft particles in
a confined flow", Phys. Rev. Fluids (2017); docs/physics.md ("Numbers from the paper") restates
them. Figures are numbered in the order the paper shows them (Fig. 3: ΔX(t) at W = 20; Fig. 8:
W = 3; Fig. 12: W = 13; Fig. 14: the full diagram; Fig. 15: W = 15.25 and 6; Fig. 19: drops),
sections as printed (Sec. II C: numerical method; III A, B, C, D: weak confinement, strong
confinement, full phase diagram, capillary number; IV: drops).

- :data:`VESICLE_PAIR`: the paper's vesicle pair (two vesicles, ν = 0.65, Ca = 10);
- :data:`REPORTED`: every number, as a :class:`Reported` (value or bracket, source, scene);
- :data:`ACCURACY_TABLE`: Table I (W = 2, N = 120, 180, 240);
- :func:`presets`: the paper's scenes as :class:`~solver.scene.Scene`;
- :func:`paper_reference`: the number a ΔX(t) plot of a scene can be held against
  (:class:`Reference`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

from .curve import Curve, ellipse_axes_for_reduced_area
from .greens import is_unbounded
from .scene import Scene

__all__ = ["VESICLE_PAIR", "Reported", "REPORTED", "ACCURACY_TABLE", "FOLD", "DROP_CA",
           "SHORT_BRANCH_DX0_MAX", "Reference", "paper_reference", "presets"]

VESICLE_PAIR: dict[str, Any] = dict(kind="vesicle", n_particles=2, nu=0.65, Ca=10.0)
"""The paper's vesicles: a pair (Sec. III), reduced area 0.65 in all its simulations (Sec. II A),
Ca = 10 unless stated (the figure captions, e.g. Figs. 3, 8 and 12)."""
DROP_CA = 0.3
"""The paper's drops: Ca = 0.3, low enough that they do not break up (Sec. IV)."""


@dataclass(frozen=True)
class Reported:
    """One number the paper reports about the pair ``scene`` in a channel of width ``W``.

    ``value`` is a stationary ΔX (in R) unless ``shrink`` is set: then ΔX decreases by ``value``
    within the time ``t`` (τc). ``bracket`` replaces ``value`` where the paper gives a range and
    no number. ``dx0`` is the range of initial distances (ΔX_init, R) the number holds for;
    ``diagram`` marks a number about the diagram as a whole (``W`` does not apply). ``what`` is
    short enough for a plot's label, ``note`` says more.
    """

    key: str
    what: str
    source: str
    W: float | None
    value: float | None = None
    bracket: tuple[float, float] | None = None
    t: float | None = None
    shrink: bool = False
    stable: bool = True
    dx0: tuple[float, float] = (0.0, math.inf)
    diagram: bool = False
    note: str = ""
    scene: dict[str, Any] = field(default_factory=lambda: dict(VESICLE_PAIR))

    def matches(self, scene: Scene) -> bool:
        """Whether ``scene`` is this number's scene (same particles, flow, width, ΔX_init)."""
        if self.diagram:
            return False
        for k, v in self.scene.items():
            have = getattr(scene, k)
            if have != v and not (isinstance(v, float) and abs(have - v) <= 1e-9):
                return False
        if is_unbounded(self.W) or is_unbounded(scene.W):
            same_W = is_unbounded(self.W) and is_unbounded(scene.W)
        else:
            same_W = abs(cast(float, scene.W) - cast(float, self.W)) <= 1e-9
        return same_W and self.dx0[0] <= scene.dx0 < self.dx0[1]


SHORT_BRANCH_DX0_MAX = 8.5
"""At W = 13 the paper's ΔX_init = 2.2, 7.5 and 7.75 end near 3.4 and ΔX_init = 10 near 23
(Fig. 12): an unstable stationary ΔX lies between. 8.5 is a **choice** inside (7.75, 10): the
branch whose number a scene is held against."""

_REPORTED = [
    Reported("accuracy W=2", "ΔX_f = 5.83", "Table I, Sec. II C", W=2.0, value=5.83,
             note="at N = 120, 180 and 240 after 10⁶ steps of 1e-4 τc"),
    Reported("W=20", "ΔX_f ≈ 2.53", "Sec. III A, Fig. 3", W=20.0, value=2.53),
    Reported("unbounded", "ΔX_f ≈ 2.4 (earlier work)", "Sec. III A", W=None, value=2.4,
             note="the paper cites it from an earlier study of unbounded flow"),
    Reported("W=13 short branch", "ΔX_f ≈ 3.4, short branch", "Fig. 12 (right), Sec. III C",
             W=13.0, value=3.4, dx0=(0.0, SHORT_BRANCH_DX0_MAX),
             note="from ΔX_init = 2.2, 7.5 and 7.75"),
    Reported("W=13 long branch", "ΔX ≈ 23 by 25 000 τc, long branch", "Fig. 12 (left), Sec. III C",
             W=13.0, value=23.0, t=25000.0, dx0=(SHORT_BRANCH_DX0_MAX, math.inf),
             note="from ΔX_init = 10, still drifting at 25 000 τc"),
    Reported("W=13 unstable", "unstable ΔX between 7.75 and 10", "Figs. 12, 13, Sec. III C",
             W=13.0, bracket=(7.75, 10.0), stable=False,
             note="no number: the ΔX_init that end on either branch bracket it; Fig. 13's "
                  "point 2"),
    Reported("W=3", "ΔX_f ≈ 5", "Fig. 8, Sec. III B", W=3.0, value=5.0,
             note="from ΔX_init = 3.9 and 6, ellipses or parachutes"),
    Reported("W=6", "ΔX shrinks by ≈ 1.4 in ≈ 7000 τc", "Fig. 15 (c, d), Sec. III C", W=6.0,
             value=1.4, t=7000.0, shrink=True),
    Reported("W=15.25", "ΔX shrinks by ≈ 7.2 in ≈ 120 τc", "Fig. 15 (a, b), Sec. III C",
             W=15.25, value=7.2, t=120.0, shrink=True),
    Reported("weak-confinement branch", "stationary ΔX ≈ 3 at weak confinement",
             "Fig. 7, Sec. III A", W=None, value=3.0, diagram=True),
    Reported("strong-confinement branch", "stationary ΔX from ≈ 4 to ≈ 32 as W grows",
             "Fig. 11, Sec. III B", W=None, bracket=(4.0, 32.0), diagram=True),
    Reported("fold", "fold (saddle-node) at W ≈ 12–14", "Fig. 14, Sec. III C; Fig. 16 (c)",
             W=None, bracket=(12.0, 14.0), diagram=True,
             note="the weak-confinement stable branch meets the unstable one; the bracket is "
                  "the transition region of W (Ca = 5–10), not a ΔX"),
    Reported("drops", "same diagram as the vesicles'", "Fig. 19, Sec. IV", W=None,
             diagram=True, scene=dict(kind="drop", n_particles=2, Ca=DROP_CA),
             note="qualitatively and almost quantitatively; no number"),
]
REPORTED: dict[str, Reported] = {r.key: r for r in _REPORTED}
"""Every number of the paper, by key."""
FOLD = REPORTED["fold"]
"""The fold of the Ca = 10 vesicle diagram: ``bracket`` is the range of W the paper gives."""

ACCURACY_TABLE = {
    # N: relative errors (%) of area, perimeter, reduced area after 10⁶ steps of Δt = 1e-4 τc
    120: (0.07, 0.035, 0.0009),
    180: (0.03, 0.015, 0.0004),
    240: (0.017, 0.008, 0.0003),
}
"""Table I (Sec. II C): two vesicles at W = 2, Ca = 10; ΔX_f = 5.83 at every N; "almost the
same" with Δt = 5e-5."""


# --- the paper's scenes ------------------------------------------------------------------------


def presets() -> dict[str, Scene]:
    """The paper's scenes (new ones at every call), with N = 64 (the paper: 120), Ca = 10.

    Choices where the paper gives no number: ``dx0 = 4`` unless stated (10 for W = 6, as the
    same figure's W = 15.25 runs), ``t_end`` the time the
    paper quotes a result at (else 100 τc, the paper's 10⁶ steps of 1e-4), drops in ``W = 6``.
    The paper's ``ΔX_init = 2.2`` at ``W = 13`` (Fig. 12) cannot start from ellipses along the
    flow (2a = 3.51 > 2.2: they would overlap); that preset starts from the same ellipse turned
    across the flow (a contour).
    """
    a, b = ellipse_axes_for_reduced_area(VESICLE_PAIR["nu"])
    across = Curve.ellipse(b, a, 64).nodes  # semi-axis a along x2
    r = REPORTED
    specs: dict[str, dict[str, Any]] = {
        "accuracy W=2": dict(W=r["accuracy W=2"].W),  # Table I
        "W=20": dict(W=r["W=20"].W),  # Sec. III A
        "unbounded": dict(W=None),  # Sec. III A
        "W=13 short branch": dict(W=13.0, dx0=2.2, shape="contour", contours=[across]),
        "W=13 long branch": dict(W=13.0, dx0=10.0, t_end=r["W=13 long branch"].t,
                                 output_dt=10.0),  # Fig. 12 (left)
        "W=3": dict(W=3.0, dx0=3.9),  # Fig. 8
        # Fig. 15 (c, d): no ΔX_init given; 10 as in (a, b), the same figure's W = 15.25 runs.
        # From 10 the pair closes to 8.644 by 7000 τc (N = 64, tol 1e-3; a shrink of 1.36, the
        # paper's ≈ 1.4), onto the stable zero at 8.625 of our diagram; from 4 it opens to 8.6
        "W=6": dict(W=6.0, dx0=10.0, t_end=r["W=6"].t, output_dt=5.0),
        "W=15.25": dict(W=15.25, dx0=10.0, t_end=r["W=15.25"].t),  # Fig. 15 (a, b)
        "drops Ca=0.3": dict(kind="drop", W=6.0, Ca=DROP_CA),  # Sec. IV
    }
    base = dict(VESICLE_PAIR, N=64)
    return {name: Scene(name=name, **{**base, **spec}) for name, spec in specs.items()}


# --- the reference a ΔX(t) plot is held against ------------------------------------------------


@dataclass(frozen=True)
class Reference:
    """A number the paper reports for a scene: ΔX reaches ``delta_x`` (at ``t`` if given)."""

    delta_x: float
    t: float | None
    text: str


_REFERENCE_KEYS = ("unbounded", "accuracy W=2", "W=20", "W=13 short branch", "W=13 long branch",
                   "W=3", "W=6", "W=15.25")
"""The numbers that are a ΔX a run of the scene reaches (the others are brackets or widths)."""


def paper_reference(scene: Scene) -> Reference | None:
    """The paper's reported ΔX for ``scene`` (:data:`REPORTED`), if it has one.

    Only for the paper's vesicle pair (:data:`VESICLE_PAIR`); the stationary values hold for any
    initial distance on their branch, the timed ones for the quoted ΔX_init.
    """
    for key in _REFERENCE_KEYS:
        r = REPORTED[key]
        if not r.matches(scene) or r.value is None:
            continue
        where = "unbounded flow" if r.W is None else f"W = {r.W:g}"
        text = f"paper, {where}: {r.what} ({r.source.split(',')[0]})"
        return Reference(scene.dx0 - r.value if r.shrink else r.value, r.t, text)
    return None
