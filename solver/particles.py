"""Particle kinds behind one small interface (:class:`ParticleKind`): what the time stepper, the
run and the paper's scheme need to know of a membrane. This module is the only place that knows
the kinds by name; everything else asks a kind object (``make_kind(name)``) for its behaviour.

A kind supplies, for a curve with its geometry frozen at the start of a step,

- ``stiff_operator(curve, multiplier)``: the (N, N) matrix ``L`` and vector ``f0`` of the force's
  linearisation about the frozen state, ``f ≈ (L ⊗ I₂) X^{n+1} + C λ^{n+1} + f0``: ``L`` acts on
  each component alike (``membrane.per_component``) (``multiplier``: the state's λ, for the terms
  that couple it to the shape);
- ``constraint(curve, reference)``: the multiplier operator ``C`` (force from the Lagrange
  multiplier λ: for vesicles λ is the membrane tension σ), the constraint operator ``D`` and its
  right-hand side ``d`` with ``D X^{n+1} = d`` (empty for kinds without constraints);
- ``force(curve, multiplier)``: the full force density at a state (for explicit evaluation);
- ``after_step(curve, before)``: a correction after a step from ``before`` that does not change
  the shape beyond the step's error (drops: equal arclength and the area the step started with;
  both: the unresolved zigzag mode removed);
- ``energy(curve, multiplier)`` for diagnostics;

and, as plain attributes, what the rest of the code branches on: ``inextensible`` (a local
arclength constraint with one multiplier per node, a conserved perimeter and a reduced area ν set
by the scene) and ``multiplier_size(N)``.

Matrices use the interleaved layout of ``solver.potentials`` (index ``2k + component``). A capsule
(shear-elastic membrane) is one more class with these members: nothing else changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from . import membrane
from .curve import Curve


@dataclass(frozen=True)
class Constraint:
    """``C`` (2N×m): force from the multipliers; ``D`` (m×2N), ``d`` (m,): ``D X^{n+1} = d``."""

    C: np.ndarray
    D: np.ndarray
    d: np.ndarray

    @property
    def m(self) -> int:
        return self.d.shape[0]


class ParticleKind(Protocol):
    """The interface of a particle kind (module docstring)."""

    name: str
    inextensible: bool

    def multiplier_size(self, N: int) -> int:
        """Length of the multiplier λ of a curve of ``N`` nodes (0: no constraint)."""
        ...

    def stiff_operator(self, curve: Curve,
                       multiplier: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        ...

    def constraint(self, curve: Curve, reference_speed: np.ndarray) -> Constraint:
        ...

    def force(self, curve: Curve, multiplier: np.ndarray | None = None) -> np.ndarray:
        ...

    def after_step(self, curve: Curve, before: Curve, theta: np.ndarray | None = None) -> Curve:
        """The correction after a step from ``before``; ``theta``: ``relabelling(curve)`` if the
        caller has it already."""
        ...

    def relabelling(self, curve: Curve) -> np.ndarray | None:
        """The parameters θ_k at which ``after_step`` resamples ``curve``'s own interpolant, or
        None if it keeps the material nodes (a multistep history must be resampled alike)."""
        ...

    def energy(self, curve: Curve, multiplier: np.ndarray | None = None) -> float:
        ...

    def flow_time_scale(self, Ca: float) -> float:
        """How much shorter than at Ca = 10 a held shape relaxes in a flow of capillary number
        ``Ca`` (the factor on the held relaxations of ``solver.branches``)."""
        ...


TENSION_COUPLING = True
"""Linearise the tension's pull on the shape implicitly (``Vesicle.stiff_operator``). False is
the frozen-tension step of docs/stepper.md, kept to measure the difference
(``benchmarks/scaling.py``): it is stable only below Δt ≈ 0.06 τc at W = 6, Ca = 10."""


class Vesicle:
    """Inextensible membrane with bending rigidity κ = 1: paper Eq. (3) in the σ form, its
    multiplier λ ≡ σ the tension (docs/physics.md "Membrane forces"; docs/equations.md "Names").

    ``f = −X_ssss + ∂s(σ X_s)`` (docs/stepper.md) with the tension σ the multiplier of local
    inextensibility ``X_s·∂s u = 0``. Discretely the constraint reads, on the frozen geometry,
    ``X_sⁿ·∂s X^{n+1} = |X_θ|₀ / |X_θ|ⁿ``: to first order that is ``|X_θ^{n+1}| = |X_θ|₀``, so the
    local stretch relaxes back to the reference instead of drifting (the restoring term of
    docs/stepper.md; ``solver.stepper.solve_step`` restores it over ``RESTORE_TIME``). The
    reference is uniform, the perimeter over 2π (``solver.stepper.uniform_reference``): the
    continuous constraint, not the initial polygon's stretch pattern.
    """

    name = "vesicle"
    inextensible = True

    def multiplier_size(self, N: int) -> int:
        return N

    def stiff_operator(self, curve: Curve,
                       multiplier: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bending, plus the tension's coupling to the shape: ``∂s(σ X_s)`` at the new state is
        linearised as ``∂s(σ^{n+1} X_sⁿ) + ∂s(σⁿ ∂s(X^{n+1} − Xⁿ))``. Frozen (the first term
        alone, docs/stepper.md) the tension's pull on the curvature is explicit, and under a
        tension of ~40 κ/R² (W = 6, Ca = 10) that limited the step to Δt ≈ 0.06 τc."""
        L = membrane.bending_scalar_operator(curve)
        if not TENSION_COUPLING or multiplier is None or not np.any(multiplier):
            return L, np.zeros(2 * curve.N)
        T = membrane.tension_stiffness_scalar_operator(curve, multiplier)
        return L + T, -(T @ curve.nodes).ravel()

    def constraint(self, curve: Curve, reference_speed: np.ndarray) -> Constraint:
        return Constraint(membrane.tension_operator(curve),
                          membrane.surface_divergence_operator(curve),
                          reference_speed / curve.speed)

    def force(self, curve: Curve, multiplier: np.ndarray | None = None) -> np.ndarray:
        if multiplier is None:
            raise ValueError("a vesicle's force needs its tension σ (the multiplier)")
        return membrane.vesicle_force(curve, multiplier)

    def after_step(self, curve: Curve, before: Curve, theta: np.ndarray | None = None) -> Curve:
        # the zigzag mode has no bending stiffness in the spectral operators (Curve.without_nyquist)
        return curve.without_nyquist()

    def relabelling(self, curve: Curve) -> None:
        """None: a vesicle's nodes stay material (its inextensibility is a law of them)."""
        return None

    def energy(self, curve: Curve, multiplier: np.ndarray | None = None) -> float:
        """The bending term of paper Eq. (1)."""
        return membrane.bending_energy(curve)

    def flow_time_scale(self, Ca: float) -> float:
        # under flow a vesicle relaxes on the shear time ∝ 1/Ca; in weaker flow bending, on ~τc,
        # takes over
        return min(1.0, 10.0 / Ca)


DROP_AREA_PROJECTION = True
"""After each step, move a drop's nodes uniformly along the normal back to the area it started the
step with (``Curve.with_area``). Incompressibility conserves the area exactly; the discrete step
does not. Measured at W = 6, Ca = 0.3 (the paper's drop pair) over 10 τc without it: an area
drift of 1.8e-5 at N = 64, tol 1e-4: ~8e-6 the N = 64 quadrature (9.8e-6 in all at N = 96) and
~1e-5 the step's O(Δt²) error (at N = 96 it falls to 2.4e-6 at tol 2.5e-5), the
redistribution's share 3e-7; 5.8e-4 over the paper's 400 τc. Each correction is ~2e-8 R,
below the step's own local error (~1e-5 R); its effect on ΔX is measured in docs/physics.md
("Drops"). False keeps the drift (for that measurement). Vesicles keep their area through their
dynamics alone (1.9e-5 over 20 τc at W = 6, Ca = 10)."""


class Drop:
    """Drop with line tension γ = 1: ``f = X_ss = −c n`` (paper Eq. (3), drops); no constraint.
    With plain advection the nodes bunch up; ``after_step`` moves them back to equal arclength
    along the same shape (a tangential correction: docs/physics.md "Drops")."""

    name = "drop"
    inextensible = False

    def __init__(self, gamma: float = 1.0):
        self.gamma = gamma

    def multiplier_size(self, N: int) -> int:
        return 0

    def stiff_operator(self, curve: Curve,
                       multiplier: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return membrane.drop_scalar_operator(curve, self.gamma), np.zeros(2 * curve.N)

    def constraint(self, curve: Curve, reference_speed: np.ndarray) -> Constraint:
        N = curve.N
        return Constraint(np.zeros((2 * N, 0)), np.zeros((0, 2 * N)), np.zeros(0))

    def force(self, curve: Curve, multiplier: np.ndarray | None = None) -> np.ndarray:
        return membrane.drop_force(curve, self.gamma)

    def after_step(self, curve: Curve, before: Curve, theta: np.ndarray | None = None) -> Curve:
        """The paper's tangential redistribution (§II.C.2): equal arclength, same shape; then,
        with ``DROP_AREA_PROJECTION``, the area of ``before`` (the state the step started from).

        The nodes stay material in the normal direction only (paper Eq. (21) up to a tangential
        velocity, and the projection's uniform normal shift of ~2e-8 R per step).
        """
        if theta is None:
            theta = self.relabelling(curve)
        out = curve.resampled_at(theta).without_nyquist()
        return out.with_area(before.area) if DROP_AREA_PROJECTION else out

    def relabelling(self, curve: Curve) -> np.ndarray:
        """The equal-arclength parameters of ``after_step``'s redistribution."""
        return curve.redistribution_parameters()

    def energy(self, curve: Curve, multiplier: np.ndarray | None = None) -> float:
        """Paper Eq. (2): γ times the perimeter."""
        return membrane.line_energy(curve, self.gamma)

    def flow_time_scale(self, Ca: float) -> float:
        # a drop relaxes by its line tension on ~1 τc whatever Ca
        return 1.0


KINDS: dict[str, type[Vesicle] | type[Drop]] = {"vesicle": Vesicle, "drop": Drop}
"""Every particle kind by name: the one list (the Scene's choices, the CLI, the widgets)."""


def make_kind(kind: str | ParticleKind) -> ParticleKind:
    """The particle kind called ``kind`` (a kind object passes through); a clear error lists the
    known ones."""
    if not isinstance(kind, str):
        return kind
    try:
        return KINDS[kind]()
    except KeyError:
        raise ValueError(f"unknown particle kind {kind!r}: expected one of "
                         f"{sorted(KINDS)}") from None
