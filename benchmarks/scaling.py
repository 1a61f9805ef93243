"""How the cost grows: time per step against N, against the number of particles (``trains.py``),
simulated τc per wall second of the W = 6 pair at the default accuracy, and the time to compute
one streamline field of the explorer (issue 5, "Scaling").

    python benchmarks/scaling.py [--quick] [--out benchmarks/results/scaling.json]

- N: two vesicles (ν = 0.65, W = 6, Ca = 10, ΔX_init = 4) at a fixed Δt = 1e-3 (one accepted
  step = a full and two half semi-implicit solves, mirror-reduced), median of a few steps after a
  warm-up; the exponent is fitted over N = 64 … 256.
- τc per wall second: the same pair at the Scene defaults (N = 64, tol = 1e-4, adaptive), from
  t = 5 (after the initial relaxation) to t = 25 τc, with its area error at the end.
- Rates (``rates``, issue 13's targets): τc per wall second in that cruise and from t = 0 to 25 τc
  (start-up transient included), for the Scene defaults and for BDF2 at the tolerance that
  matches their accuracy (``SETTINGS``), medians of 3 runs, with their displacement errors
  against ``schemes.json``'s reference.
- Before/after (``before_after``, issue 5's "show the before/after"): the same measurement, side
  by side in this run, with the step's two largest savings switched off one at a time: the
  tension's pull on the shape linearised implicitly (``solver.particles.TENSION_COUPLING`` True,
  the default, against False, the frozen-tension step that is stable only below Δt ≈ 0.06 τc
  here) and the mirror-symmetric half-size solve (``symmetric='auto'``, the default, against
  ``symmetric=False``). Each with its steps, rejected attempts, median Δt and area error at t1;
  the wall time is the median of ``REPEATS`` runs (the steps are deterministic).
- Profile (``profile``): cProfile of one run at the defaults over the same interval, the top
  functions by cumulative and by own time, as fractions of the profiled wall time.
- Streamline frame: the explorer's coarse (running) and fine (paused) ψ fields of that state.
- Particles: ``trains.py``'s measurement (cut-off in W = 3 against unbounded flow).
"""
from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import resource
import statistics
import time
from pathlib import Path

import numpy as np
from schemes import timed_run  # noqa: E402
from trains import median_step_time  # noqa: E402

from pairflow.solver import particles  # noqa: E402
from pairflow.solver.scene import Scene  # noqa: E402
from pairflow.solver.simulation import Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

PAIR = dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.0)
REPEATS = 5
"""Runs per before/after variant; its wall time is their median (the cores are shared)."""


def step_time(N: int, steps: int) -> float:
    return median_step_time(Scene(**PAIR, N=N, dt=1e-3), steps)


def tau_per_second(t0: float, t1: float, profile: bool = False, **options) -> dict:
    """The W = 6 pair (``PAIR`` plus ``options``) from ``t0`` to ``t1``: τc per wall second over
    that interval, its steps, rejected attempts, median Δt and area error at ``t1``."""
    sim = Simulation(Scene(**PAIR, **options))
    assert sim.advance(t0), sim.stopped
    n0, r0 = len(sim.history), sim.rejected
    prof = cProfile.Profile() if profile else None
    w0 = time.perf_counter()
    if prof:
        prof.enable()
    ok = sim.advance(t1)
    if prof:
        prof.disable()
    wall = time.perf_counter() - w0
    assert ok, sim.stopped
    dts = sim.history.column("dt")[n0:]
    out = {"tau_per_second": (t1 - t0) / wall, "wall_s": wall, "steps": len(sim.history) - n0,
           "rejected": sim.rejected - r0, "median_dt": float(np.median(dts)),
           "max_dt": float(np.max(dts)),
           "area_err": float(sim.history.column("area_err")[-1]),
           "t0": t0, "t1": t1, "simulation": sim}
    if prof:
        out["profiler"] = prof
    return out


SETTINGS = {
    "defaults": {},
    "bdf2_at_default_accuracy": dict(scheme="bdf2", tol=1e-5, dt_max=1.0),
}
"""The settings whose rates ``rates`` measures: the Scene defaults (step doubling, tol 1e-4,
dt_max 0.5) and BDF2 at the tolerance that matches their accuracy on this pair (its
displacement and area errors over 0 … 25 τc no larger, ``schemes.json``), with its cruise steps
set by tol instead of dt_max."""


def rates(t_cruise: float, t_end: float, repeats: int) -> dict:
    """For each of ``SETTINGS``: τc per wall second from t = 0 to ``t_end`` (start-up transient
    included) and over the cruise from ``t_cruise``, medians of ``repeats`` runs; the steps, the
    area error and the displacement error against ``schemes.json``'s reference."""
    ref = json.loads((ROOT / "benchmarks" / "results" / "schemes.json").read_text())
    ref_case = ref["cases"]["vesicles"]
    out = {}
    for name, options in SETTINGS.items():
        runs = [timed_run({**PAIR, **options}, t_end, t_cruise) for _ in range(repeats)]
        row = dict(runs[0], options=options,
                   tau_per_second=(t_end - t_cruise) / statistics.median(
                       r["cruise_wall_s"] for r in runs),
                   tau_per_second_from_start=t_end / statistics.median(
                       r["wall_s"] for r in runs),
                   wall_s=statistics.median(r["wall_s"] for r in runs),
                   walls_s=[r["wall_s"] for r in runs])
        del row["tau_per_second_cruise"], row["cruise_wall_s"]
        if t_end == ref_case["T"]:
            row["displacement_error"] = abs(row["displacement"]
                                            - ref_case["reference"]["displacement"])
        out[name] = row
    return {"interval_tau": [0.0, t_cruise, t_end], "repeats": repeats, "settings": out,
            "reference": "benchmarks/results/schemes.json (cases.vesicles.reference)"}


def variant(t0: float, t1: float, repeats: int, coupling: bool = True, **options) -> dict:
    """``tau_per_second`` with ``particles.TENSION_COUPLING = coupling`` (restored after), the
    wall time the median of ``repeats`` runs."""
    saved = particles.TENSION_COUPLING
    particles.TENSION_COUPLING = coupling
    try:
        runs = [tau_per_second(t0, t1, **options) for _ in range(repeats)]
    finally:
        particles.TENSION_COUPLING = saved
    for r in runs:
        r.pop("simulation")
    walls = [r["wall_s"] for r in runs]
    out = dict(runs[0])
    out.update(wall_s=statistics.median(walls), walls_s=walls,
               tau_per_second=(t1 - t0) / statistics.median(walls),
               tension_coupling=coupling, symmetric=options.get("symmetric", "auto"))
    return out


def before_after(t0: float, t1: float, repeats: int) -> dict:
    """The two savings, each switched off alone and both together, against the defaults."""
    new = variant(t0, t1, repeats)
    frozen = variant(t0, t1, repeats, coupling=False)
    full = variant(t0, t1, repeats, symmetric=False)
    neither = variant(t0, t1, repeats, coupling=False, symmetric=False)
    return {"interval_tau": [t0, t1], "repeats": repeats, "defaults": new,
            "frozen_tension": frozen, "no_mirror_reduction": full, "neither": neither,
            "speedup_tension_coupling": new["tau_per_second"] / frozen["tau_per_second"],
            "speedup_mirror_reduction": new["tau_per_second"] / full["tau_per_second"],
            "speedup_both": new["tau_per_second"] / neither["tau_per_second"],
            "note": "W = 6 pair (ν = 0.65, Ca = 10, ΔX_init = 4) at the Scene defaults (N = 64, "
                    "tol = 1e-4, adaptive); each variant switches one saving off (or both); "
                    "wall time the median of the repeats, all in one run on 2 cores shared "
                    "with other work (absolute figures are upper bounds, the ratios are "
                    "measured side by side)"}


def profile_summary(prof: cProfile.Profile, wall: float, top: int = 15) -> dict:
    """The top functions by cumulative and by own time, as fractions of ``wall``."""
    st = pstats.Stats(prof)

    def name(key):
        file, line, fn = key
        rel = file
        for root in (str(ROOT) + "/", "/usr/lib/python3/", "site-packages/"):
            if root in rel:
                rel = rel.split(root, 1)[1]
        return f"{rel}:{line}({fn})" if line else fn

    rows = [(name(k), v[1], v[2], v[3]) for k, v in st.stats.items()]  # ncalls, own, cumulative

    def table(col):
        return [{"function": n, "calls": c, "own_s": own, "cumulative_s": cum,
                 "own_fraction": own / wall, "cumulative_fraction": cum / wall}
                for n, c, own, cum in sorted(rows, key=lambda r: -r[col])[:top]]

    return {"profiled_wall_s": wall, "by_cumulative": table(3), "by_own": table(2)}


def streamline_frame(sim: Simulation, repeats: int) -> dict:
    from pairflow.app.explorer import streamlines
    from pairflow.solver.flowfield import flow_field

    st = sim.state
    forces = [sim.kind.force(c, m) for c, m in zip(st.curves, st.multipliers, strict=True)]
    # the explorer's view: the particles and about W on each side (app.explorer.worker)
    nodes = np.concatenate([c.nodes for c in sim.state.curves])
    half = float(np.abs(nodes[:, 0]).max()) + 0.75 * sim.scene.W
    out = {}
    for name, shape, tol in (("coarse", streamlines.COARSE, streamlines.NEAR_TOL_COARSE),
                             ("fine", streamlines.FINE, streamlines.NEAR_TOL_FINE)):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            flow_field(sim.state.curves, forces, sim.greens, sim.scene.Ca, "induced",
                       (-half, half), shape, near_tol=tol)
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
    t0, t1 = 5.0, 10.0 if args.quick else 25.0
    tps = tau_per_second(t0, t1)
    sim = tps.pop("simulation")
    print(f"W = 6 pair at the defaults: {tps['tau_per_second']:.2f} τc per wall second "
          f"({tps['steps']} steps, median Δt {tps['median_dt']:.3g}, area error "
          f"{tps['area_err']:.1e})", flush=True)
    rt = rates(t0, t1, 1 if args.quick else 3)
    for name, r in rt["settings"].items():
        print(f"{name} ({r['scheme']}, tol {r['tol']:g}, dt_max {r['dt_max']:g}): "
              f"{r['tau_per_second']:.1f} τc/s in the cruise (t = {t0:g} → {t1:g}), "
              f"{r['tau_per_second_from_start']:.1f} from t = 0 ({r['steps']} steps, "
              f"{r['steps_before_cruise']} before t = {t0:g}); displacement error "
              f"{r.get('displacement_error', float('nan')):.1e}, area error "
              f"{r['area_err']:.1e}", flush=True)
    ba = before_after(t0, t1, 1 if args.quick else REPEATS)
    print(f"before/after, t = {t0:g} → {t1:g} τc (median of {ba['repeats']} runs each):")
    for key, label in (("defaults", "defaults (implicit tension, mirror-reduced)"),
                       ("frozen_tension", "TENSION_COUPLING = False (frozen tension)"),
                       ("no_mirror_reduction", "symmetric = False (full system)"),
                       ("neither", "both off")):
        r = ba[key]
        print(f"  {label:44s} {r['tau_per_second']:7.2f} τc/s  {r['wall_s']:6.2f} s  "
              f"{r['steps']:5d} steps ({r['rejected']} rejected)  median Δt "
              f"{r['median_dt']:.3g}  area error {r['area_err']:.1e}", flush=True)
    print(f"  implicit tension: {ba['speedup_tension_coupling']:.1f}×, mirror reduction: "
          f"{ba['speedup_mirror_reduction']:.2f}×, both: {ba['speedup_both']:.1f}×", flush=True)
    prof_run = tau_per_second(t0, t1, profile=True)
    prof_run.pop("simulation")
    prof = profile_summary(prof_run.pop("profiler"), prof_run["wall_s"])
    prof["run"] = prof_run
    prof["note"] = ("cProfile of the W = 6 pair at the defaults over the same interval; its "
                    "overhead makes the profiled wall time longer than the unprofiled one")
    print(f"profile of the defaults, t = {t0:g} → {t1:g} τc ({prof_run['wall_s']:.2f} s under "
          "cProfile); top by cumulative time:")
    for r in prof["by_cumulative"]:
        print(f"  {r['cumulative_fraction']:6.1%} cum {r['own_fraction']:6.1%} own "
              f"{r['calls']:7d}× {r['function']}")
    print("top by own time:")
    for r in prof["by_own"][:8]:
        print(f"  {r['own_fraction']:6.1%} own {r['calls']:7d}× {r['function']}", flush=True)
    frame = streamline_frame(sim, 2 if args.quick else 5)
    print(f"streamline field: coarse {frame['coarse_s'] * 1e3:.0f} ms, fine "
          f"{frame['fine_s'] * 1e3:.0f} ms")
    trains = json.loads((ROOT / "benchmarks" / "results" / "trains.json").read_text())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "per_N": rows, "exponent_N": expo, "tau_per_second": tps["tau_per_second"],
        "tau_per_second_detail": tps,
        "tau_per_second_from_start": rt["settings"]["defaults"]["tau_per_second_from_start"],
        "rates": rt, "before_after": ba, "profile": prof,
        "streamline_frame": frame,
        "particles": {"source": "benchmarks/results/trains.json (python benchmarks/trains.py)",
                      "exponent_with_cutoff": trains["exponent_with_cutoff"],
                      "exponent_without_cutoff": trains["exponent_without_cutoff"]},
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine_note": "2 cores, shared with other computations during the run: absolute "
                        "times are upper bounds; ratios are measured side by side in one run",
    }, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
