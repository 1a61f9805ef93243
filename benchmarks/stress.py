"""Numerical-stability stress suite, outside pytest: every case, its outcome, a table and a JSON.

    python benchmarks/stress.py [--quick] [--only TEXT] [--random N] [--out PATH]

``--quick`` runs the CI subset (the cases ``tests/stress/test_stress.py`` runs by default);
without it the full set, including the 10⁴ τc run and the random scenes. The cases, the runner and
the classifier (finished / stopped / failed) live in ``tests/stress/outcomes.py``, shared with
the tests. Writes ``benchmarks/results/stress.json`` (every case, the totals under ``counts``,
peak RSS) unless ``--only`` selects a part (then nothing is written unless ``--out`` is given).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the scenes and the classifier are shared with tests/stress (one definition of each)
sys.path.insert(0, str(ROOT / "tests" / "stress"))

import outcomes as O  # noqa: E402  (found through the path set just above)

RANDOM_FULL = 20
RANDOM_QUICK = 3


def run_random(n: int, quick: bool) -> list[dict]:
    """``n`` random valid scenes from the tests' hypothesis strategy (derandomized: the same
    scenes every run)."""
    from hypothesis import HealthCheck, given, settings

    recs: list[dict] = []

    @settings(max_examples=n, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck), phases=["generate"])
    @given(O.random_scenes())
    def one(scene):
        rec = O.run_scene(scene, cap_s=O.QUICK_CAP_S if quick else O.FULL_CAP_S)
        recs.append({"case": f"random #{len(recs) + 1} {scene!r}", "tags": ["random"], **rec})

    one()
    return recs


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1e}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the CI subset only")
    ap.add_argument("--only", default=None, help="run the cases whose name contains this")
    ap.add_argument("--random", type=int, default=None,
                    help=f"random scenes (default {RANDOM_FULL}, quick {RANDOM_QUICK})")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/"
                                                "stress.json when the whole set runs)")
    args = ap.parse_args(argv)

    selected = O.quick_cases() if args.quick else O.cases()
    if args.only:
        selected = [c for c in selected if args.only in c.name]
    n_random = args.random if args.random is not None else (
        0 if args.only else RANDOM_QUICK if args.quick else RANDOM_FULL)

    t0 = time.perf_counter()
    recs = []
    print(f"{'case':52s} {'outcome':9s} {'reason':28s} {'t':>9s} {'wall s':>7s} "
          f"{'area err':>8s} {'per err':>8s}", flush=True)

    def show(r):
        print(f"{r['case'][:52]:52s} {r['outcome']:9s} {r['reason'][:28]:28s} "
              f"{r.get('t', math.nan):9.4g} {r['wall_s']:7.2f} {_fmt(r.get('area_err'))} "
              f"{_fmt(r.get('perimeter_err'))}", flush=True)
        if r["outcome"] == "failed":
            print(f"    FAILED: {r['reason']}", flush=True)

    for case in selected:
        r = O.run_case(case, quick=args.quick)
        recs.append(r)
        show(r)
    if n_random:
        for r in run_random(n_random, args.quick):
            recs.append(r)
            show(r)
    total = time.perf_counter() - t0
    counts = {k: sum(r["outcome"] == k for r in recs) for k in O.OUTCOMES}
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"\ncounts: {counts}   total wall {total:.1f} s   peak RSS {rss_mb:.0f} MB")

    out = args.out or (None if args.only else str(ROOT / "benchmarks" / "results" /
                                                   "stress.json"))
    if out:
        doc = {
            "suite": "quick" if args.quick else "full",
            "counts": counts,
            "total_wall_s": round(total, 2),
            "peak_rss_mb": round(rss_mb, 1),
            "tolerances": {"AREA_TOL": O.S.AREA_TOL, "PERIMETER_TOL": O.S.PERIMETER_TOL,
                           "case_cap_s": O.FULL_CAP_S, "long_case_cap_s": O.LONG_CAP_S},
            "machine": {"platform": platform.platform(), "python": platform.python_version(),
                        "cpus": os.cpu_count()},
            "failures": [r for r in recs if r["outcome"] == "failed"],
            "cases": recs,
        }
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(doc, indent=1, allow_nan=True))
        print(f"wrote {out}")
    return 0 if counts["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
