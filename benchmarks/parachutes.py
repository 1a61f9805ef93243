"""The lone vesicles' steady shapes ("parachutes") that the explorer's initial-shape comparisons
start from, written to ``static/parachutes.json`` (package data).

    python benchmarks/parachutes.py

For each width of :data:`WIDTHS` (Ca = 10, ν = 0.65, N = 64: the paper's vesicles at the
explorer's draft N), :func:`solver.parachute.lone_steady_shape` and its residual. Shipped rather
than computed per click: a shape takes 0.4-0.8 s, which the server's event loop must not spend
on one tab. ``tests/test_parachute.py`` recomputes one and compares.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from pairflow.solver.parachute import RELAX_TIME, STEADY_TOL, lone_steady_shape, steady_residual

ROOT = Path(__file__).resolve().parents[1]
WIDTHS = (3.0, 6.0, 15.25)
"""The paper's initial-shape comparisons: Figs. 8 (b) (W = 3) and 15 (b, d) (W = 15.25, 6)."""
PAIR = dict(kind="vesicle", Ca=10.0, nu=0.65, N=64)


def main() -> None:
    shapes = []
    for W in WIDTHS:
        start = time.perf_counter()
        curve = lone_steady_shape(PAIR["kind"], W, PAIR["Ca"], PAIR["nu"], PAIR["N"])
        seconds = time.perf_counter() - start
        residual = steady_residual(PAIR["kind"], curve, W, PAIR["Ca"])
        n = curve.nodes
        shapes.append(dict(PAIR, W=W, residual=residual, seconds=round(seconds, 2),
                           length=float(np.ptp(n[:, 0])), height=float(np.ptp(n[:, 1])),
                           contour=[[round(float(x), 12), round(float(y), 12)] for x, y in n]))
        print(f"W = {W:g}: residual {residual:.1e}, {seconds:.2f} s, "
              f"length {np.ptp(n[:, 0]):.3f} R, height {np.ptp(n[:, 1]):.3f} R")
    out = ROOT / "static" / "parachutes.json"
    out.write_text(json.dumps({
        "what": "steady shapes of a lone vesicle on the channel's centreline (solver/parachute.py)",
        "command": "python benchmarks/parachutes.py",
        "relax_time": RELAX_TIME, "steady_tol": STEADY_TOL, "shapes": shapes}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
