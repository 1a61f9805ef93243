"""``pairflow sweep``: its options parsed here, the sweep run by :mod:`pairflow.solver.sweep`.

Exit statuses: 0 done; 1 some tasks failed (listed; run again to retry them); 2 invalid input;
130 interrupted by Ctrl-C, 143 by SIGTERM (``docker stop``, ``timeout``): the finished tasks are
kept in OUT/tasks and the same command run again resumes (:mod:`pairflow.app.interrupt`, as
``pairflow run``); a second signal aborts at once.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pairflow.app.interrupt import Interrupt
from pairflow.app.progress import Progress

__all__ = ["add_sweep_subparser", "main", "run_sweep", "print_summary"]

_EPILOG = """\
examples:
  pairflow sweep --W 2:20:1 --Ca 10 --out runs/diagram          # the Ca = 10 vesicle diagram
  pairflow sweep --kind drop --Ca 0.3 --W 3:20:1 --out runs/drops
  pairflow sweep --analysis newton --W 2:20:1 --Ca 10 --out runs/newton  # solved directly
  pairflow sweep --analysis free --W 6,13 --dx0 3,6,10 --t-end 500 --out runs/free
  pairflow sweep ... --scheduler tcp://10.0.0.5:8786             # an existing Dask cluster
Run it again with the same options to resume: finished tasks (OUT/tasks/) are not recomputed.
exit status: 0 done, 1 some tasks failed (listed; run again to retry them), 2 invalid input,
130 / 143 interrupted (SIGINT / SIGTERM: the finished tasks are kept; run again to resume)."""


def add_sweep_subparser(sub, kinds: tuple[str, ...]) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an ``add_subparsers()`` object (``kinds``: the particle
    kinds, for the help)."""
    p = sub.add_parser("sweep", help="sweep W × Ca × kind (× ΔX_init) on Dask: stationary points "
                                     "and phase diagrams, or free runs",
                       description="Many scenes at once on Dask distributed; resumable; one tidy "
                                   "table.", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    g = p.add_argument_group("the grid")
    g.add_argument("--kind", default="vesicle",
                   help=f"particle kinds, comma-separated ({', '.join(kinds)}; default vesicle)")
    g.add_argument("--Ca", default="10", help="capillary numbers (default 10)")
    g.add_argument("--W", default="2:20:1", help="channel widths in R (default 2:20:1)")
    g.add_argument("--analysis", choices=("held", "newton", "free"), default="held",
                   help="held: ΔU(ΔX) scans of held pairs relaxed in time, stationary points, "
                        "branches, folds (default); newton: the steady equations solved "
                        "directly, branches followed in W by continuation, folds refined and "
                        "pair rates (docs/steady.md); free: free runs from each --dx0 to --t-end")
    g.add_argument("--dx0", default="4,10", help="initial distances for --analysis free")
    g.add_argument("--t-end", type=float, default=200.0, help="end time of free runs (τc)")
    a = p.add_argument_group("accuracy (held analysis: see solver.branches)")
    a.add_argument("--N", type=int, default=64, help="nodes per particle (default 64)")
    a.add_argument("--tol", type=float, default=1e-4, help="step tolerance (default 1e-4)")
    # solver.fields.SCHEMES without the paper's explicit baseline (held runs at its Δt would
    # take hours), spelled out so that parsing imports no solver module
    a.add_argument("--scheme", choices=("implicit", "bdf2"), default="implicit",
                   help="time scheme of the held and free runs: step doubling (implicit, the "
                        "default) or BDF2 (take --tol 1e-5 with it: README, 'The diagrams')")
    a.add_argument("--nu", type=float, default=0.65, help="reduced area (default 0.65)")
    a.add_argument("--dx-max", type=float, default=None,
                   help="farthest ΔX scanned (default max(10, 2.4 W))")
    a.add_argument("--no-folds", action="store_true", help="do not locate folds")
    r = p.add_argument_group("where it runs")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS|serial",
                   help="a Dask scheduler address; 'serial' = in this process, no Dask "
                        "(default: a LocalCluster here)")
    r.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the cores)")
    r.add_argument("--out", type=Path, required=True, help="directory for tasks/, sweep.csv and "
                                                           "the phase_diagram_*.json")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(args: argparse.Namespace) -> int:
    """Run the parsed ``sweep`` options; returns the exit status."""
    from pairflow.solver import sweep
    from pairflow.solver.scene import SceneError

    try:
        specs = sweep.specs_from_args(args)
    except (ValueError, SceneError) as exc:
        print(f"pairflow sweep: {exc}", file=sys.stderr)
        return 2
    with Interrupt() as interrupt:
        summary = run_sweep(specs, args.out, args.scheduler, args.workers, not args.quiet,
                            not args.no_folds, lambda: interrupt.requested)
    if summary["interrupted"]:
        print(f"pairflow sweep: interrupted ({interrupt.name}): {summary['kept']} finished tasks "
              f"are kept in {Path(args.out) / 'tasks'}; run the same command again to compute "
              "the rest", file=sys.stderr)
        return interrupt.exit_status
    print_summary(summary)
    return 1 if summary["failures"] else 0


def run_sweep(specs: list[dict], out: str | os.PathLike, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, folds: bool = True,
              should_stop=None) -> dict:
    """:func:`pairflow.solver.sweep.run_sweep` as ``pairflow sweep`` runs it: a progress bar on
    stderr (unless ``progress`` is False) and the Dask dashboard's link once the cluster runs;
    ``should_stop()`` True ends it early (``summary["interrupted"]``)."""
    from pairflow.solver import sweep

    bar = Progress(0, "tasks", bar=True, quiet=not progress)

    def on_progress(finished: int, total: int, failed: int) -> None:
        bar.update(finished, total=total, note=f"{failed} failed" if failed else "")

    def on_client(client) -> None:
        print(f"Dask: {len(client.nthreads())} workers, dashboard {client.dashboard_link}",
              file=sys.stderr)

    try:
        return sweep.run_sweep(specs, out, scheduler, workers, on_progress, folds, on_client,
                               should_stop)
    finally:
        bar.close()


def print_summary(summary: dict) -> None:
    """The sweep's outcome on stdout (failures on stderr): counts, branches, folds, files."""
    reused = summary["tasks"] - summary["computed"] - len(summary["failures"])
    print(f"{summary['computed']} tasks computed, {reused} reused, {len(summary['failures'])} "
          f"failed, in {summary['wall_time_s'] / 60:.1f} min; table {summary['table']} "
          f"({summary['rows']} rows)")
    for d in summary["diagram_objects"]:
        n_st = sum(len(b.points) for b in d.branches if b.stable)
        n_un = sum(len(b.points) for b in d.branches if not b.stable)
        print(f"  {d.kind}, Ca = {d.Ca:g}: {len(d.branches)} branches ({n_st} stable, {n_un} "
              f"unstable points), {len(d.folds)} folds"
              + "".join(f"; fold at W = {f.W:.3g} ± {f.W_error:.2g}, ΔX ≈ {f.delta_x:.3g}"
                        for f in d.folds))
    for path in summary["diagrams"]:
        print(f"  wrote {path}")
    for spec, err in summary["failures"]:
        sc = spec["scene"]
        print(f"  FAILED {spec['task']} kind={sc['kind']} Ca={sc['Ca']} W={sc['W']}: {err}",
              file=sys.stderr)
