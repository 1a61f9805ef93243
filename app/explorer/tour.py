"""The paper in six steps (issue 16): each step loads its scene (and the runs it compares), says
what to watch, and shows the paper's figure as our solver reproduces it
(``benchmarks/figures.py``; the PNGs ship in ``pairflow.static/figures``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .diagrams import STATIC_DIR

__all__ = ["TourStep", "TOUR", "figure_path"]

_PAIR = dict(kind="vesicle", Ca=10.0, nu=0.65)


@dataclass(frozen=True)
class TourStep:
    title: str
    text: str
    scene: dict
    compare: str | None = None
    """A :data:`~.compare.COMPARE_PRESETS` name, compared beside the scene."""
    figure: str | None = None
    """A PNG of ``benchmarks/figures.py``."""
    paper: str = ""


TOUR: tuple[TourStep, ...] = (
    TourStep(
        "1. Weak confinement: the pair forms",
        "At W = 20 the walls are far. Whatever its start, the pair ends at one stationary "
        "distance: watch the three compared ΔX(t) curves meet. The pair's ΔU(ΔX) crosses zero "
        "from + to −, the sign of a stable pair.",
        dict(_PAIR, W=20.0, dx0=4.0, t_end=100.0), compare="W = 20 from ΔX_init 4, 6 and 8",
        figure="dx_t_W20.png", paper="the paper, Fig. 3: ΔX_f ≈ 2.53 from any start"),
    TourStep(
        "2. Strong confinement: a wider pair",
        "At W = 3 the particles nearly fill the channel, and they pair at a larger distance, "
        "about 5 R. The approach is slow: the walls screen the interaction.",
        dict(_PAIR, W=3.0, dx0=3.9, t_end=400.0),
        figure="dx_t_W3.png", paper="the paper, Fig. 8: ΔX_f ≈ 5"),
    TourStep(
        "3. Two stable branches and an unstable one",
        "At W = 13 two starts on either side of the unstable distance (8.03 in our diagram) end "
        "on different stable branches: from 7 the pair closes to 3.2 (by t ≈ 300), from 10 it "
        "opens towards 23. This is the bistability of the paper. The paper's start 7.75 opens "
        "here: the shape relaxation of the first 5 τc carries the pair 0.5 apart, past 8.03.",
        dict(_PAIR, W=13.0, dx0=7.0, t_end=2000.0),
        compare="W = 13 from ΔX_init 7 and 10 (two branches)",
        figure="du_dx_W13.png",
        paper="the paper, Figs. 12, 13: ≈ 3.4 and ≈ 23, the unstable one between 7.75 and 10"),
    TourStep(
        "4. The fold",
        "Open the phase diagram below. The short stable branch of weak confinement and the "
        "unstable branch meet at a saddle-node fold at W ≈ 12.08. Below it only the long "
        "branch is left, so a pair started close at W = 11 drifts far apart.",
        dict(_PAIR, W=11.0, dx0=4.0, t_end=1000.0),
        figure="phase_diagram_vesicles_Ca10.png",
        paper="the paper, Fig. 14: the fold at W ≈ 12–14"),
    TourStep(
        "5. Screening: slow pairing in a narrow channel",
        "At W = 6 the pair closes by only 1.4 R in 7000 τc, where at W = 15.25 it closes by 7 R "
        "in 120 τc. Press ▶▶ Fast-forward to get there in a few minutes.",
        dict(_PAIR, W=6.0, dx0=10.0, t_end=7000.0, output_dt=5.0),
        figure="dx_t_W15.25_W6.png", paper="the paper, Fig. 15: 1.4 R in ≈ 7000 τc"),
    TourStep(
        "6. Drops pair too",
        "Drops, with a surface tension instead of a membrane, pair in the same way. Their "
        "diagram is qualitatively, and almost quantitatively, the vesicles'.",
        dict(kind="drop", W=6.0, Ca=0.3, dx0=4.0, t_end=100.0),
        figure="phase_diagram_drops_Ca0.3.png", paper="the paper, Fig. 19"),
)
"""The steps, in order (the scenes at the explorer's draft accuracy: the page's choice)."""


def figure_path(name: str | None) -> Path | None:
    """The shipped PNG of a step, or None if it is not there (figures not generated)."""
    if name is None:
        return None
    path = Path(STATIC_DIR) / "figures" / name
    return path if path.exists() else None
