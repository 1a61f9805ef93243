"""The imposed flow (docs/physics.md, "Imposed flow"; paper Eq. (6) with Ca of Eq. (18))."""
from __future__ import annotations

import math

import numpy as np


def poiseuille(x: np.ndarray, W: float | None, Ca: float) -> np.ndarray:
    """Poiseuille velocity ``u∞ = Ca (W²/4 − x2²) e1`` at points ``x`` (..., 2), in R/τc: paper
    Eq. (6), ``u_max[1 − (2x2/W)²]``, with ``u_max = Ca·W²/4`` from its Eq. (18).

    ``W=None`` or ``inf`` (unbounded flow) uses the same profile curvature with ``c = 0``:
    ``u∞ = −Ca x2² e1`` (a uniform translation changes neither shapes nor relative motion).
    """
    x = np.asarray(x, dtype=float)
    c = 0.0 if W is None or math.isinf(W) else 0.25 * W * W
    u = np.zeros_like(x)
    u[..., 0] = Ca * (c - x[..., 1] ** 2)
    return u


def poiseuille_stream(x: np.ndarray, W: float | None, Ca: float) -> np.ndarray:
    """Stream function ``ψ∞ = Ca (W² x2/4 − x2³/3)`` of :func:`poiseuille` (``u1 = ∂ψ/∂x2``),
    zero on the centre line (for streamline plots; not in the paper)."""
    x = np.asarray(x, dtype=float)
    c = 0.0 if W is None or math.isinf(W) else 0.25 * W * W
    x2 = x[..., 1]
    return Ca * (c * x2 - x2**3 / 3.0)
