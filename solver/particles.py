"""Particle kinds behind one small interface: what the time stepper needs to know of a membrane.

A kind supplies, for a curve with its geometry frozen at the start of a step,

- ``stiff_operator(curve, multiplier)``: the matrix ``L`` and vector ``f0`` of the force's
  linearisation about the frozen state, ``f ≈ L X^{n+1} + C λ^{n+1} + f0`` (``multiplier``: the
  state's λ, for the terms that couple it to the shape);
- ``constraint(curve, reference)``: the multiplier operator ``C`` (force from the Lagrange
  multiplier λ, e.g. the tension), the constraint operator ``D`` and its right-hand side ``d`` with
  ``D X^{n+1} = d`` (empty for kinds without constraints);
- ``force(curve, multiplier)``: the full force density at a state (for explicit evaluation);
- ``after_step(curve)``: a correction that does not change the shape (drops: equal arclength;
  both: the unresolved zigzag mode removed);
- ``energy(curve, multiplier)`` for diagnostics.

Matrices use the interleaved layout of ``solver.potentials`` (index ``2k + component``). A capsule
(shear-elastic membrane) is one more class with these five methods: nothing else changes.
"""
from __future__ import annotations

from dataclasses import dataclass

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


TENSION_COUPLING = True
"""Linearise the tension's pull on the shape implicitly (``Vesicle.stiff_operator``). False is
the frozen-tension step of stepper-notes.md, kept to measure the difference
(``benchmarks/scaling.py``): it is stable only below Δt ≈ 0.06 τc at W = 6, Ca = 10."""


class Vesicle:
    """Inextensible membrane with bending rigidity κ = 1 (physics.md "Membrane forces").

    ``f = −X_ssss + ∂s(σ X_s)`` (stepper-notes.md) with the tension σ the multiplier of local
    inextensibility ``X_s·∂s u = 0``. Discretely the constraint reads, on the frozen geometry,
    ``X_sⁿ·∂s X^{n+1} = |X_θ|₀ / |X_θ|ⁿ``: to first order that is ``|X_θ^{n+1}| = |X_θ|₀``, so the
    local stretch relaxes back to the initial one every step instead of drifting (the restoring
    term of stepper-notes.md, with no extra parameter).
    """

    name = "vesicle"

    def stiff_operator(self, curve: Curve, multiplier=None):
        """Bending, plus the tension's coupling to the shape: ``∂s(σ X_s)`` at the new state is
        linearised as ``∂s(σ^{n+1} X_sⁿ) + ∂s(σⁿ ∂s(X^{n+1} − Xⁿ))``. Frozen (the first term
        alone, stepper-notes.md) the tension's pull on the curvature is explicit, and under a
        tension of ~40 κ/R² (W = 6, Ca = 10) that limited the step to Δt ≈ 0.06 τc."""
        L = membrane.bending_operator(curve)
        if not TENSION_COUPLING or multiplier is None or not np.any(multiplier):
            return L, np.zeros(2 * curve.N)
        T = membrane.tension_stiffness_operator(curve, multiplier)
        return L + T, -(T @ curve.nodes.ravel())

    def constraint(self, curve: Curve, reference_speed: np.ndarray) -> Constraint:
        return Constraint(membrane.tension_operator(curve),
                          membrane.surface_divergence_operator(curve),
                          reference_speed / curve.speed)

    def force(self, curve: Curve, multiplier) -> np.ndarray:
        return membrane.vesicle_force(curve, multiplier)

    def after_step(self, curve: Curve) -> Curve:
        # the zigzag mode has no bending stiffness in the spectral operators (Curve.without_nyquist)
        return curve.without_nyquist()

    def energy(self, curve: Curve, multiplier=None) -> float:
        return membrane.bending_energy(curve)


class Drop:
    """Drop with line tension γ = 1: ``f = X_ss = −c n``; no constraint. With plain advection the
    nodes bunch up; ``after_step`` moves them back to equal arclength along the same shape
    (a tangential correction: physics.md "Drops")."""

    name = "drop"

    def __init__(self, gamma: float = 1.0):
        self.gamma = gamma

    def stiff_operator(self, curve: Curve, multiplier=None):
        return membrane.drop_operator(curve, self.gamma), np.zeros(2 * curve.N)

    def constraint(self, curve: Curve, reference_speed: np.ndarray) -> Constraint:
        N = curve.N
        return Constraint(np.zeros((2 * N, 0)), np.zeros((0, 2 * N)), np.zeros(0))

    def force(self, curve: Curve, multiplier=None) -> np.ndarray:
        return membrane.drop_force(curve, self.gamma)

    def after_step(self, curve: Curve) -> Curve:
        return curve.redistribute().without_nyquist()

    def energy(self, curve: Curve, multiplier=None) -> float:
        return membrane.line_energy(curve, self.gamma)


KINDS = {"vesicle": Vesicle, "drop": Drop}


def make_kind(name: str):
    """The particle kind called ``name``; a clear error lists the known ones."""
    try:
        return KINDS[name]()
    except KeyError:
        raise ValueError(f"unknown particle kind {name!r}: expected one of {sorted(KINDS)}") from None
