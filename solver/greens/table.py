"""A table of the smooth remainder ``R − images`` of the unit channel, for the fast kernel.

The remainder's nearest singularities are second mirror images, at least ``W`` from the channel, so
it is analytic with radius ~W in every variable and a uniform grid with local Lagrange
interpolation reaches 1e-10. One table (W = 1) serves every width through the scaling of
channel_green.md §6. It is computed by ``fourier.remainder``'s quadrature on a tensor grid (a matrix
product), in about two seconds, and cached on disk; ``PAIRFLOW_CACHE_DIR`` moves the cache.

Accuracy against the reference, measured by ``benchmarks/kernels.py`` (``table_error`` entry):
spacing 1/32 and order 8 give ≤ 2e-10 (see the benchmark's JSON for the figure of the current
defaults).
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import fourier

# The slowest Papkovich–Fadle mode (channel_green.md §5): |G| ≤ DECAY_AMPLITUDE·e^{−DECAY_RATE·|X|/W}.
DECAY_RATE = 4.2123922305
# Measured: max over x2, s of |G|·e^{DECAY_RATE·X} is ≤ 4.3 for X = 1..5 (see tests); 8 is a margin.
DECAY_AMPLITUDE = 8.0
DEFAULT_TOL = 1e-12


def decay_cutoff(tol: float = DEFAULT_TOL) -> float:
    """|X|/W beyond which ``|G| < tol`` (the pair is skipped), from the slowest decay mode."""
    if not (0.0 < tol < 1.0):
        raise ValueError(f"cut-off tolerance tol={tol!r} must lie in (0, 1)")
    return math.log(DECAY_AMPLITUDE / tol) / DECAY_RATE


@dataclass(frozen=True)
class RemainderTable:
    """``values[k, a, b, c]`` = component c (11, 12, 21, 22) of the remainder at
    ``X = x0 + k·hx``, ``x2 = y0 + a·hy``, ``s = y0 + b·hy`` (unit channel).

    The grid overhangs X = 0 and both walls by ``order/2`` ghost nodes so that every stencil is
    centred: the remainder is analytic across the walls (its singularities are ≥ W away), and
    one-sided stencils at the walls would cost an order of magnitude in accuracy."""

    values: np.ndarray
    x0: float
    y0: float
    hx: float
    hy: float
    order: int

    @property
    def xmax(self) -> float:
        """Largest |X| whose interpolation stencil stays inside the table."""
        return self.x0 + (self.values.shape[0] - self.order // 2) * self.hx


def _cache_dir() -> Path:
    env = os.environ.get("PAIRFLOW_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "pairflow"


def compute_table(xmax: float = 8.0, hx: float = 1 / 32, hy: float = 1 / 32, order: int = 8,
                  kmax: float = fourier.REMAINDER_KMAX, panel: float = 0.5,
                  quad_order: int = 16) -> RemainderTable:
    """Evaluate the remainder on the grid (X from ``−order/2·hx`` so stencils never need parity)."""
    ghost = order // 2
    y = np.arange(-ghost, int(round(1.0 / hy)) + ghost + 1) * hy - 0.5
    ny = len(y)
    X = (np.arange(-ghost, int(math.ceil(xmax / hx)) + ghost + 1)) * hx
    k, w = fourier.gauss_panels(kmax, panel, quad_order)
    hat = fourier.remainder_hat(k[:, None, None], y[None, :, None], y[None, None, :])
    wk = w / np.pi
    cos_kX = np.cos(np.outer(k, X)) * wk[:, None]
    sin_kX = np.sin(np.outer(k, X)) * wk[:, None]
    reg = np.sum(w * np.exp(-k) / k)  # the κ-integral of §4's regularising term π e^{−κ}/κ, /π
    flat = [h.reshape(len(k), -1) for h in hat]
    out = np.empty((len(X), ny * ny, 4))
    out[..., 0] = cos_kX.T @ flat[0] - reg - 1.0
    out[..., 1] = -(sin_kX.T @ flat[1])
    out[..., 2] = -(sin_kX.T @ flat[2])
    out[..., 3] = cos_kX.T @ flat[3] - reg
    return RemainderTable(np.ascontiguousarray(out.reshape(len(X), ny, ny, 4)), float(X[0]),
                          float(y[0]), hx, hy, order)


@lru_cache(maxsize=4)
def remainder_table(xmax: float = 8.0, hx: float = 1 / 32, hy: float = 1 / 32,
                    order: int = 8) -> RemainderTable:
    """The table for these parameters, from the disk cache or computed (and cached) once."""
    key = f"v3-{xmax}-{hx}-{hy}-{order}-{fourier.REMAINDER_KMAX}"
    name = "remainder-" + hashlib.sha1(key.encode()).hexdigest()[:12] + ".npz"
    path = _cache_dir() / name
    if path.exists():
        try:
            with np.load(path) as z:
                return RemainderTable(z["values"], float(z["x0"]), float(z["y0"]), hx, hy, order)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache file is recomputed
    table = compute_table(xmax, hx, hy, order)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, values=table.values, x0=table.x0, y0=table.y0)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home still works, it just recomputes
    return table
