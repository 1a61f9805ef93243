"""Physical units for display: lengths in R and times in τc converted to red-blood-cell units.

The solver works in docs/physics.md's units (lengths in ``R``, the radius of the circle of the
particle's area; times in ``τc = μR³/κ``). For a red blood cell ``R = 3 µm``, ``μ = 1e-3 Pa·s``,
``κ = 1e-19 J`` give ``τc = 0.27 s``; docs/physics.md quotes 0.2–0.3 s and the paper (Sec. III C)
"about 0.1 s" once. :data:`RBC` takes ``τc = 0.25 s``, a **choice** inside that range.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = ["PhysicalUnits", "physical_units", "RBC", "DIMENSIONLESS", "RED_BLOOD_CELL",
           "UNIT_SYSTEMS"]


@dataclass(frozen=True)
class PhysicalUnits:
    """Red-blood-cell units (display only): ``R`` in m, ``τc`` in s."""

    R_m: float = 3e-6
    tau_c_s: float = 0.25

    @property
    def length_um(self) -> float:
        """Micrometres per unit length R."""
        return self.R_m * 1e6

    @property
    def velocity_um_per_s(self) -> float:
        """µm/s per unit velocity R/τc."""
        return self.length_um / self.tau_c_s

    def seconds(self, t: float) -> float:
        """Time ``t`` (τc) in s."""
        return t * self.tau_c_s

    def micrometres(self, x: float) -> float:
        """Length ``x`` (R) in µm."""
        return x * self.length_um

    def shear_rate_per_s(self, Ca: float) -> float:
        """The shear rate γ̇ (1/s) of capillary number ``Ca``: ``Ca = μR³γ̇/κ = γ̇ τc``.

        Paper Eq. (18).
        """
        return Ca / self.tau_c_s


def physical_units(R_um: float = 3.0, tau_c_s: float = 0.25) -> PhysicalUnits:
    """Conversion factors for red blood cells: ``R = 3 µm``, ``τc = 0.25 s`` (a choice).

    ``τc = μR³/κ`` is the time unit of paper Eq. (14).
    """
    for name, v in (("R_um", R_um), ("tau_c_s", tau_c_s)):
        if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
                and v > 0):
            raise ValueError(f"{name}={v!r} must be a positive finite number")
    return PhysicalUnits(R_m=float(R_um) * 1e-6, tau_c_s=float(tau_c_s))


RBC = physical_units()
"""The red-blood-cell units the explorer displays (``R = 3 µm``, ``τc = 0.25 s``)."""
DIMENSIONLESS = "dimensionless (R, τc)"
RED_BLOOD_CELL = "red blood cell (µm, s)"
UNIT_SYSTEMS = (DIMENSIONLESS, RED_BLOOD_CELL)
"""The unit systems a display offers, by their labels (the explorer's ``units`` choice)."""
