"""Two revisions of the solver side by side: the W = 6 pair's τc per wall second in each, run
alternately in fresh processes on one core, so that a change's speed-up is measured, not
inferred from runs on different days (issue 13: "measure the new and the current step side by
side").

    python benchmarks/versions.py --before a925629 [--after HEAD] [--repeats 3] [--cases 0 2]
                                  [--out benchmarks/results/versions.json]

- Each revision is checked out with ``git worktree`` into a temporary folder and imported from
  there (``pairflow`` assembled from its ``src/pairflow``, ``solver``, ``app`` and ``static``, as
  ``pyproject.toml`` maps them); ``--after`` defaults to the working tree itself.
- Cases (``CASES``): the Scene defaults, and BDF2 at tol 1e-5 with dt_max 0.5 and 1 (the tolerance
  at which it matches the defaults' accuracy, ``benchmarks/schemes.py``). Each run goes from t = 0
  to 25 τc; "cruise" is t = 5 … 25, after the start-up transient.
- Per case and revision: the medians over ``--repeats`` of τc per wall second from t = 0 and in the
  cruise, the steps, and the displacement and area errors (the same in both revisions unless a
  change altered the numerics: the JSON shows it), and the ratios after/before, of the medians
  and of the best runs (``speedup_*_best``: the host's noise only ever slows a run down).
  ``--cases`` picks some of ``CASES`` by index.
- One core each (BLAS limited to one thread), one run at a time: the other core stays idle unless
  something else runs on it, which the absolute figures would show and the ratios mostly cancel.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from schemes import timed_run

ROOT = Path(__file__).resolve().parents[1]
PAIR = dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.0)
CASES = [{}, dict(scheme="bdf2", tol=1e-5), dict(scheme="bdf2", tol=1e-5, dt_max=1.0)]
T_CRUISE, T_END = 5.0, 25.0
PACKAGES = {"solver": "solver", "app": "app", "static": "static"}


def measure(options: dict) -> dict:
    """One run of the pair in this process (whatever ``pairflow`` it imports)."""
    import pairflow.solver.simulation as simulation
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    Simulation(Scene(**PAIR, **options)).advance(0.05)  # compile, load the table
    r = timed_run({**PAIR, **options}, T_END, T_CRUISE)
    r["tau_per_second"] = r.pop("tau_per_second_cruise")
    return {"module": simulation.__file__, **r}


def package_of(tree: Path, into: Path) -> Path:
    """A folder whose ``pairflow`` is ``tree``'s, for PYTHONPATH."""
    pkg = into / "pairflow"
    pkg.mkdir(parents=True)
    for f in (tree / "src" / "pairflow").glob("*.py"):
        (pkg / f.name).write_text(f.read_text())
    for name, folder in PACKAGES.items():
        (pkg / name).symlink_to(tree / folder, target_is_directory=True)
    return into


def checkout(rev: str, into: Path) -> Path:
    tree = into / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f", str(tree), rev],
                   check=True, capture_output=True)
    return tree


def run_in(pythonpath: Path, cache: Path, options: dict) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pythonpath), NUMBA_CACHE_DIR=str(cache),
               OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, __file__, "--measure", json.dumps(options)], env=env,
                         capture_output=True, text=True, cwd=tempfile.gettempdir())
    if out.returncode:
        raise RuntimeError(f"the run of {options} under {pythonpath} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="git revision measured as 'before'")
    ap.add_argument("--after", default=None, help="git revision as 'after' (default: the "
                    "working tree)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", type=int, nargs="+", default=list(range(len(CASES))),
                    choices=range(len(CASES)), help="indices into CASES (default: all)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "versions.json"))
    ap.add_argument("--measure", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure is not None:
        print(json.dumps(measure(json.loads(args.measure))))
        return
    if not args.before:
        ap.error("--before REV is required")
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        worktrees = []
        trees = {}
        try:
            for name, rev in (("before", args.before), ("after", args.after)):
                if rev is None:
                    tree = ROOT
                else:
                    tree = checkout(rev, tmp_path / name)
                    worktrees.append(tree)
                trees[name] = (package_of(tree, tmp_path / f"{name}-pkg"),
                               tmp_path / f"{name}-numba")
            runs: dict = {}
            for rep in range(args.repeats):
                for options in [CASES[i] for i in dict.fromkeys(args.cases)]:
                    for name, (path, cache) in trees.items():
                        r = run_in(path, cache, options)
                        runs.setdefault(json.dumps(options), {}).setdefault(name, []).append(r)
                        print(f"{rep} {name:6s} {r['scheme']:8s} tol {r['tol']:g} dt_max "
                              f"{r['dt_max']:g}: {r['tau_per_second']:6.1f} τc/s cruise, "
                              f"{r['tau_per_second_from_start']:5.2f} from t = 0, {r['steps']} "
                              f"steps", flush=True)
        finally:
            for tree in worktrees:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(tree)], capture_output=True)
    cases = []
    for key, by in runs.items():
        row: dict = {"options": json.loads(key)}
        for name, rs in by.items():
            first = rs[0]
            row[name] = {k: first[k] for k in ("scheme", "tol", "dt_max", "steps",
                                                "steps_before_cruise", "rejected",
                                                "displacement", "area_err")}
            for k in ("tau_per_second", "tau_per_second_from_start", "wall_s"):
                row[name][k] = statistics.median(r[k] for r in rs)
                row[name][k + "_runs"] = [r[k] for r in rs]
        # the best of the repeats as well as their median: the host's noise only ever slows a
        # run down, so the fastest of several is the least disturbed one
        for k in ("tau_per_second", "tau_per_second_from_start"):
            row[f"speedup_{k}_best"] = (max(r[k] for r in by["after"])
                                        / max(r[k] for r in by["before"]))
        row["speedup_cruise"] = row["after"]["tau_per_second"] / row["before"]["tau_per_second"]
        row["speedup_from_start"] = (row["after"]["tau_per_second_from_start"]
                                     / row["before"]["tau_per_second_from_start"])
        cases.append(row)
        print(f"{row['after']['scheme']} tol {row['after']['tol']:g} dt_max "
              f"{row['after']['dt_max']:g}: cruise {row['before']['tau_per_second']:.1f} → "
              f"{row['after']['tau_per_second']:.1f} τc/s ({row['speedup_cruise']:.2f}×), from "
              f"t = 0 {row['before']['tau_per_second_from_start']:.2f} → "
              f"{row['after']['tau_per_second_from_start']:.2f} "
              f"({row['speedup_from_start']:.2f}×); "
              f"best of the repeats {row['speedup_tau_per_second_best']:.2f}× and "
              f"{row['speedup_tau_per_second_from_start_best']:.2f}×")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"before": args.before, "after": args.after or "working tree",
                               "repeats": args.repeats, "pair": PAIR,
                               "interval_tau": [0.0, T_CRUISE, T_END], "cases": cases,
                               "machine_note": "2 cores; each run alone on one core, the "
                                               "revisions alternating"}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
