"""``exp`` and ``sincos`` as plain arithmetic, inlinable and vectorisable, for the mode factors.

The Papkovich–Fadle factors (``greens.modes``) take two exponentials and two sine–cosine pairs per
point and mode. Through the C library (``math.exp``, ``math.sin``, ``math.cos``: one call each, and
no vector library is linked here) a sine–cosine pair cost 16 ns for arguments below 1 and 33 ns past
it and an exponential 4–9 ns, most of a factor's time, and a loop that calls them does not
vectorise. These two are arithmetic only, so LLVM inlines them and vectorises the loops around them:
in a loop, 1.4–1.6 ns a sine–cosine pair and 1.3 ns an exponential, within 2.2e-16 of the C
library's (measured on 1e5 random arguments per decade, ``|x| ≤ 1e4`` for ``sincos`` and ``|x| ≤
700`` for ``exp``, relative for ``exp``). Their references are NumPy's ``np.sin``, ``np.cos`` and
``np.exp`` (tests/test_modes.py).

The methods are the classical ones (Cody–Waite reduction, as in fdlibm). ``sincos``:
``x = n π/2 + r`` with ``π/2`` split in a 33-bit head, so that ``n · head`` is exact for
``|n| < 2^20``, and a tail; ``|r| ≤ π/4``, where minimax polynomials of degree 13 (sine) and 14
(cosine) are good to an ulp; the quadrant ``n mod 4`` swaps and signs the pair. ``exp``:
``x = n ln 2 + r``, ``|r| ≤ ln 2 / 2``, ``e^r`` by its Taylor polynomial of degree 13 (the
remainder is 4e-18 relative), times ``2^n`` built from its bits.
"""
from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

from .kernels import _JIT

PIO2_HEAD = 1.57079632673412561417e+00
"""π/2 to 33 bits: ``n · PIO2_HEAD`` is exact for ``|n| < 2^20`` (``|x|`` up to ~1.6e6)."""
PIO2_TAIL = 6.07710050650619224932e-11  # π/2 − PIO2_HEAD
TWO_OVER_PI = 6.36619772367581382433e-01
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
S1, S2, S3, S4, S5, S6 = _S
C1, C2, C3, C4, C5, C6 = _C
SINCOS_MAX = 1.0e6
"""Largest ``|x|`` the reduction is trusted for (the head's exactness holds to ~1.6e6). The mode
factors' arguments are ``Im k`` times a height or a distance to a wall (≤ 404 at ``MODES_MAX``:
``Im k`` ≤ 403.7, both ≤ 1 in unit coordinates) plus ``Re k · x1`` (``|Re k|`` ≤ 6.7, ``x1`` the
distance along the channel from the block's phase origin in W): below 1e4 for any block shorter
than 1400 W."""
LOG2E = 1.4426950408889634
LN2_HEAD = 6.93147180369123816490e-01
"""ln 2 to 32 bits: ``n · LN2_HEAD`` is exact for the ``|n| ≤ 1022`` of a finite result."""
LN2_TAIL = 1.90821492927058770002e-10  # ln 2 − LN2_HEAD
EXP_LO = -708.0
"""Below it ``exp`` returns 0 (the true value is < 3.3e-308, subnormal or 0 in double)."""
EXP_HI = 709.0
"""Above it ``exp`` returns inf (the true value passes double's largest, 1.8e308, at 709.78)."""
_TAYLOR = tuple(1.0 / math.factorial(j) for j in range(14))
E0, E1, E2, E3, E4, E5, E6, E7, E8, E9, E10, E11, E12, E13 = _TAYLOR


@intrinsic
def _bits_as_float(typingctx, bits):
    """The float64 whose IEEE bits are the int64 ``bits`` (a reinterpretation, no conversion)."""
    if bits != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@njit(inline="always", **_JIT)
def exp(x):
    """``e^x`` within 2.2e-16 (relative) of the C library's for ``EXP_LO ≤ x ≤ EXP_HI``; 0
    below, inf above, NaN for NaN."""
    y = min(max(x, EXP_LO), EXP_HI)
    n = math.floor(y * LOG2E + 0.5)
    r = (y - n * LN2_HEAD) - n * LN2_TAIL
    p = E0 + r * (E1 + r * (E2 + r * (E3 + r * (E4 + r * (E5 + r * (E6 + r * (E7 + r * (
        E8 + r * (E9 + r * (E10 + r * (E11 + r * (E12 + r * E13))))))))))))
    e = p * _bits_as_float((int(n) + 1023) << 52)  # type: ignore[call-arg]
    if x < EXP_LO:
        e = 0.0
    if x > EXP_HI:
        e = math.inf
    return e


@njit(inline="always", **_JIT)
def sincos(x):
    """``(sin x, cos x)`` for ``|x| ≤ SINCOS_MAX``, within 2.2e-16 of the C library's."""
    n = math.floor(x * TWO_OVER_PI + 0.5)
    r = (x - n * PIO2_HEAD) - n * PIO2_TAIL
    z = r * r
    s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    c = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))))
    q = int(n) & 3
    if q & 1:
        s, c = c, s
    if q & 2:
        s = -s
    if (q + 1) & 2:
        c = -c
    return s, c


@njit(**_JIT)
def sincos_array(x, s, c):
    """``s[i], c[i] = sin x[i], cos x[i]``: ``sincos`` over an array (for tests)."""
    for i in range(x.shape[0]):
        s[i], c[i] = sincos(x[i])


@njit(**_JIT)
def exp_array(x, out):
    """``out[i] = e^{x[i]}``: ``exp`` over an array (for tests)."""
    for i in range(x.shape[0]):
        out[i] = exp(x[i])
