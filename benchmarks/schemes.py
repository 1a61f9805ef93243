"""The two semi-implicit schemes side by side: step doubling (``scheme="implicit"``, the default:
two operator builds and three solves per step) against BDF2 (``scheme="bdf2"``: one and one), on
the error of the pair's motion (issue 13, item 2).

    python benchmarks/schemes.py [--quick] [--out benchmarks/results/schemes.json]

- Vesicles: the W = 6, Ca = 10 pair (ν = 0.65, N = 64, ΔX_init = 4) from t = 0 to 25 τc, start-up
  transient included; the pair moves by 2.86 R. Drops: the W = 6, Ca = 0.3 pair (N = 64) from
  t = 0 to 10 τc; it moves by 0.15 R.
- Error: of the displacement ΔX(T) − ΔX(0) against a reference run at a tight tolerance (both
  schemes' tightest runs are listed, so the reference's own uncertainty shows), and the area
  error at T. Each run also gives its τc per wall second from t = 0 and over its cruise
  (t = 5 … T for vesicles: the pair at the Scene's dt_max after its shapes have relaxed).
- Also (vesicles): both schemes at a larger ``dt_max`` (the Scene's 0.5 caps the cruise's steps).
- Held pair (``held``): the W = 6, Ca = 10 pair held at ΔX = 4.5 (N = 48) by ``hold_pair``; the
  error of its settled ΔU against a tol 1e-6 run of step doubling.
- ``--parts`` runs some of the cases and keeps the others from ``--out``.
- Headline (``speedup_at_error``, at the Scene's ``dt_max``): for each target displacement error
  (``targets``, per case: the drops move 20× less), the wall time each scheme needs,
  interpolated log-log between the runs that bracket the target, and their ratio (implicit over
  bdf2). A target outside a scheme's runs gives null.
- Wall times are single runs on one core (BLAS limited to one thread, as the Simulation does),
  measured one after the other in this process; the ratios are the point.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import time
from pathlib import Path

from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "vesicles": dict(scene=dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.0, N=64), T=25.0,
                     cruise_from=5.0,
                     runs=[("implicit", 1e-4), ("implicit", 1e-5), ("implicit", 1e-6),
                           ("bdf2", 1e-4), ("bdf2", 1e-5), ("bdf2", 1e-6), ("bdf2", 1e-7),
                           ("implicit", 1e-4, 1.0), ("bdf2", 1e-5, 1.0), ("bdf2", 1e-5, 2.0)],
                     reference=("implicit", 2.5e-7), targets=(3e-3, 1e-3, 3e-4, 1e-4)),
    "drops": dict(scene=dict(kind="drop", W=6.0, Ca=0.3, dx0=4.0, N=64), T=10.0,
                  cruise_from=5.0,
                  runs=[("implicit", 1e-4), ("implicit", 1e-5),
                        ("bdf2", 1e-4), ("bdf2", 1e-5), ("bdf2", 1e-6)],
                  reference=("implicit", 1e-6), targets=(3e-5, 1e-5, 3e-6)),
}
HELD = dict(scene=dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.5, N=48),
            runs=[("implicit", 1e-4), ("implicit", 1e-5),
                  ("bdf2", 1e-4), ("bdf2", 1e-5), ("bdf2", 1e-6)],
            reference=("implicit", 1e-6), targets=(1.5e-4, 1e-4, 7e-5))
"""The held pair (``analysis.hold_pair``, its default settling): the error of its settled ΔU, the
other quantity the diagrams are made of. N = 48 keeps the tol 1e-6 reference affordable."""
QUICK = {
    "vesicles": dict(T=6.0, runs=[("implicit", 1e-4), ("bdf2", 1e-4), ("bdf2", 1e-5)],
                     reference=("bdf2", 1e-6)),
    "drops": dict(T=2.0, runs=[("implicit", 1e-4), ("bdf2", 1e-4)], reference=("bdf2", 1e-5)),
}


def timed_run(scene: dict, T: float, cruise_from: float) -> dict:
    """A run of ``Scene(**scene)`` from t = 0 to ``T``: its wall time, τc per wall second from
    t = 0 and over the cruise from ``cruise_from``, its steps and errors (also used by
    ``scaling.py`` and ``versions.py``)."""
    sim = Simulation(Scene(**scene))
    dx0 = sim.delta_x()
    w0 = time.perf_counter()
    assert sim.advance(cruise_from), sim.stopped
    w1 = time.perf_counter()
    n1 = len(sim.history)
    assert sim.advance(T), sim.stopped
    w2 = time.perf_counter()
    h = sim.history
    return {"scheme": sim.scene.scheme, "tol": sim.scene.tol, "dt_max": sim.scene.dt_max,
            "delta_x_end": sim.delta_x(), "displacement": sim.delta_x() - dx0,
            "steps": len(h) - 1, "steps_before_cruise": n1 - 1, "rejected": sim.rejected,
            "wall_s": w2 - w0, "cruise_wall_s": w2 - w1,
            "tau_per_second_from_start": T / (w2 - w0),
            "tau_per_second_cruise": (T - cruise_from) / (w2 - w1),
            "area_err": float(h.column("area_err")[-1]),
            "perimeter_err": float(h.column("perimeter_err")[-1])}


def run(scene: dict, scheme: str, tol: float, T: float, cruise_from: float,
        dt_max: float | None = None) -> dict:
    extra = {} if dt_max is None else {"dt_max": dt_max}
    return timed_run({**scene, "scheme": scheme, "tol": tol, **extra}, T, cruise_from)


def held(scene: dict, scheme: str, tol: float) -> dict:
    from pairflow.solver.analysis import hold_pair
    w0 = time.perf_counter()
    h = hold_pair(Scene(**scene, scheme=scheme, tol=tol))
    return {"scheme": scheme, "tol": tol, "delta_u": h.delta_u, "settling_error": h.error,
            "t_relaxed": h.t, "settled": h.settled, "steps": len(h.simulation.history) - 1,
            "wall_s": time.perf_counter() - w0}


def cost_at(runs: list[dict], target: float, key: str = "displacement_error") -> float | None:
    """Wall time at error ``target`` (``key``), log-log between the bracketing runs."""
    pts = sorted((r[key], r["wall_s"]) for r in runs if r[key] > 0)
    for (e0, w0), (e1, w1) in zip(pts, pts[1:], strict=False):
        if e0 <= target <= e1:
            if e1 == e0:
                return min(w0, w1)
            f = math.log(target / e0) / math.log(e1 / e0)
            return math.exp(math.log(w0) + f * (math.log(w1) - math.log(w0)))
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "schemes.json"))
    ap.add_argument("--parts", nargs="+", choices=[*CASES, "held"], default=[*CASES, "held"],
                    help="cases to run; the others are kept from --out")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    out = Path(args.out)
    result: dict = {"error_metric": "displacement", "cases": {}}
    if set(args.parts) != {*CASES, "held"} and out.exists():
        result = json.loads(out.read_text())
        for key in ("wall_time_s", "peak_rss_MB", "parts_run"):  # of an older invocation
            result.pop(key, None)
    for name, case in CASES.items():
        if name not in args.parts:
            continue
        t_case = time.perf_counter()
        case = {**case, **(QUICK[name] if args.quick else {})}
        T, c0 = case["T"], min(case["cruise_from"], 0.5 * case["T"])
        ref = run(case["scene"], *case["reference"], T, c0)
        print(f"{name}: reference {ref['scheme']} tol {ref['tol']:g}: ΔX({T:g}) = "
              f"{ref['delta_x_end']:.9f} ({ref['steps']} steps, {ref['wall_s']:.1f} s)",
              flush=True)
        rows = []
        for spec in case["runs"]:
            scheme, tol = spec[:2]
            r = run(case["scene"], *spec[:2], T, c0, *spec[2:])
            r["displacement_error"] = abs(r["displacement"] - ref["displacement"])
            rows.append(r)
            print(f"  {scheme:8s} tol {tol:7.1e} dt_max {r['dt_max']:g}: displacement error "
                  f"{r['displacement_error']:.2e}, area {r['area_err']:.1e}, {r['steps']:5d} "
                  f"steps ({r['rejected']} rejected, {r['steps_before_cruise']} before "
                  f"t = {c0:g}), {r['wall_s']:7.2f} s, {r['tau_per_second_from_start']:6.2f} "
                  f"τc/s from t = 0, {r['tau_per_second_cruise']:6.1f} in the cruise",
                  flush=True)
        speedup = {}
        default_dt_max = Scene().dt_max
        for target in case["targets"]:
            # at the Scene's dt_max: the larger-dt_max runs are a separate question
            a = cost_at([r for r in rows if r["scheme"] == "implicit"
                         and r["dt_max"] == default_dt_max], target)
            b = cost_at([r for r in rows if r["scheme"] == "bdf2"
                         and r["dt_max"] == default_dt_max], target)
            speedup[f"{target:g}"] = None if a is None or b is None else a / b
            print(f"  at displacement error {target:g}: implicit "
                  f"{'—' if a is None else f'{a:.2f} s'}, bdf2 {'—' if b is None else f'{b:.2f} s'}"
                  f"{'' if a is None or b is None else f', ratio {a / b:.1f}'}", flush=True)
        result["cases"][name] = {"scene": case["scene"], "T": T, "cruise_from": c0,
                                 "targets": list(case["targets"]),
                                 "reference": ref, "runs": rows, "speedup_at_error": speedup,
                                 "wall_time_s": time.perf_counter() - t_case}
    if "held" in args.parts:
        t_case = time.perf_counter()
        result["held"] = held_case(args.quick)
        result["held"]["wall_time_s"] = time.perf_counter() - t_case
    # of this invocation only: with --parts, the other cases come from an earlier one
    result["last_invocation"] = {
        "parts": list(args.parts), "wall_time_s": time.perf_counter() - t_start,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    result["quick"] = args.quick
    result["machine_note"] = ("one process on a 2-core machine; runs one after the other, BLAS "
                              "on one thread; absolute rates differ between machines by x3-4")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")


def held_case(quick: bool) -> dict:
    """``HELD``: each scheme's settled ΔU against the reference's, and the cost at equal error."""
    runs = HELD["runs"][:3] if quick else HELD["runs"]
    ref = held(HELD["scene"], *(("bdf2", 1e-5) if quick else HELD["reference"]))
    print(f"held pair: reference {ref['scheme']} tol {ref['tol']:g}: ΔU = {ref['delta_u']:.7f} "
          f"± {ref['settling_error']:.1e} ({ref['steps']} steps, {ref['wall_s']:.1f} s)",
          flush=True)
    rows = []
    for scheme, tol in runs:
        r = held(HELD["scene"], scheme, tol)
        r["delta_u_error"] = abs(r["delta_u"] - ref["delta_u"])
        rows.append(r)
        print(f"  {scheme:8s} tol {tol:7.1e}: ΔU = {r['delta_u']:.7f} ± {r['settling_error']:.1e}"
              f" (settling), off by {r['delta_u_error']:.2e}; {r['steps']} steps, "
              f"{r['wall_s']:.1f} s", flush=True)
    speedup = {}
    for target in HELD["targets"]:
        a = cost_at([r for r in rows if r["scheme"] == "implicit"], target, "delta_u_error")
        b = cost_at([r for r in rows if r["scheme"] == "bdf2"], target, "delta_u_error")
        speedup[f"{target:g}"] = None if a is None or b is None else a / b
        print(f"  at ΔU error {target:g}: implicit {'—' if a is None else f'{a:.2f} s'}, bdf2 "
              f"{'—' if b is None else f'{b:.2f} s'}"
              f"{'' if a is None or b is None else f', ratio {a / b:.1f}'}", flush=True)
    return {"scene": HELD["scene"], "targets": list(HELD["targets"]), "reference": ref,
            "runs": rows, "speedup_at_error": speedup,
            "note": "the settling error bounds only the drift still to come; the ΔU error "
                    "against the reference is the time discretisation's"}


if __name__ == "__main__":
    main()
