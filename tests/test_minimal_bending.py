"""Checks of the independent minimal-bending reference (tests/minimal_bending.py) on its own.

The geometry is measured here from the returned nodes alone, by spectral differentiation, so it
does not reuse the reference's Fourier-sum area or its closed-form energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from minimal_bending import general_ansatz_energy, minimal_bending_energy, minimal_bending_shape

NU = 0.65


def _spectral_geometry(xy: np.ndarray) -> dict[str, float]:
    """Area, perimeter, bending energy, centroid and second moments of the smooth periodic curve
    through ``xy`` (nodes equispaced in the parameter), to spectral accuracy."""
    z = xy[:, 0] + 1j * xy[:, 1]
    m = z.size
    n = np.fft.fftfreq(m, 1.0 / m)
    # The Nyquist mode has no well-defined derivative; it is round-off here anyway.
    n[m // 2] = 0.0
    zhat = np.fft.fft(z)
    dz = np.fft.ifft(1j * n * zhat)
    d2z = np.fft.ifft(-(n**2) * zhat)
    h = 2.0 * np.pi / m
    x, y, dx, dy = z.real, z.imag, dz.real, dz.imag
    speed = np.abs(dz)
    curvature = np.imag(np.conj(dz) * d2z) / speed**3
    area = 0.5 * h * np.sum(x * dy - y * dx)
    return {
        "area": area,
        "perimeter": h * np.sum(speed),
        "speed_spread": (speed.max() - speed.min()) / speed.mean(),
        "energy": 0.5 * h * np.sum(curvature**2 * speed),
        "min_curvature": curvature.min(),
        "cx": h * np.sum(0.5 * x**2 * dy) / area,
        "cy": -h * np.sum(0.5 * y**2 * dx) / area,
        "ixx": h * np.sum(x**3 * dy) / 3.0,
        "iyy": -h * np.sum(y**3 * dx) / 3.0,
        "ixy": 0.5 * h * np.sum(x**2 * y * dy),
    }


def test_circle_has_energy_pi():
    assert abs(minimal_bending_energy(1.0) - math.pi) < 1e-12
    radius = np.hypot(*minimal_bending_shape(1.0, 16, 512).T)
    assert np.max(np.abs(radius - 1.0)) < 1e-12


def test_converged_in_modes_and_points():
    e16 = minimal_bending_energy(NU, 16, 512)
    assert abs(e16 - minimal_bending_energy(NU, 24, 512)) < 1e-10
    assert abs(e16 - minimal_bending_energy(NU, 16, 128)) < 1e-12
    # Four modes are visibly short of convergence; if they were not, the comparison above would
    # not be probing anything.
    assert abs(e16 - minimal_bending_energy(NU, 4, 512)) > 1e-7
    # Rough agreement with the dynamic solver's relaxed value (N = 128), which is not exact.
    assert abs(e16 - 5.49926) < 1e-3


def test_shape_geometry():
    xy = minimal_bending_shape(NU, 16, 512)
    assert xy.shape == (512, 2)
    g = _spectral_geometry(xy)
    assert abs(g["area"] - math.pi) < 1e-10  # positive: counter-clockwise
    assert abs(4.0 * math.pi * g["area"] / g["perimeter"] ** 2 - NU) < 1e-10
    assert g["speed_spread"] < 1e-10  # nodes equispaced in arclength
    assert abs(g["cx"]) < 1e-12 and abs(g["cy"]) < 1e-12
    assert g["ixx"] > 1.5 * g["iyy"] and abs(g["ixy"]) < 1e-12
    assert xy[0, 0] > 0.0 and abs(xy[0, 1]) < 1e-12
    # The curvature of the nodes reproduces the reference's closed-form energy.
    assert abs(g["energy"] - minimal_bending_energy(NU, 16, 512)) < 1e-10
    # At this reduced area the minimiser is the biconcave ("peanut") shape, concave at the waist.
    assert g["min_curvature"] < 0.0


def test_near_circle_limit():
    """Small deformations of the circle: theta = t + a sin(m t) costs E_s - pi = pi/2 m^2 a^2 at
    L = 2 pi and lowers the reduced area by m^2 a^2 / (2 (m^2 - 1)); rescaling to area pi gives
    E = pi + pi (m^2 - 3/2) (1 - nu) + O((1 - nu)^2), softest for m = 2 (m = 1 cannot close)."""
    eps = 1e-6
    slope = (minimal_bending_energy(1.0 - eps) - math.pi) / eps
    assert abs(slope - 2.5 * math.pi) < 1e-5


def test_general_ansatz_is_not_lower():
    # Sixteen unconstrained harmonics contain exactly the symmetric ansatz with eight modes.
    symmetric = minimal_bending_energy(NU, 8, 128)
    general = general_ansatz_energy(NU, harmonics=16, points=128, starts=4, seed=0)
    assert general > symmetric - 1e-9
    # Half of the starts are far from symmetric; reaching the same value shows the search works.
    assert general < symmetric + 1e-9


@pytest.mark.parametrize("nu", [1.2, 0.0, -0.5, float("nan")])
def test_reduced_area_outside_range_is_refused(nu):
    with pytest.raises(ValueError, match="reduced area"):
        minimal_bending_energy(nu)
    with pytest.raises(ValueError, match="reduced area"):
        minimal_bending_shape(nu, 16, 512)


def test_self_intersecting_range_is_refused():
    with pytest.raises(ValueError, match="intersect"):
        minimal_bending_energy(0.2)
