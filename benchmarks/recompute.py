"""The explorer's "Recompute this W", both ways, side by side in one run: continuation from a
shipped Newton diagram's stored states (``stationary.continued_width``, the default where the
states fit the scene) against the held Newton scan of the width (``stationary.width_scan``, which
knows nothing of the diagram), at widths between the diagram's.

    python benchmarks/recompute.py [--diagram static/phase_diagram_vesicle_Ca10.json]
                                   [--W 6.5,12.25,16.5]

For each width: the wall time of each (one process, one BLAS thread, as a scan job runs), the
stationary pairs each finds with stability and pair rate, and the largest ΔX difference of the
pairs they share. Writes ``benchmarks/results/recompute.json``.
"""
from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

from pairflow.solver import diagram_states as DS
from pairflow.solver import stationary as SD
from pairflow.solver.phase_diagram import PhaseDiagram
from pairflow.solver.scene import Scene

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "static" / "phase_diagram_vesicle_Ca10.json"


def _zeros(scan) -> list[dict]:
    return [{"delta_x": z.delta_x, "stable": z.stable, "pair_rate": z.slope, "error": z.error}
            for z in scan.zeros]


def one_width(d: PhaseDiagram, states, W: float) -> dict:
    scene = Scene.from_dict({**d.scene, "W": W, "dx0": 4.0})
    t0 = time.perf_counter()
    cont = SD.continued_width(scene, states, d)
    t_cont = time.perf_counter() - t0
    t0 = time.perf_counter()
    scan = SD.width_scan(scene)
    t_scan = time.perf_counter() - t0
    pairs = [(a, min(scan.zeros, key=lambda z: abs(z.delta_x - a.delta_x)))
             for a in cont.zeros if scan.zeros]
    matched = [(a, b) for a, b in pairs
               if a.stable == b.stable and abs(a.delta_x - b.delta_x) < 0.1]
    return {"W": W, "continuation_s": t_cont, "width_scan_s": t_scan,
            "speedup_continuation_over_scan": t_scan / t_cont,
            "continuation": _zeros(cont), "width_scan": _zeros(scan),
            "continuation_stopped": cont.stopped, "matched": len(matched),
            "max_delta_x_difference": max((abs(a.delta_x - b.delta_x) for a, b in matched),
                                          default=None),
            "max_rate_relative_difference": max((abs(a.slope / b.slope - 1) for a, b in matched),
                                                default=None)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--diagram", type=Path, default=DEFAULT)
    ap.add_argument("--W", default="6.5,12.25,16.5")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "recompute.json")
    args = ap.parse_args(argv)
    d = PhaseDiagram.from_json(args.diagram.read_text())
    states = DS.load(DS.states_path(args.diagram))
    rows = []
    for w in (float(x) for x in args.W.split(",")):
        r = one_width(d, states, w)
        rows.append(r)
        print(f"W = {w:g}: continuation {r['continuation_s']:.1f} s "
              f"({len(r['continuation'])} pairs), width scan {r['width_scan_s']:.1f} s "
              f"({len(r['width_scan'])} pairs): {r['speedup_continuation_over_scan']:.1f}x; "
              f"{r['matched']} matched, max |dΔX| {r['max_delta_x_difference']}", flush=True)
    out = {"diagram": args.diagram.name, "kind": d.kind, "Ca": d.Ca, "N": states.N,
           "widths": rows,
           "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "command": "python benchmarks/recompute.py " + " ".join(argv or [])}
    args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
