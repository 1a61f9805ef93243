"""The paper's scenes (solver.paper; docs/physics.md, "Numbers from the paper"): what our solver
reaches, beside the paper's value and where the paper gives it, with the simulated time, the wall
time and whether ΔX has settled.

    python benchmarks/paper_scenes.py [--quick] [--budget SECONDS] [--only NAME ...]
                                      [--out benchmarks/results/paper_scenes.json]

Three parts, all written to the JSON:

- ``scenes``: free runs. Each runs until ΔX has settled (|ΔU| below ``--settle`` R/τc over the
  last 10 % of the simulated time, and at least ``t_min``), until its ``t_end``, or until its
  wall-time budget runs out; the JSON says which. A scene that has not settled reports the last ΔX
  and is not a reproduction of the paper's number. The W = 2 accuracy table runs for the paper's
  10⁶ × 1e-4 = 100 τc at N = 120, 180, 240 (its ΔX_f, area, perimeter and ν errors at that time).
- ``stationary``: the stationary ΔX of the W = 2 and W = 3 pairs located directly, as the zero of
  ΔU(ΔX) read from held-ΔX relaxations (``solver.analysis``), at several N: what the free runs
  approach (they settle too slowly to be read off, and a free run whose |ΔU| has fallen below
  ``--settle`` may still be far from the zero).
- ``paper_scheme``: the paper's explicit scheme on the same W = 2 scene over a short window at
  N = 120, beside ours over the same window: ΔX agreement and wall time per τc. (Its penalty
  spring limits it to Δt ≈ 2e-5 at N = 120, so one τc is 5e4 explicit steps: the window is
  0.05 τc, and the paper's 100 τc would take days here.)

Nothing is tuned to match.
"""
from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np

from pairflow.solver import paper
from pairflow.solver.analysis import hold_pair, refine_zero
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]

P = paper.REPORTED
PAIR = paper.VESICLE_PAIR
# name, scene options, the paper's number (solver.paper: None where the paper gives a shape, not a
# number); each scene is the paper's except for N and the tolerances
W2 = dict(PAIR, W=P["accuracy W=2"].W, dx0=4.0, tol=1e-5)
SCENES = [
    # the paper's accuracy table (Table I): its runs were 10⁶ steps of 1e-4 = 100 τc
    *[(f"accuracy W=2, N={N}, t=100", dict(W2, N=N, t_end=100.0), P["accuracy W=2"])
      for N in paper.ACCURACY_TABLE],
    ("W=20", dict(PAIR, W=P["W=20"].W, dx0=4.0, N=64), P["W=20"]),
    ("unbounded", dict(PAIR, W=None, dx0=4.0, N=64), P["unbounded"]),
    ("W=3", dict(PAIR, W=P["W=3"].W, dx0=3.9, N=64), P["W=3"]),  # Fig. 8's ΔX_init = 3.9
    ("drops W=6 Ca=0.3", dict(kind="drop", W=6.0, Ca=paper.DROP_CA, dx0=4.0, N=64), P["drops"]),
    # the paper's ΔX_init = 2.2 needs the preset's ellipses turned across the flow
    ("W=13 short branch", dict(preset="W=13 short branch"), P["W=13 short branch"]),
]
# scene options, brackets of the zero (from coarse held-pair samples), the N to check it at
STATIONARY = [
    ("W=2", dict(W2), (4.9, 5.1), (64, 96, 128)),
    ("W=3", dict(W2, W=3.0), (5.7, 6.0), (64, 96)),
    ("W=13 short branch", dict(preset="W=13 short branch", tol=1e-5), (2.8, 3.6), (64,)),
]


def make_scene(opts: dict) -> Scene:
    """A Scene from options, optionally on top of one of ``paper.presets()`` (key ``preset``)."""
    opts = dict(opts)
    name = opts.pop("preset", None)
    return paper.presets()[name].replace(**opts) if name else Scene(**opts)


def settled(sim: Simulation, threshold: float, t_min: float) -> bool:
    t = sim.history.column("t")
    du = sim.history.column("delta_u")
    if t[-1] < t_min:
        return False
    tail = t >= 0.9 * t[-1]
    return bool(np.nanmax(np.abs(du[tail])) < threshold)


def run_scene(name, opts, reported: paper.Reported, budget, t_end, settle, t_min):
    """A free run; a scene with its own ``t_end`` (the accuracy table) runs to it, unsettled."""
    opts = dict(opts)
    fixed_end = "t_end" in opts
    t_end = opts.pop("t_end", t_end)
    sim = Simulation(make_scene(dict(opts, t_end=t_end)))
    t0 = time.perf_counter()
    why = "t_end"
    while sim.state.t < t_end:
        if not sim.advance(min(sim.state.t + 1.0, t_end)):
            why = f"stopped: {sim.stopped}"
            break
        if not fixed_end and settled(sim, settle, t_min):
            why = "settled"
            break
        if time.perf_counter() - t0 > budget:
            why = "wall-time budget"
            break
    wall = time.perf_counter() - t0
    h = sim.history
    row = {
        "scene": name, "options": dict(opts, t_end=t_end), "paper_delta_x": reported.value,
        "paper_source": reported.source,
        "delta_x": sim.delta_x(), "settled": why == "settled", "ended_by": why,
        "t": sim.state.t, "steps": len(h), "wall_s": wall, "tau_per_second": sim.state.t / wall,
        "area_err": float(np.nanmax(h.column("area_err"))),
        "perimeter_err": float(np.nanmax(h.column("perimeter_err"))),
        "nu_err": float(np.nanmax(h.column("nu_err"))),
        "last_delta_u": float(h.column("delta_u")[-1]),
    }
    if reported.key == "accuracy W=2":  # Table I's errors at this N, in percent
        row["paper_errors_percent"] = dict(zip(("area", "perimeter", "nu"),
                                               paper.ACCURACY_TABLE[opts["N"]], strict=True))
    print(f"{name:28s} ΔX = {row['delta_x']:.4f} (paper {reported.value}, {reported.source}) "
          f"at t = {row['t']:.1f} τc, "
          f"{row['ended_by']}, {wall:.0f} s wall, {row['tau_per_second']:.2f} τc/s, "
          f"area err {row['area_err']:.1e}", flush=True)
    return row


def stationary(name: str, opts: dict, bracket, N: int, xtol: float) -> dict:
    """The stationary ΔX of the pair ``opts`` at ``N``: the zero of the held-pair ΔU(ΔX)."""
    t0 = time.perf_counter()
    scene = make_scene(dict(opts, N=N))
    held = []

    def du(x):
        r = hold_pair(scene, x)
        held.append({"delta_x": x, "delta_u": r.delta_u, "error": r.error, "t": r.t,
                     "settled": r.settled})
        return r.delta_u

    try:
        p = refine_zero(du, *bracket, xtol=xtol, max_evals=4)
    except (ValueError, RuntimeError) as e:  # the zero left its bracket, or a held run stopped
        print(f"{name} stationary, N={N}: not located ({e})", flush=True)
        return {"scene": name, "W": scene.W, "N": N, "delta_x": None, "failed": str(e),
                "held": held, "wall_s": time.perf_counter() - t0}
    row = {"scene": name, "W": scene.W, "N": N, "delta_x": p.delta_x, "bracket_error": p.error,
           "stable": p.stable, "held": held, "wall_s": time.perf_counter() - t0}
    print(f"{name} stationary, N={N}: ΔX* = {p.delta_x:.4f} ± {p.error:.4f} "
          f"({'stable' if p.stable else 'unstable'}), {row['wall_s']:.0f} s", flush=True)
    return row


def paper_scheme_window(N: int, window: float) -> dict:
    """Both schemes on the W = 2 scene over ``[0, window]`` τc: ΔX agreement and cost per τc."""
    out = {"N": N, "window_tau": window}
    for scheme in ("paper", "implicit"):
        sim = Simulation(Scene(**dict(W2, N=N, scheme=scheme)))
        t0 = time.perf_counter()
        ok = sim.advance(window)
        wall = time.perf_counter() - t0
        # the paper scheme records a History row per PAPER_SUBSTEPS explicit steps
        steps = round(sim.state.t / sim.dt) if scheme == "paper" else len(sim.history) - 1
        out[scheme] = {"ok": ok, "t": sim.state.t, "delta_x": sim.delta_x(),
                       "steps": steps, "wall_s": wall,
                       "wall_s_per_tau": wall / max(sim.state.t, 1e-300),
                       "area_err": float(sim.history.column("area_err")[-1]),
                       "perimeter_err": float(sim.history.column("perimeter_err")[-1])}
    out["delta_x_difference"] = abs(out["paper"]["delta_x"] - out["implicit"]["delta_x"])
    out["speedup_per_tau"] = out["paper"]["wall_s_per_tau"] / out["implicit"]["wall_s_per_tau"]
    print(f"paper scheme vs ours, W=2 N={N}, {window} τc: ΔX differ by "
          f"{out['delta_x_difference']:.1e}; {out['paper']['wall_s_per_tau']:.0f} vs "
          f"{out['implicit']['wall_s_per_tau']:.1f} wall s per τc "
          f"({out['speedup_per_tau']:.0f}×)", flush=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="60 s of wall time per free scene, N = 64 only for the held pairs")
    ap.add_argument("--budget", type=float, default=1800.0, help="wall seconds per scene")
    ap.add_argument("--t-end", type=float, default=400.0)
    ap.add_argument("--settle", type=float, default=1e-3, help="|ΔU| threshold, R/τc")
    ap.add_argument("--t-min", type=float, default=20.0)
    ap.add_argument("--only", nargs="*",
                    help="scene names (free runs and stationary points) to run; the others' "
                         "results are kept from the existing --out file (default: run all)")
    ap.add_argument("--skip-free", action="store_true",
                    help="keep the free runs of the existing --out file, redo the rest")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "paper_scenes.json"))
    args = ap.parse_args(argv)
    budget = 60.0 if args.quick else args.budget
    out = Path(args.out)
    old = json.loads(out.read_text()) if (args.only or args.skip_free) and out.exists() else {}

    def chosen(name):
        return not args.only or name in args.only

    kept = {r["scene"]: r for r in old.get("scenes", [])}
    rows = []
    for name, opts, reported in SCENES:
        if args.skip_free or not chosen(name):
            if name in kept:
                rows.append(kept[name])
        else:
            rows.append(run_scene(name, opts, reported, budget, args.t_end, args.settle,
                                  args.t_min))
    kept_points = [p for p in old.get("stationary", []) if not chosen(p["scene"])]
    points = kept_points + [stationary(name, opts, bracket, N, xtol=0.005)
                            for name, opts, bracket, Ns in STATIONARY if chosen(name)
                            for N in (Ns[:1] if args.quick else Ns)]
    if args.only and "paper_scheme" in old:
        scheme = old["paper_scheme"]
    else:
        scheme = paper_scheme_window(120, 0.01 if args.quick else 0.05)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "scenes": rows, "stationary": points, "paper_scheme": scheme,
        "budget_s": budget, "settle_threshold": args.settle,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
