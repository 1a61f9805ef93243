"""The paper's scenes (physics.md, "Numbers from the paper"): what our solver reaches, beside the
paper's value, with the simulated time, the wall time and whether ΔX has settled.

    python benchmarks/paper_scenes.py [--quick] [--budget SECONDS] [--only NAME ...]
                                      [--out benchmarks/results/paper_scenes.json]

Each scene runs until ΔX has settled (|ΔU| below ``--settle`` R/τc over the last 10 % of the
simulated time, and at least ``t_min``), until its ``t_end``, or until its wall-time budget runs out;
the JSON says which. A scene that has not settled reports the last ΔX and is not a reproduction of
the paper's number. Nothing is tuned to match.
"""
from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver.scene import Scene  # noqa: E402
from solver.simulation import Simulation  # noqa: E402

# name, scene options, the paper's ΔX_f (None where the paper gives a shape, not a number)
SCENES = [
    ("accuracy W=2, N=64", dict(kind="vesicle", W=2.0, Ca=10.0, dx0=4.0, N=64), 5.83),
    ("accuracy W=2, N=128", dict(kind="vesicle", W=2.0, Ca=10.0, dx0=4.0, N=128), 5.83),
    ("W=20", dict(kind="vesicle", W=20.0, Ca=10.0, dx0=4.0, N=64), 2.53),
    ("unbounded", dict(kind="vesicle", W=None, Ca=10.0, dx0=4.0, N=64), 2.4),
    ("W=3", dict(kind="vesicle", W=3.0, Ca=10.0, dx0=3.9, N=64), 5.0),
    ("drops W=6 Ca=0.3", dict(kind="drop", W=6.0, Ca=0.3, dx0=4.0, N=64), None),
]


def settled(sim: Simulation, threshold: float, t_min: float) -> bool:
    t = sim.history.column("t")
    du = sim.history.column("delta_u")
    if t[-1] < t_min:
        return False
    tail = t >= 0.9 * t[-1]
    return bool(np.nanmax(np.abs(du[tail])) < threshold)


def run_scene(name, opts, paper, budget, t_end, settle, t_min):
    scene = Scene(t_end=t_end, **opts)
    sim = Simulation(scene)
    t0 = time.perf_counter()
    why = "t_end"
    while sim.state.t < t_end:
        if not sim.advance(min(sim.state.t + 1.0, t_end)):
            why = f"stopped: {sim.stopped}"
            break
        if settled(sim, settle, t_min):
            why = "settled"
            break
        if time.perf_counter() - t0 > budget:
            why = "wall-time budget"
            break
    wall = time.perf_counter() - t0
    h = sim.history
    row = {
        "scene": name, "options": dict(opts), "paper_delta_x": paper,
        "delta_x": sim.delta_x(), "settled": why == "settled", "ended_by": why,
        "t": sim.state.t, "steps": len(h), "wall_s": wall, "tau_per_second": sim.state.t / wall,
        "area_err": float(np.nanmax(h.column("area_err"))),
        "perimeter_err": float(np.nanmax(h.column("perimeter_err"))),
        "nu_err": float(np.nanmax(h.column("nu_err"))),
        "last_delta_u": float(h.column("delta_u")[-1]),
    }
    print(f"{name:24s} ΔX = {row['delta_x']:.4f} (paper {paper}) at t = {row['t']:.1f} τc, "
          f"{row['ended_by']}, {wall:.0f} s wall, {row['tau_per_second']:.2f} τc/s, "
          f"area err {row['area_err']:.1e}", flush=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="60 s of wall time per scene")
    ap.add_argument("--budget", type=float, default=1800.0, help="wall seconds per scene")
    ap.add_argument("--t-end", type=float, default=400.0)
    ap.add_argument("--settle", type=float, default=1e-3, help="|ΔU| threshold, R/τc")
    ap.add_argument("--t-min", type=float, default=20.0)
    ap.add_argument("--only", nargs="*", help="scene names to run (default: all)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "paper_scenes.json"))
    args = ap.parse_args(argv)
    budget = 60.0 if args.quick else args.budget
    rows = [run_scene(name, opts, paper, budget, args.t_end, args.settle, args.t_min)
            for name, opts, paper in SCENES if not args.only or name in args.only]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "scenes": rows, "budget_s": budget, "settle_threshold": args.settle,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "note": "our semi-implicit scheme only; the paper's explicit scheme (scheme='paper') needs "
                "~3e4 steps per τc at N = 120 and is not run here",
    }, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
