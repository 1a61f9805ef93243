"""Trains of vesicles: wall time per step against the number of particles, with and without the
channel kernel's decay cut-off (issue 3, "Many particles").

    python benchmarks/trains.py [--quick] [--out benchmarks/results/trains.json]

Vesicles (ν = 0.65, N = 32) 4.5 R apart in W = 3 at Ca = 10, a fixed step dt = 1e-3 (one accepted
step = a full and two half semi-implicit solves), the median of a few steps after a warm-up one.
Up to ``IMPLICIT_COUPLING_MAX`` particles the coupling is implicit (one dense system); longer
trains couple explicitly, through the other particles' velocity at tⁿ, and skip the particles
beyond the kernel's decay cut-off (7.05 W = 21 R here, so each particle sees at most ~9 others
once the train is longer than that). "Without the cut-off" is the same train in unbounded flow,
where the free-space Stokeslet decays too slowly for any pair to be dropped: that compares the
channel kernel with its cut-off against free space (a different, ~100× cheaper kernel per pair),
so its ratio is not the cut-off's gain; the exponents are the point. The exponents are
least-squares fits of log(time) against log(count) from 16 particles up.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from pairflow.solver.scene import Scene  # noqa: E402
from pairflow.solver.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def median_step_time(scene: Scene, steps: int) -> float:
    """Median wall time of ``steps`` accepted steps of ``scene``, after a warm-up step."""
    sim = Simulation(scene)
    assert sim.step()  # warm-up (compilation, caches)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        assert sim.step(), sim.stopped
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def time_per_step(n: int, steps: int, cutoff: bool) -> float:
    return median_step_time(Scene(kind="vesicle", W=3.0 if cutoff else None, Ca=10.0, N=32,
                                  n_particles=n, dx0=4.5, dt=1e-3), steps)


def exponent(counts, times) -> float:
    sel = [i for i, n in enumerate(counts) if n >= 16]
    return float(np.polyfit(np.log([counts[i] for i in sel]), np.log([times[i] for i in sel]),
                            1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="up to 16 particles, 2 steps each")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "trains.json"))
    args = ap.parse_args(argv)
    counts = [2, 4, 8, 16, 24] if args.quick else [2, 4, 8, 16, 24, 32]
    steps = 2 if args.quick else 4
    rows = []
    for n in counts:
        with_cut = time_per_step(n, steps, True)
        without = time_per_step(n, steps, False)
        rows.append({"particles": n, "s_per_step": with_cut, "s_per_step_unbounded": without,
                     "ratio_unbounded": without / with_cut,
                     "s_per_step_per_particle": with_cut / n})
        print(f"{n:3d} particles: {with_cut * 1e3:8.1f} ms/step with the cut-off, "
              f"{without * 1e3:8.1f} ms unbounded ({without / with_cut:.2f}×), "
              f"{with_cut / n * 1e3:.1f} ms per particle", flush=True)
    e_cut = exponent(counts, [r["s_per_step"] for r in rows])
    e_all = exponent(counts, [r["s_per_step_unbounded"] for r in rows])
    print(f"time ∝ n^{e_cut:.2f} with the cut-off (W = 3), n^{e_all:.2f} without (unbounded); "
          "fits from 16 particles")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "scene": "vesicles ν=0.65, N=32, 4.5 R apart, Ca=10, dt=1e-3 fixed; W=3 (cut-off) or "
                 "unbounded (no cut-off)",
        "rows": rows, "exponent_with_cutoff": e_cut, "exponent_without_cutoff": e_all,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
