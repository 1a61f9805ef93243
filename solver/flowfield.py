"""Velocity and stream function of a scene on a grid (docs/physics.md, "Velocity of every membrane
point" and "Imposed flow"; docs/explorer.md for how the explorer draws them).

The induced velocity is the single-layer potential of the membranes' force densities,
``u − u∞ = (1/4π) Σ ∮ G(x, y)·f(y) ds(y)`` (:func:`.potentials.induced_velocity`, with its
near-singular correction: accurate next to membranes and inside particles too). Three fields:

- ``induced``: ``u − u∞``, the disturbance the particles make;
- ``total``: ``u``, the induced flow plus the imposed Poiseuille flow ``u∞ = Ca (W²/4 − x2²) e1``
  (:func:`.flow.poiseuille`);
- ``co-moving``: ``u − U_pair e1``, the total flow seen from the frame moving with the pair
  (``U_pair``: :func:`pair_velocity`).

In 2D incompressible flow ``u1 = ∂ψ/∂x2``, ``u2 = −∂ψ/∂x1`` define a stream function ψ whose
iso-lines are the streamlines. ψ of the induced flow is u1 integrated across the channel by
Simpson's rule from the bottom edge of the box: between walls the induced flow vanishes on the wall
(no slip, ψ = 0 there, and force-free particles drive no net flux, so ψ returns to 0 on the top
wall: :attr:`FlowField.wall_flux` measures how closely); in unbounded flow the bottom edge
carries ``ψ(x1) = −∫ u2 dx1``. The imposed flow adds its closed-form ψ
(:func:`.flow.poiseuille_stream`) and the frame speed ``−U_pair x2``.

The grid is uniform along the channel and dense across the band the particles span
(:func:`cross_channel_grid`).
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson, cumulative_trapezoid

from .curve import Curve
from .flow import poiseuille, poiseuille_stream
from .greens import is_unbounded
from .potentials import NEAR_TOL, GreensFunction, induced_velocity

__all__ = ["MODES", "BAND_FRACTION", "FlowField", "flow_field", "cross_channel_grid",
           "box_half_height", "pair_velocity"]

MODES = ("induced", "co-moving", "total")
"""The fields :func:`flow_field` computes (see the module's docstring)."""
BAND_FRACTION = 0.6
"""Share of the x2 samples that go to the band the particles span: the velocity has a kink
across a membrane and steep gradients near a vesicle's tips, the flow near the walls is smooth."""


@dataclass(frozen=True)
class FlowField:
    """One field on a grid: ``u[j, i]`` (velocity, 2 components) and ``psi[j, i]`` (stream
    function) at ``(x1[i], x2[j])``.

    ``x1`` is in the frame co-moving with the pair (the simulation's frame). ``wall_flux`` is
    |ψ(top wall)| / max|ψ| of the induced flow between walls (0 for an exact kernel: force-free
    particles drive no net flux), NaN in unbounded flow. ``seconds``: the wall time it took.
    """

    mode: str
    x1: np.ndarray
    x2: np.ndarray
    u: np.ndarray
    psi: np.ndarray
    U_pair: float
    wall_flux: float
    seconds: float

    @property
    def speed(self) -> np.ndarray:
        """|u| on the grid."""
        return np.hypot(self.u[..., 0], self.u[..., 1])


def box_half_height(W: float | None, nodes: np.ndarray) -> float:
    """Half the height of the field's box: W/2 between walls; in unbounded flow a box around
    the particles' ``nodes`` (M, 2), wide enough for the flow around them to have decayed."""
    if is_unbounded(W):
        return max(4.0, 2.5 * float(np.abs(nodes[:, 1]).max()) + 2.0)
    assert W is not None  # for mypy: is_unbounded(None) is True
    return 0.5 * W


def cross_channel_grid(nodes: np.ndarray, lo_edge: float, hi_edge: float, n: int) -> np.ndarray:
    """``n`` increasing x2 samples from ``lo_edge`` to ``hi_edge`` (both included), dense across
    the band of x2 that ``nodes`` (M, 2) span.

    Most of the samples (:data:`BAND_FRACTION`) go to the band, the spacing growing smoothly
    (over ≈ 0.3 R) to the coarser one the smooth flow near the walls needs (with a uniform grid
    of the same size the no-net-flux check was ten times worse).
    """
    lo = max(float(nodes[:, 1].min()) - 0.1, lo_edge)
    hi = min(float(nodes[:, 1].max()) + 0.1, hi_edge)
    s = np.linspace(lo_edge, hi_edge, 4001)
    outside = np.maximum(np.maximum(lo - s, s - hi), 0.0)
    in_band = np.exp(-((outside / 0.3) ** 2))
    width = hi_edge - lo_edge
    ratio = max(BAND_FRACTION / (1.0 - BAND_FRACTION) * (width - (hi - lo)) / (hi - lo), 1.0)
    density = 1.0 + (ratio - 1.0) * in_band
    cdf = np.concatenate(([0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(s))))
    x2 = np.interp(np.linspace(0.0, 1.0, n), cdf / cdf[-1], s)
    x2[0], x2[-1] = lo_edge, hi_edge
    return x2


def pair_velocity(history) -> float:
    """U_pair: mean x1-velocity of the particles' centres over the last step of ``history``
    (a :class:`.simulation.History`); 0 before the first step."""
    if len(history.rows) < 2:
        return 0.0
    (t0, c0), (t1, c1) = ((history.rows[k][0], history.centroids[k]) for k in (-2, -1))
    if not t1 > t0:
        return 0.0
    return float((np.mean(c1[:, 0]) - np.mean(c0[:, 0])) / (t1 - t0))


def flow_field(curves: Sequence[Curve], forces: Sequence[np.ndarray], greens: GreensFunction,
               Ca: float, mode: str, x_window: tuple[float, float], shape: tuple[int, int],
               U_pair: float = 0.0, near_tol: float = NEAR_TOL) -> FlowField:
    """``mode`` (one of :data:`MODES`) on ``shape = (n_x1, n_x2)`` points of ``x_window`` × the
    channel (unbounded: the box of :func:`box_half_height`).

    ``curves`` (in the co-moving frame) and their force densities ``forces`` give the induced
    flow through ``greens`` (the scene's Green's function, which fixes W); ``Ca`` the imposed
    flow; ``U_pair`` the frame speed subtracted in the co-moving field; ``near_tol`` the accuracy
    of the near-singular correction.
    """
    if mode not in MODES:
        raise ValueError(f"mode={mode!r}: expected one of {MODES}")
    start = time.perf_counter()
    nx1, nx2 = shape
    W = greens.W
    walls = not is_unbounded(W)
    nodes = np.concatenate([c.nodes for c in curves])
    h = box_half_height(W, nodes)
    x1 = np.linspace(x_window[0], x_window[1], nx1)
    x2 = cross_channel_grid(nodes, -h, h, nx2)
    # between walls the wall rows are known (no slip: induced u = 0) and skipped
    rows = slice(1, -1) if walls else slice(None)
    X1, X2 = np.meshgrid(x1, x2[rows])
    targets = np.column_stack((X1.ravel(), X2.ravel()))
    u = np.zeros((nx2, nx1, 2))
    u[rows] = induced_velocity(targets, list(curves), list(forces), greens,
                               tol=near_tol).reshape(X1.shape + (2,))
    psi = cumulative_simpson(u[..., 0], x=x2, axis=0, initial=0.0)
    if walls:
        scale = float(np.max(np.abs(psi)))
        wall_flux = float(np.max(np.abs(psi[-1])) / scale) if scale > 0 else 0.0
    else:
        psi += -cumulative_trapezoid(u[0, :, 1], x=x1, initial=0.0)[None, :]
        wall_flux = float("nan")
    if mode != "induced":
        grid = np.stack(np.meshgrid(x1, x2), axis=-1)
        u += poiseuille(grid, W, Ca)
        psi += poiseuille_stream(grid, W, Ca)
        if mode == "co-moving":
            u[..., 0] -= U_pair
            psi -= U_pair * grid[..., 1]
    return FlowField(mode, x1, x2, u, psi, float(U_pair), wall_flux, time.perf_counter() - start)
