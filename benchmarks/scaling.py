"""How the cost grows: time per step against N, against the number of particles (``trains.py``),
simulated τc per wall second of the W = 6 pair at the default accuracy, and the time to compute
one streamline field of the explorer (issue 5, "Scaling").

    python benchmarks/scaling.py [--quick] [--out benchmarks/results/scaling.json]

- N: two vesicles (ν = 0.65, W = 6, Ca = 10, ΔX_init = 4) at a fixed Δt = 1e-3 (one accepted
  step = a full and two half semi-implicit solves, mirror-reduced), median of a few steps after a
  warm-up; the exponent is fitted over N = 64 … 256.
- τc per wall second: the same pair at the Scene defaults (N = 64, tol = 1e-4, adaptive), from
  t = 5 (after the initial relaxation) to t = 25 τc, with its area error at the end.
- Streamline frame: the explorer's coarse (running) and fine (paused) ψ fields of that state.
- Particles: ``trains.py``'s measurement (cut-off in W = 3 against unbounded flow).
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from solver.scene import Scene  # noqa: E402
from solver.simulation import Simulation  # noqa: E402
from trains import median_step_time  # noqa: E402

PAIR = dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.0)


def step_time(N: int, steps: int) -> float:
    return median_step_time(Scene(**PAIR, N=N, dt=1e-3), steps)


def tau_per_second(t0: float, t1: float) -> dict:
    sim = Simulation(Scene(**PAIR))
    assert sim.advance(t0)
    n0, w0 = len(sim.history), time.perf_counter()
    assert sim.advance(t1)
    wall = time.perf_counter() - w0
    return {"tau_per_second": (t1 - t0) / wall, "wall_s": wall, "steps": len(sim.history) - n0,
            "area_err": float(sim.history.column("area_err")[-1]),
            "t0": t0, "t1": t1, "simulation": sim}


def streamline_frame(sim: Simulation, repeats: int) -> dict:
    from app.explorer import streamlines

    forces = [sim.kind.force(c, m) for c, m in zip(sim.state.curves, sim.state.multipliers)]
    # the explorer's view: the particles and about W on each side (app.explorer.worker)
    nodes = np.concatenate([c.nodes for c in sim.state.curves])
    half = float(np.abs(nodes[:, 0]).max()) + 0.75 * sim.scene.W
    out = {}
    for name, shape, tol in (("coarse", streamlines.COARSE, streamlines.NEAR_TOL_COARSE),
                             ("fine", streamlines.FINE, streamlines.NEAR_TOL_FINE)):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            streamlines.flow_field(sim.state.curves, forces, sim.kernel, sim.scene.Ca,
                                   sim.scene.W, "induced", (-half, half), shape=shape,
                                   near_tol=tol)
            times.append(time.perf_counter() - t0)
        out[f"{name}_s"] = statistics.median(times)
        out[f"{name}_grid"] = list(shape)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "scaling.json"))
    args = ap.parse_args(argv)
    Ns = (48, 64, 128) if args.quick else (48, 64, 96, 128, 192, 256)
    rows = []
    for N in Ns:
        s = step_time(N, 2 if args.quick else 4)
        rows.append({"N": N, "s_per_step": s})
        print(f"N = {N:3d}: {s * 1e3:8.1f} ms per step", flush=True)
    fit = [r for r in rows if r["N"] >= 64]
    expo = float(np.polyfit(np.log([r["N"] for r in fit]), np.log([r["s_per_step"] for r in fit]),
                            1)[0])
    print(f"time per step ∝ N^{expo:.2f} (N ≥ 64)")
    tps = tau_per_second(5.0, 10.0 if args.quick else 25.0)
    sim = tps.pop("simulation")
    print(f"W = 6 pair at the defaults: {tps['tau_per_second']:.2f} τc per wall second "
          f"({tps['steps']} steps, area error {tps['area_err']:.1e})", flush=True)
    frame = streamline_frame(sim, 2 if args.quick else 5)
    print(f"streamline field: coarse {frame['coarse_s'] * 1e3:.0f} ms, fine "
          f"{frame['fine_s'] * 1e3:.0f} ms")
    trains = json.loads((ROOT / "benchmarks" / "results" / "trains.json").read_text())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "per_N": rows, "exponent_N": expo, "tau_per_second": tps["tau_per_second"],
        "tau_per_second_detail": tps, "streamline_frame": frame,
        "particles": {"source": "benchmarks/results/trains.json (python benchmarks/trains.py)",
                      "exponent_with_cutoff": trains["exponent_with_cutoff"],
                      "exponent_without_cutoff": trains["exponent_without_cutoff"]},
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
