"""The per-step crossing checks: the Numba kernels against their NumPy twins, on contours that do
and do not cross."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver.curve import Curve
from pairflow.solver.intersections import (
    curves_cross,
    curves_cross_reference,
    self_intersects,
    self_intersects_reference,
)


def figure_eight(N):
    t = 2 * np.pi * np.arange(N) / N
    # a lemniscate-like loop pushed to positive area: it crosses itself once near the origin
    return Curve(np.c_[np.sin(t) + 0.3 * np.cos(t), 0.5 * np.sin(2 * t) + 0.1 * np.sin(t)])


@pytest.mark.parametrize("N", [16, 64, 65])
def test_self_intersection_found_and_not_invented(N):
    ellipse = Curve.ellipse_with_reduced_area(0.65, N)
    assert not self_intersects(ellipse) and not self_intersects_reference(ellipse)
    eight = figure_eight(N)
    assert self_intersects_reference(eight)
    assert self_intersects(eight)


@pytest.mark.parametrize("shift,crossing", [((1.0, 0.0), True), ((4.0, 0.0), False),
                                            ((0.5, 1.5), False), ((0.0, 0.2), True)])
def test_two_contours_cross_as_the_reference_says(shift, crossing):
    a = Curve.ellipse_with_reduced_area(0.65, 48)
    b = a.translated(shift)
    assert curves_cross_reference(a, b) is crossing
    assert curves_cross(a, b) is crossing


def test_random_polygons_agree_with_the_reference():
    """Star-shaped polygons with random radii (some cross themselves once perturbed): the kernel
    and the twin agree on every one, and both answers occur."""
    rng = np.random.default_rng(7)
    seen = set()
    for k in range(60):
        N = 24
        t = 2 * np.pi * np.arange(N) / N
        r = 1.0 + (0.3 if k % 2 else 0.05) * rng.standard_normal(N)
        noise = (0.4 if k % 2 else 0.02) * rng.standard_normal((N, 2))
        x = np.c_[r * np.cos(t), r * np.sin(t)] + noise
        try:
            c = Curve(x)
        except ValueError:
            continue  # clockwise after the perturbation
        ref = self_intersects_reference(c)
        assert self_intersects(c) is ref
        seen.add(ref)
        d = Curve(c.nodes + [1.5 + 0.5 * rng.standard_normal(), 0.0])
        assert curves_cross(c, d) is curves_cross_reference(c, d)
    assert seen == {True, False}
