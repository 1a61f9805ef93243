"""Streamlines as the explorer draws them: iso-lines of the stream function ψ of a
:class:`solver.flowfield.FlowField`, and |u| as an image underneath.

The field itself (induced, co-moving or total velocity, and its ψ) is physics and lives in
:mod:`solver.flowfield`; this module holds what only the view needs: the grids used while a run
runs and once it is paused, which iso-values of ψ to draw (equal flux between neighbouring
lines), and |u| resampled for an image.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pairflow.solver.flowfield import MODES, FlowField, flow_field

__all__ = ["MODES", "COARSE", "FINE", "NEAR_TOL_COARSE", "NEAR_TOL_FINE", "N_LEVELS", "Field",
           "compute", "stream_levels", "banded_levels", "uniform_rows"]

COARSE = (96, 41)  # (x1, x2) samples while a run is running
FINE = (240, 101)  # ... and once it is paused
NEAR_TOL_COARSE = 1e-4  # the near correction's accuracy: 1e-4 of the velocity is invisible
NEAR_TOL_FINE = 1e-8
N_LEVELS = 12  # iso-lines per sign of ψ (induced field)


@dataclass(frozen=True)
class Field:
    """A flow field and the iso-values of its ψ to draw."""

    flow: FlowField
    levels: np.ndarray

    @property
    def mode(self) -> str:
        return self.flow.mode

    @property
    def seconds(self) -> float:
        return self.flow.seconds


def compute(curves, forces, greens, Ca: float, mode: str, x_window: tuple[float, float],
            fine: bool, U_pair: float = 0.0) -> Field:
    """The field of ``mode`` on the fine (paused) or coarse (running) grid, with its levels."""
    flow = flow_field(curves, forces, greens, Ca, mode, x_window, FINE if fine else COARSE,
                      U_pair=U_pair, near_tol=NEAR_TOL_FINE if fine else NEAR_TOL_COARSE)
    if mode == "induced":
        levels = stream_levels(flow.psi)
    else:
        nodes = np.concatenate([c.nodes for c in curves])
        band = (flow.x2 >= nodes[:, 1].min() - 0.5) & (flow.x2 <= nodes[:, 1].max() + 0.5)
        levels = banded_levels(flow.psi, band)
    return Field(flow, levels)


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


def uniform_rows(flow: FlowField, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``flow.speed`` resampled onto ``n`` equally spaced x2 rows (an image needs them);
    -> (uniform x2, speed)."""
    n = n or len(flow.x2)
    y = np.linspace(flow.x2[0], flow.x2[-1], n)
    j = np.clip(np.searchsorted(flow.x2, y) - 1, 0, len(flow.x2) - 2)
    w = ((y - flow.x2[j]) / (flow.x2[j + 1] - flow.x2[j]))[:, None]
    speed = flow.speed
    return y, (1.0 - w) * speed[j] + w * speed[j + 1]
