"""Why the held relaxations at strong confinement do not settle, and an independent check of the
shape eigenvalues of ``steady.json``: the W = 3.5, Ca = 10 vesicle pair held at the stationary
ΔX* of its Newton point, relaxed in time for 40 τc (the held scans' ``SCAN_T_MAX``).

    python benchmarks/held_oscillation.py [--t-end 40]

The held run (``analysis.hold_pair``'s loop: the pair moved back to ΔX* after every step, the
scene's default scheme and tolerance, mirror symmetry on) records the particles' height (largest
|x2| of their nodes) and the per-step drift. Over t ≥ 10 τc a damped sinusoid
``a·e^{−σt}·cos(ωt + φ) + b + c·t`` is fitted to the height; σ and ω are compared with the
least-damped decaying oscillatory shape eigenvalue that ``benchmarks/steady.py`` stored for this
point. The held run keeps the mirror symmetry; the growing shape modes listed there (+4.9 /τc)
do not show in it. Writes
``benchmarks/results/held_oscillation.json``.
"""
from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
import scipy.optimize

from pairflow.solver.blas import one_blas_thread
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
W, CA = 3.5, 10.0
FIT_FROM = 10.0
"""Start of the fitted window (τc): the initial relaxation from ellipses is over by then."""


def newton_point() -> dict:
    """The farther of the two stable W = 3.5 points of ``steady.json`` (ΔX* ≈ 6.02, on the
    branch through W = 2; the other is at 5.69) and its least-damped decaying oscillatory shape
    eigenvalue."""
    d = json.loads((ROOT / "benchmarks" / "results" / "steady.json").read_text())
    p = max((q for q in d["points"] if q["W"] == W and q["stable"]), key=lambda q: q["delta_x"])
    osc = [(re, im) for re, im in p["eigenvalues"] if im != 0.0 and re < 0.0]
    re, im = max(osc, key=lambda e: e[0])
    return {"delta_x": p["delta_x"], "sigma": -re, "omega": abs(im),
            "source": "benchmarks/results/steady.json (points, W = 3.5, stable)"}


def held_run(delta_x: float, t_end: float) -> dict:
    sim = Simulation(Scene(kind="vesicle", W=W, Ca=CA, dx0=delta_x, t_end=t_end))
    ts, drift, height = [], [], []
    w0 = time.perf_counter()
    with one_blas_thread():
        while sim.state.t < t_end:
            t0 = sim.state.t
            if not sim.step(max_dt=t_end - t0):
                raise RuntimeError(f"the held run stopped: {sim.stopped}")
            d = sim.delta_x() - delta_x
            a, b = sim.state.curves
            sim.state.curves = [a.translated((-0.5 * d, 0.0)), b.translated((0.5 * d, 0.0))]
            ts.append(sim.state.t)
            drift.append(d / (sim.state.t - t0))
            height.append(max(float(np.abs(c.nodes[:, 1]).max()) for c in sim.state.curves))
    return {"t": np.array(ts), "drift": np.array(drift), "height": np.array(height),
            "wall_s": time.perf_counter() - w0, "steps": len(ts)}


def fit(t: np.ndarray, h: np.ndarray, omega0: float) -> dict:
    def model(t, a, sigma, omega, phi, b, c):
        return a * np.exp(-sigma * (t - FIT_FROM)) * np.cos(omega * t + phi) + b + c * t

    sel = t >= FIT_FROM
    ts, hs = t[sel], h[sel]
    best = None
    for phi in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
        try:
            p, _ = scipy.optimize.curve_fit(model, ts, hs, p0=[np.ptp(hs) / 2, 0.05, omega0, phi,
                                                              hs.mean(), 0.0], maxfev=20000)
        except RuntimeError:
            continue
        r = float(np.sqrt(np.mean((model(ts, *p) - hs) ** 2)))
        if best is None or r < best[1]:
            best = (p, r)
    assert best is not None, "no fit converged"
    p, rms = best
    return {"sigma": float(p[1]), "omega": float(abs(p[2])), "amplitude": float(abs(p[0])),
            "rms_residual": rms, "window": [FIT_FROM, float(ts[-1])]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "held_oscillation.json"))
    args = ap.parse_args(argv)
    ref = newton_point()
    run = held_run(ref["delta_x"], args.t_end)
    f = fit(run["t"], run["height"], ref["omega"])
    late = run["t"] > args.t_end - 5.0
    out = {"W": W, "Ca": CA, "kind": "vesicle", "N": 64, "delta_x": ref["delta_x"],
           "t_end": args.t_end, "held": {"wall_s": run["wall_s"], "steps": run["steps"],
                                         "fit": f,
                                         "drift_last_5tau": [float(run["drift"][late].min()),
                                                             float(run["drift"][late].max())]},
           "newton": ref,
           "ratio_sigma_held_over_newton": f["sigma"] / ref["sigma"],
           "ratio_omega_held_over_newton": f["omega"] / ref["omega"],
           "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "command": "python benchmarks/held_oscillation.py"}
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("ratio_sigma_held_over_newton",
                                          "ratio_omega_held_over_newton")}),
          f"held σ = {f['sigma']:.4f}, ω = {f['omega']:.4f}; Newton σ = {ref['sigma']:.4f}, "
          f"ω = {ref['omega']:.4f}; {run['steps']} steps in {run['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
