"""Shape spectra: the full Jacobian of the held steady equations built with the mirror (half the
differences in the full equations) against the reference that differences every direction twice,
side by side at the same stationary pairs.

    python benchmarks/spectra.py [--out benchmarks/results/spectra.json]

For each case: a held pair relaxed by the stepper, solved by Newton (``steady.stationary_point``),
then ``SteadyProblem.jacobian`` both ways (medians of ``--repeats``) and their largest
difference, and ``steady.shape_spectrum`` both ways (one run each: Jacobian and QZ) with its
leading resolved eigenvalues. Written to the JSON file with the peak memory.
"""
from __future__ import annotations

import argparse
import json
import platform
import resource
import time
from pathlib import Path

import numpy as np

from pairflow.solver import stationary, steady
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    # (name, scene): the W = 3 vesicle pair has the growing antisymmetric mode
    # (tests/test_continuation.py); the W = 6 drops are the paper's drop channel
    ("vesicle pair W=3 N=32", dict(kind="vesicle", W=3.0, Ca=10.0, dx0=6.0, N=32)),
    ("vesicle pair W=3 N=64", dict(kind="vesicle", W=3.0, Ca=10.0, dx0=6.0, N=64)),
    ("drop pair W=6 N=64", dict(kind="drop", W=6.0, Ca=0.3, dx0=4.0, N=64)),
]


def held_state(fields: dict):
    """The scene relaxed for 10 τc, held at its ΔX and solved: (problem, state)."""
    sim = Simulation(Scene(**fields, scheme="bdf2", tol=1e-5, dt_max=1.0))
    if not sim.advance(10.0):
        raise RuntimeError(f"{fields}: {sim.stopped}")
    held = stationary.held_problem(sim)
    state = held.solve()
    if not state.converged:
        raise RuntimeError(f"{fields}: the held solve did not converge ({state.residual:.1e})")
    return held, state


def leading(spectrum, count: int = 6) -> np.ndarray:
    """The ``count`` leading resolved eigenvalues of ``shape_spectrum``'s ``(λ, weight)``."""
    lam, weight = spectrum
    return lam[weight <= steady.GRID_WEIGHT][:count]


def timed(fn, repeats: int):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "spectra.json"))
    args = ap.parse_args(argv)
    rows = []
    for name, fields in CASES:
        problem, state = held_state(fields)
        about = steady.problem_about(problem, state, True)
        y = about.unknowns_at(state)
        t_ref, J_ref = timed(lambda: about.jacobian(y, use_mirror=False), args.repeats)
        t_fast, J_fast = timed(lambda: about.jacobian(y), args.repeats)
        t_spec_ref, spec_ref = timed(
            lambda: steady.shape_spectrum(problem, state, use_mirror=False), 1)
        t_spec, spec = timed(lambda: steady.shape_spectrum(problem, state), 1)
        lam_ref, lam_fast = leading(spec_ref), leading(spec)
        row = {
            "case": name, "mirror": about.mirror, "unknowns": int(y.size),
            "jacobian_reference_s": t_ref, "jacobian_mirror_s": t_fast,
            "speedup": t_ref / t_fast,
            "max_abs_difference": float(np.abs(J_fast - J_ref).max()),
            "max_abs_entry": float(np.abs(J_ref).max()),
            "leading_eigenvalues": [[float(z.real), float(z.imag)] for z in lam_fast],
            # each leading eigenvalue against the nearest of the reference's (a conjugate
            # pair's order is arbitrary)
            "eigenvalue_difference": float(max(np.abs(lam_ref - z).min() for z in lam_fast)),
            "shape_spectrum_reference_s": t_spec_ref, "shape_spectrum_mirror_s": t_spec,
        }
        rows.append(row)
        print(f"{name}: jacobian {t_ref:.2f} s → {t_fast:.2f} s ({row['speedup']:.2f}×), "
              f"|ΔJ| {row['max_abs_difference']:.1e} of {row['max_abs_entry']:.1e}, "
              f"|Δλ| {row['eigenvalue_difference']:.1e}; shape_spectrum {t_spec_ref:.2f} → "
              f"{t_spec:.2f} s; "
              f"λ₀ = {lam_fast[0]:.4f}", flush=True)
    result = {"cases": rows, "repeats": args.repeats, "machine": platform.machine(),
              "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    out = Path(args.out)
    out.write_text(json.dumps(result, indent=1))
    print(f"peak memory {result['peak_rss_MB']:.0f} MB; wrote {out}")


if __name__ == "__main__":
    main()
