"""The phase diagrams of issue 6, computed with ``pairflow sweep`` (held-pair scans on a Dask
LocalCluster), compared with the paper, and shipped to the explorer.

    python benchmarks/phase_diagram.py [--quick] [--parts ca10,ca100,drops,ca_path,convergence]
                                       [--work runs/phase_diagram] [--workers 2]

Parts (each a ``pairflow sweep`` into ``WORK/<part>``, resumable: run again to finish an
interrupted part; a part's wall time is only a measurement when all its tasks were computed in
that run, which the JSON says under ``computed`` / ``reused``):

- ``ca10``: vesicles (ν = 0.65), Ca = 10, 24 widths from 2 to 20 (denser near the fold);
- ``ca10_bdf2``: the same with ``--scheme bdf2 --tol 1e-5`` (issue 13's step: at that tol it
  holds ΔU more accurately than step doubling at 1e-4, docs/stepper.md), side by side with
  ``ca10`` in one run (``ca10_schemes``: both wall times, their ratio, the zeros compared);
- ``ca100``: the same at Ca = 100, N = 96 (at N = 64 the strong flow's area errors reach 1e-2;
  fewer widths: each costs ~5× more);
- ``drops``: drops at Ca = 0.3, widths 3 to 20 (a drop of radius 1 does not fit W < 3);
- ``ca_path``: W = 13 at Ca = 5, 10, 25, 50, 100, the branches continued in Ca;
- ``convergence``: W = 3, 13, 20 at N = 96 against N = 64 (the diagram's resolution error).

Writes ``benchmarks/results/phase_diagram.json`` (every stationary point under ``branches`` as
``{kind, Ca, W, delta_x, stable, error, branch}``, ``folds``, the Ca = 10 diagram's wall time under
``wall_time_s``, the comparison with the paper's numbers (solver.paper, each with its source), the
convergence and the Ca path). The explorer's diagrams in ``static/`` are Newton diagrams, made
by ``python benchmarks/steady.py --static``; this benchmark is their held-relaxation check.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import time
from pathlib import Path

from pairflow.app import sweep_cli
from pairflow.solver import branches, paper, sweep

ROOT = Path(__file__).resolve().parents[1]

CA10_W = "2,2.5,3,3.5,4,5,6,7,8,9,10,11,11.5,12,12.5,13,13.5,14,15,16,17,18,19,20"
PARTS = {
    "ca10": dict(kind="vesicle", Ca="10", W=CA10_W),
    "ca10_bdf2": dict(kind="vesicle", Ca="10", W=CA10_W, scheme="bdf2", tol="1e-5"),
    "ca100": dict(kind="vesicle", Ca="100", W="2,3,4,6,8,10,11,12,13,14,16,18,20", N=96),
    "drops": dict(kind="drop", Ca="0.3", W="3,4,5,6,8,10,11,12,13,14,16,18,20"),
    "ca_path": dict(kind="vesicle", Ca="5,10,25,50,100", W="13"),
    "convergence": dict(kind="vesicle", Ca="10", W="3,13,20", N=96),
}
QUICK = {
    "ca10": dict(kind="vesicle", Ca="10", W="12,13"),
    "ca10_bdf2": dict(kind="vesicle", Ca="10", W="12,13", scheme="bdf2", tol="1e-5"),
    "ca100": dict(kind="vesicle", Ca="100", W="13"),
    "drops": dict(kind="drop", Ca="0.3", W="13"),
    "ca_path": dict(kind="vesicle", Ca="10,25", W="13"),
    "convergence": dict(kind="vesicle", Ca="10", W="13", N=96),
}

# the paper's numbers (solver.paper) and where on our diagram to look for each: the stationary
# point of that width and stability nearest to ``near``
COMPARE = [("W=20", 2.5), ("W=13 short branch", 3.3), ("W=13 long branch", 23.0),
           ("W=13 unstable", 8.9), ("W=3", 5.5), ("accuracy W=2", 5.5)]


def paper_value(r: paper.Reported):
    """The paper's number, or its bracket as text where it gives no number."""
    if r.value is not None:
        return r.value
    lo, hi = r.bracket or (math.nan, math.nan)
    return f"{lo:g}–{hi:g}"


def paper_rows() -> list[dict]:
    rows = []
    for key, near in COMPARE:
        r = paper.REPORTED[key]
        rows.append({"what": f"W = {r.W:g}, {'stable' if r.stable else 'unstable'}: {r.what}",
                     "source": r.source, "W": r.W, "paper": paper_value(r), "near": near,
                     "stable": r.stable})
    return rows


def run_part(name: str, spec: dict, work: Path, workers: int) -> dict:
    """``pairflow sweep --kind K --Ca C --W WS [--N N] [--scheme S] [--tol T] [--no-folds] --out
    WORK/name`` (the same parsing and code path as the command line)."""
    from pairflow.app.cli import build_parser

    argv = ["sweep", "--kind", spec["kind"], "--Ca", spec["Ca"], "--W", spec["W"],
            "--out", str(work / name), "--workers", str(workers)]
    for option in ("N", "scheme", "tol"):
        if option in spec:
            argv += [f"--{option}", str(spec[option])]
    if name in ("ca_path", "convergence"):
        argv += ["--no-folds"]
    print("pairflow " + " ".join(argv), flush=True)
    ns = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    summary = sweep_cli.run_sweep(sweep.specs_from_args(ns), ns.out, None, workers, True,
                                  not ns.no_folds)
    wall = time.perf_counter() - t0
    sweep_cli.print_summary(summary)
    n = summary["tasks"]
    return {"summary": summary, "wall_s": wall, "computed": summary["computed"],
            "reused": n - summary["computed"] - len(summary["failures"]),
            "failures": [f"{s['task']} W={s['scene']['W']} Ca={s['scene']['Ca']}: {e}"
                         for s, e in summary["failures"]]}


def compare_schemes(sd: dict, bdf2: dict) -> dict:
    """The Ca = 10 diagram by step doubling (``ca10``) against BDF2 (``ca10_bdf2``): wall times,
    their ratio, and each step-doubling zero against the BDF2 zero of the same width and
    stability nearest to it, the difference over the larger of their two bars."""
    a = [p for d in sd["diagrams"] for p in d["points"]]
    b = [p for d in bdf2["diagrams"] for p in d["points"]]
    zeros = []
    for p in a:
        q = nearest(b, p["W"], p["delta_x"], p["stable"])
        if q is not None:
            zeros.append({"W": p["W"], "stable": p["stable"], "implicit": p["delta_x"],
                          "bdf2": q["delta_x"], "difference": q["delta_x"] - p["delta_x"],
                          "bars": abs(q["delta_x"] - p["delta_x"]) / max(p["error"], q["error"])})
    return {"schemes": [{k: part["spec"].get(k, v) for k, v in
                         (("scheme", "implicit"), ("tol", "1e-4"))} | {"wall_s": part["wall_s"]}
                        for part in (sd, bdf2)],
            "speedup": sd["wall_s"] / bdf2["wall_s"],
            "measured_side_by_side": sd["reused"] == 0 and bdf2["reused"] == 0,
            "zeros_implicit": len(a), "zeros_bdf2": len(b), "matched": len(zeros),
            "within_bars": sum(z["bars"] <= 1.0 for z in zeros), "zeros": zeros}


def nearest(points, W, near, stable=True):
    cands = [p for p in points if p["W"] == W and p["stable"] == stable]
    return min(cands, key=lambda p: abs(p["delta_x"] - near), default=None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--parts", default=",".join(PARTS))
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "phase_diagram")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" /
                    "phase_diagram.json")
    args = ap.parse_args(argv)
    table = QUICK if args.quick else PARTS
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    out = json.loads(args.out.read_text()) if args.out.exists() and not args.quick else {}
    out.setdefault("parts", {})
    for name in parts:
        r = run_part(name, table[name], args.work, args.workers)
        dgs = r["summary"]["diagram_objects"]
        part = {"spec": table[name], "wall_s": r["wall_s"], "computed": r["computed"],
                "reused": r["reused"], "failures": r["failures"], "workers": args.workers,
                "diagrams": [{"kind": d.kind, "Ca": d.Ca, "points": d.points(),
                              "folds": [f.to_dict() for f in d.folds],
                              "stopped": {str(s.W): s.stopped for s in d.scans if s.stopped},
                              "max_area_err": max((x.area_err for s in d.scans for x in s.samples
                                                   if math.isfinite(x.area_err)), default=None),
                              "unsettled": sum(not x.settled for s in d.scans for x in s.samples),
                              "samples": sum(len(s.samples) for s in d.scans)} for d in dgs]}
        if name == "ca_path":
            scans = [s for d in dgs for s in d.scans]
            part["branches_in_Ca"] = [b.to_dict() for b in
                                      branches.link_branches(scans, along="Ca")]
        out["parts"][name] = part
        if r["reused"] == 0 and not r["failures"]:  # measured again in full: no longer stale
            out.get("stale_parts", {}).pop(name, None)
        args.out.write_text(json.dumps(out, indent=1, allow_nan=False))
    # the flat list the issue asks for, the headline wall time, the comparison
    flat = [p for name in ("ca10", "ca100", "drops") if name in out["parts"]
            for d in out["parts"][name]["diagrams"] for p in d["points"]]
    out["branches"] = flat
    out["folds"] = [{"kind": d["kind"], "Ca": d["Ca"], **f}
                    for name in ("ca10", "ca100", "drops") if name in out["parts"]
                    for d in out["parts"][name]["diagrams"] for f in d["folds"]]
    if "ca10" in out["parts"]:
        c = out["parts"]["ca10"]
        out["wall_time_s"] = c["wall_s"]
        out["wall_time_note"] = (f"Ca = 10 vesicle diagram, {len(table['ca10']['W'].split(','))} "
                                 f"widths, {c['computed']} tasks computed / {c['reused']} reused "
                                 f"in that run, {c.get('workers', args.workers)} Dask workers on "
                                 "this 2-core machine")
        pts = [p for d in c["diagrams"] for p in d["points"]]
        out["comparison"] = []
        for row in paper_rows():
            p = nearest(pts, row["W"], row["near"], row["stable"])
            out["comparison"].append({**row, "ours": None if p is None else p["delta_x"],
                                      "error": None if p is None else p["error"]})
        fold = paper.FOLD
        for f in out["folds"]:
            if f["kind"] == fold.scene["kind"] and f["Ca"] == fold.scene["Ca"]:
                out["comparison"].append({"what": fold.what, "source": fold.source,
                                          "paper": paper_value(fold), "ours": f["W"],
                                          "error": f["W_error"], "delta_x": f["delta_x"]})
    if "ca10" in out["parts"] and "ca10_bdf2" in out["parts"]:
        out["ca10_schemes"] = compare_schemes(out["parts"]["ca10"], out["parts"]["ca10_bdf2"])
    if "convergence" in out["parts"] and "ca10" in out["parts"]:
        hi = [p for d in out["parts"]["convergence"]["diagrams"] for p in d["points"]]
        lo = [p for d in out["parts"]["ca10"]["diagrams"] for p in d["points"]]
        rows = []
        for p in hi:
            q = nearest(lo, p["W"], p["delta_x"], p["stable"])
            if q is not None:
                rows.append({"W": p["W"], "stable": p["stable"], "N96": p["delta_x"],
                             "N64": q["delta_x"], "difference": p["delta_x"] - q["delta_x"]})
        out["convergence_N64_vs_N96"] = rows
    out["peak_rss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    args.out.write_text(json.dumps(out, indent=1, allow_nan=False))
    for row in out.get("comparison", []):
        print(f"  {row['what']}: ours {row['ours']}, paper {row['paper']}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
