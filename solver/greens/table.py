"""A table of the smooth part ``F`` of the unit channel's Green's function, for the fast kernel.

``F = Rrem + (1 − χ)(G0 + I)`` (see ``kernels``): for ``|X| ≤ xa`` it is the remainder
``R − images``, whose nearest singularities are second mirror images at least ``W`` from the
channel, so it is analytic with radius ~W in every variable and a uniform grid with local Lagrange
interpolation reaches ~1e-10; over ``xa < |X| < xb`` it blends smoothly into ``G`` itself, which
is below the cut-off tolerance from ``xb`` on. One table (W = 1) serves every width through the
scaling of docs/channel_green.md §6. It is computed by ``fourier.remainder``'s quadrature on a
tensor grid (a matrix product) in a few seconds and cached on disk; ``PAIRFLOW_CACHE_DIR`` moves
the cache.

Accuracy against the reference and cost per pair for other spacings and orders:
``benchmarks/kernels.py`` (``table_tradeoff``); the defaults (spacing 1/32, order 8) give ~4e-10.
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.special import erfc

from . import fourier

# The slowest Papkovich–Fadle mode (docs/channel_green.md §5):
# |G| ≤ DECAY_AMPLITUDE·e^{−DECAY_RATE·|X|/W}.
DECAY_RATE = 4.2123922305
# Measured: max over x2, s of |G|·e^{DECAY_RATE·X} is ≤ 4.3 for X = 1..5 (see tests); 8 is a margin.
DECAY_AMPLITUDE = 8.0
DEFAULT_TOL = 1e-12
BLEND_LENGTH = 4.0
"""Length (in W) over which the closed-form part is switched off before the cut-off: long enough
that the step is smooth at the table's resolution (measured in the blend zone: 1 W with a C^∞ bump
step, 1e-5 errors; 3 W with an erfc step, 2e-8; 4 W, ≤ 1e-9, see tests/test_greens.py)."""


def decay_cutoff(tol: float = DEFAULT_TOL) -> float:
    """|X|/W beyond which ``|G| < tol``, from the slowest decay mode (``xa`` of the kernel).

    Beyond it the flow is u∞ to ``tol`` (paper Eq. (10)).
    """
    if not (1e-16 <= tol < 1.0):
        raise ValueError(f"cut-off tolerance tol={tol!r} must lie in [1e-16, 1) (double precision "
                         "resolves nothing smaller)")
    return math.log(DECAY_AMPLITUDE / tol) / DECAY_RATE


def blend(aX, xa, xb):
    """NumPy twin of ``kernels.blend``: 1 for |X| ≤ xa, 0 for |X| ≥ xb, an erfc step between."""
    aX = np.asarray(aX, dtype=float)
    c = 0.5 * erfc(10.0 * (aX - 0.5 * (xa + xb)) / (xb - xa))
    return np.where(aX <= xa, 1.0, np.where(aX >= xb, 0.0, c))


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
    xa: float
    xb: float


def _cache_dir() -> Path:
    env = os.environ.get("PAIRFLOW_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "pairflow"


def compute_table(tol: float = DEFAULT_TOL, hx: float = 1 / 32, hy: float = 1 / 32,
                  order: int = 8, kmax: float = fourier.REMAINDER_KMAX, panel: float = 0.5,
                  quad_order: int = 16) -> RemainderTable:
    """Evaluate ``F`` on the grid, for X from ``−order/2·hx`` (stencils never need parity) to past
    ``xb`` (grid sums use node pairs up to ``xb + order·hx``)."""
    # the blend ends where |G| < tol: beyond xb, F = G is dropped; inside, G = χ(G0 + I) + F holds
    # exactly (up to interpolation), wherever the blend starts
    xb = decay_cutoff(tol)
    xa = xb - BLEND_LENGTH
    xmax = xb + order * hx
    if xmax * panel > 6.0:
        panel = 6.0 / xmax  # the quadrature panel must resolve cos κX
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
    flat_out = np.empty((len(X), ny * ny, 4))
    flat_out[..., 0] = cos_kX.T @ flat[0] - reg - 1.0
    flat_out[..., 1] = -(sin_kX.T @ flat[1])
    flat_out[..., 2] = -(sin_kX.T @ flat[2])
    flat_out[..., 3] = cos_kX.T @ flat[3] - reg
    out = flat_out.reshape(len(X), ny, ny, 4)
    # beyond xa, blend into G itself: F = Rrem + (1 − χ)(G0 + I)
    far = np.flatnonzero(X > xa)
    Xf = X[far][:, None, None]
    x2, s = y[None, :, None], y[None, None, :]
    g0 = _stokeslet(Xf, x2 - s)
    im = fourier.images(Xf, x2, s)
    w = (1.0 - blend(Xf, xa, xb))
    for c in range(4):
        out[far, :, :, c] += w * (g0[c] + im[c])
    return RemainderTable(np.ascontiguousarray(out), float(X[0]), float(y[0]), hx, hy, order,
                          xa, xb)


def _stokeslet(X, d):
    r2 = X * X + d * d
    lg = -0.5 * np.log(r2)
    return lg + X * X / r2, X * d / r2, X * d / r2, lg + d * d / r2


@lru_cache(maxsize=4)
def remainder_table(tol: float = DEFAULT_TOL, hx: float = 1 / 32, hy: float = 1 / 32,
                    order: int = 8) -> RemainderTable:
    """The table for these parameters, from the disk cache or computed (and cached) once."""
    key = f"v6-{tol!r}-{BLEND_LENGTH}-{hx}-{hy}-{order}-{fourier.REMAINDER_KMAX}"
    name = "remainder-" + hashlib.sha1(key.encode()).hexdigest()[:12] + ".npz"
    path = _cache_dir() / name
    if path.exists():
        try:
            with np.load(path) as z:
                return RemainderTable(z["values"], float(z["x0"]), float(z["y0"]), hx, hy, order,
                                      float(z["xa"]), float(z["xb"]))
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache file is recomputed
    table = compute_table(tol, hx, hy, order)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, values=table.values, x0=table.x0, y0=table.y0, xa=table.xa, xb=table.xb)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home still works, it just recomputes
    return table
