"""Streamlines as iso-lines of the stream function ψ (``u1 = ∂ψ/∂x2``, ``u2 = −∂ψ/∂x1``).

In 2D incompressible flow the iso-lines of ψ are exactly the streamlines, closed where the flow
recirculates, and neighbouring lines carry equal flux. ψ is built from the boundary-integral
velocity (:func:`solver.potentials.induced_velocity`, whose near-singular correction keeps it
accurate next to membranes, inside particles too) on a grid that is uniform along the channel and
dense across the band the particles span: u1 is integrated across the channel by Simpson's rule
from the bottom edge. Between walls the induced flow vanishes on the wall (ψ = 0 there); in
unbounded flow the bottom edge of the box carries ``ψ(x1) = −∫ u2 dx1``.

Three fields (physics.md): ``induced`` (u − u∞), ``co-moving`` (u − U_pair e1), ``total`` (u).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson, cumulative_trapezoid

from pairflow.solver.curve import Curve
from pairflow.solver.flow import poiseuille, poiseuille_stream
from pairflow.solver.potentials import induced_velocity

MODES = ("induced", "co-moving", "total")
BAND_FRACTION = 0.6  # share of the x2 samples that go to the band the particles span
COARSE = (96, 41)  # (x1, x2) samples while a run is running
FINE = (240, 101)  # ... and once it is paused
NEAR_TOL_COARSE = 1e-4  # the near correction's accuracy: 1e-4 of the velocity is invisible
NEAR_TOL_FINE = 1e-8
N_LEVELS = 12  # iso-lines per sign of ψ (induced field)


@dataclass(frozen=True)
class Field:
    """ψ and |u| of one field on a grid: ``psi[j, i]`` at ``(x1[i], x2[j])``.

    ``x1`` is in the frame co-moving with the pair (the simulation's frame). ``wall_flux`` is
    |ψ(top wall)| / max|ψ| of the induced flow between walls (0 for an exact kernel: force-free
    particles drive no net flux), NaN in unbounded flow. ``levels`` are the iso-values to draw.
    """

    mode: str
    x1: np.ndarray
    x2: np.ndarray
    psi: np.ndarray
    speed: np.ndarray
    levels: np.ndarray
    U_pair: float
    wall_flux: float
    seconds: float


def cross_channel_grid(nodes: np.ndarray, lo_edge: float, hi_edge: float, n: int) -> np.ndarray:
    """``n`` increasing x2 samples from ``lo_edge`` to ``hi_edge`` (both included), dense across
    the band of x2 that ``nodes`` (M, 2) span.

    The velocity has a kink across a membrane and steep gradients near a vesicle's tips: most of
    the samples (``BAND_FRACTION``) go to the band, the spacing growing smoothly (over ≈ 0.3 R)
    to the coarser one the smooth flow near the walls needs (with a uniform grid of the same size
    the no-net-flux check was ten times worse).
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


def box_half_height(W: float | None, nodes: np.ndarray) -> float:
    """Half the height shown: W/2 between walls; in unbounded flow a box around the particles."""
    if W is not None and not math.isinf(W):
        return 0.5 * W
    return max(4.0, 2.5 * float(np.abs(nodes[:, 1]).max()) + 2.0)


def stream_levels(psi: np.ndarray, n: int = N_LEVELS) -> np.ndarray:
    """``2n`` increasing levels of ψ, equally spaced in flux, symmetric about 0, none at 0.

    ψ = 0 holds on whole walls and symmetry lines, where iso-lines are ill-defined: the levels
    sit half a step off it.
    """
    m = float(np.max(np.abs(psi)))
    if not m > 0.0:
        m = 1.0
    return m * (np.arange(-n, n) + 0.5) / n


def banded_levels(psi: np.ndarray, band: np.ndarray, n_band: int = 20,
                  n_outer: int = 8) -> np.ndarray:
    """Levels equally spaced in flux across the particles' band, coarser beyond it.

    In the co-moving and total fields the Poiseuille flux between the pair and the walls dwarfs
    the flux around the particles (at W = 15.25 by ~200×): equal spacing over the whole range
    would leave the bolus and the particles without a single line. ``band`` (bool rows of ψ)
    marks the rows across the particles; ``n_band`` levels span ψ's range there, ``n_outer`` the
    rest of the range on both sides together.
    """
    inner = psi[band] if np.any(band) else psi
    a, b = float(inner.min()), float(inner.max())
    if not b > a:
        b = a + 1.0
    levels = [a + (b - a) * (np.arange(n_band) + 0.5) / n_band]
    lo, hi = float(psi.min()), float(psi.max())
    span = (a - lo) + (hi - b)
    if span > 0 and n_outer > 0:
        step = span / n_outer
        if a - lo > 0.5 * step:
            k = max(int(round((a - lo) / step)), 1)
            levels.append(a - (a - lo) * (np.arange(k) + 0.5) / k)
        if hi - b > 0.5 * step:
            k = max(int(round((hi - b) / step)), 1)
            levels.append(b + (hi - b) * (np.arange(k) + 0.5) / k)
    return np.unique(np.concatenate(levels))


def pair_velocity(history) -> float:
    """U_pair: mean x1-velocity of the particles' centres over the last step of ``history``
    (a :class:`solver.simulation.History`); 0 before the first step."""
    if len(history.rows) < 2:
        return 0.0
    (t0, c0), (t1, c1) = ((history.rows[k][0], history.centroids[k]) for k in (-2, -1))
    if not t1 > t0:
        return 0.0
    return float((np.mean(c1[:, 0]) - np.mean(c0[:, 0])) / (t1 - t0))


def flow_field(curves: list[Curve], forces: list[np.ndarray], kernel, Ca: float,
               W: float | None, mode: str, x_window: tuple[float, float],
               shape: tuple[int, int] = FINE, U_pair: float = 0.0,
               near_tol: float = NEAR_TOL_FINE) -> Field:
    """ψ and |u| of ``mode`` (one of :data:`MODES`) on a grid of ``x_window`` × the channel.

    ``curves`` (in the co-moving frame) and their ``forces`` give the induced flow; ``Ca`` and
    ``W`` the imposed one; ``U_pair`` the frame speed subtracted in the co-moving field.
    """
    if mode not in MODES:
        raise ValueError(f"mode={mode!r}: expected one of {MODES}")
    start = time.perf_counter()
    nx1, nx2 = shape
    nodes = np.concatenate([c.nodes for c in curves])
    walls = W is not None and not math.isinf(W)
    h = box_half_height(W, nodes)
    x1 = np.linspace(x_window[0], x_window[1], nx1)
    x2 = cross_channel_grid(nodes, -h, h, nx2)
    # between walls the wall rows are known (no slip: induced u = 0) and skipped
    rows = slice(1, -1) if walls else slice(None)
    X1, X2 = np.meshgrid(x1, x2[rows])
    targets = np.column_stack((X1.ravel(), X2.ravel()))
    u = np.zeros((nx2, nx1, 2))
    u[rows] = induced_velocity(targets, curves, forces, kernel, tol=near_tol).reshape(
        X1.shape + (2,))
    psi = cumulative_simpson(u[..., 0], x=x2, axis=0, initial=0.0)
    if not walls:
        psi += -cumulative_trapezoid(u[0, :, 1], x=x1, initial=0.0)[None, :]
        wall_flux = float("nan")
    else:
        scale = float(np.max(np.abs(psi)))
        wall_flux = float(np.max(np.abs(psi[-1])) / scale) if scale > 0 else 0.0
    if mode != "induced":
        grid = np.stack(np.meshgrid(x1, x2), axis=-1)
        u += poiseuille(grid, W, Ca)
        psi += poiseuille_stream(grid, W, Ca)
        if mode == "co-moving":
            u[..., 0] -= U_pair
            psi -= U_pair * grid[..., 1]
    speed = np.hypot(u[..., 0], u[..., 1])
    if mode == "induced":
        levels = stream_levels(psi)
    else:
        band = (x2 >= nodes[:, 1].min() - 0.5) & (x2 <= nodes[:, 1].max() + 0.5)
        levels = banded_levels(psi, band)
    return Field(mode, x1, x2, psi, speed, levels, float(U_pair), wall_flux,
                 time.perf_counter() - start)


def uniform_rows(field: Field, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``field.speed`` resampled onto ``n`` equally spaced x2 rows (an image needs them);
    -> (uniform x2, speed)."""
    n = n or len(field.x2)
    y = np.linspace(field.x2[0], field.x2[-1], n)
    j = np.clip(np.searchsorted(field.x2, y) - 1, 0, len(field.x2) - 2)
    w = ((y - field.x2[j]) / (field.x2[j + 1] - field.x2[j]))[:, None]
    return y, (1.0 - w) * field.speed[j] + w * field.speed[j + 1]
