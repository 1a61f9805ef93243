"""``pairflow sweep``: many scenes at once, on Dask distributed, resumable, as one tidy table.

A sweep is a grid kind × Ca × W (× ΔX_init for free runs) turned into *tasks*, each a JSON spec:

- ``scan`` (``--analysis held``, the default): :func:`solver.branches.scan_width` at one
  (kind, Ca, W): the held-pair ΔU(ΔX) samples and the stationary points of that width;
- ``fold``: once every width of a (kind, Ca) is scanned, the branches are continued through them
  (:func:`solver.branches.link_branches`) and every fold bracket is narrowed by bisection in W
  (:func:`solver.branches.locate_fold`);
- ``free`` (``--analysis free``): a free run from ΔX_init to t_end (the paper's way).

Each finished task is written to ``OUT/tasks/<key>.json`` (``key``: a hash of its spec), so a sweep
run again skips what is done and recomputes only what is missing or failed. Results:
``OUT/sweep.csv`` (one row per held sample, stationary point, fold or free run, with the scene
JSON that reproduces it) and, for held sweeps, ``OUT/phase_diagram_<kind>_Ca<Ca>.json``
(:class:`solver.branches.PhaseDiagram`, the explorer's format).

Tasks run on a ``distributed.LocalCluster`` (one single-threaded worker process per core) unless
``--scheduler ADDRESS`` names a running scheduler, or ``--scheduler serial`` runs them one after
another in this process (no Dask: for debugging, and the reference the Dask path is tested
against).
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

TASK_VERSION = 3
"""Part of every task's key: bump it when a task's results would change for the same spec."""

CSV_COLUMNS = ("row", "kind", "Ca", "W", "nu", "N", "tol", "delta_x", "delta_u", "error",
               "stable", "slope", "branch", "t", "settled", "stopped", "task", "wall_s", "scene")
"""The tidy table's columns: ``row`` is sample | zero | fold | free; ``scene`` is the scene JSON
(its ``dx0`` the row's ΔX) that reproduces the row."""


# --- the grid -----------------------------------------------------------------------------------

def parse_values(text: str, name: str) -> list[float]:
    """``"2,3.5,5"`` or ``"2:20:0.5"`` (start:stop:step, stop included) or a mix, as floats."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if ":" in part:
                a, b, step = (float(v) for v in part.split(":"))
                if step <= 0 or b < a:
                    raise ValueError
                n = int(math.floor((b - a) / step + 1e-9)) + 1
                out.extend(round(a + i * step, 12) for i in range(n))
            else:
                out.append(float(part))
        except ValueError:
            raise ValueError(f"--{name} {text!r}: expected numbers or start:stop:step ranges "
                             f"separated by commas (e.g. 2,3.5 or 2:20:0.5)") from None
    if not out:
        raise ValueError(f"--{name} {text!r} gives no values")
    return sorted(set(out))


def task_key(spec: dict) -> str:
    text = json.dumps({**spec, "version": TASK_VERSION}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def scan_specs(base: dict, kinds, Cas, Ws, scan_kw: dict) -> list[dict]:
    """One ``scan`` task per (kind, Ca, W) of the grid, from the base scene dict."""
    from .scene import Scene

    specs = []
    for kind in kinds:
        for Ca in Cas:
            for W in Ws:
                scene = Scene.from_dict({**base, "kind": kind, "Ca": Ca, "W": W,
                                         "dx0": max(base.get("dx0", 0), 10.0)})
                specs.append({"task": "scan", "scene": scene.to_dict(), "scan": dict(scan_kw)})
    return specs


def free_specs(base: dict, kinds, Cas, Ws, dx0s, t_end: float) -> list[dict]:
    """One ``free`` task per (kind, Ca, W, ΔX_init)."""
    from .scene import Scene

    specs = []
    for kind in kinds:
        for Ca in Cas:
            for W in Ws:
                for dx0 in dx0s:
                    scene = Scene.from_dict({**base, "kind": kind, "Ca": Ca, "W": W, "dx0": dx0,
                                             "t_end": t_end})
                    specs.append({"task": "free", "scene": scene.to_dict()})
    return specs


# --- what a worker runs -------------------------------------------------------------------------

def run_task(spec: dict) -> dict:
    """Compute one task (in a worker process); returns its JSON-ready result."""
    from . import branches
    from .scene import Scene

    t0 = time.perf_counter()
    scene = Scene.from_dict(spec["scene"])
    if spec["task"] == "scan":
        kw = dict(spec.get("scan", {}))
        if "xs" in kw and kw["xs"] is not None:
            kw["xs"] = list(kw["xs"])
        result = branches.scan_width(scene, **kw).to_dict()
    elif spec["task"] == "fold":
        bracket = branches.FoldBracket(
            spec["W_pair"], spec["W_none"],
            tuple(branches.Zero(**{**z, "slope": branches._nan(z.get("slope"))})
                  for z in spec["zeros"]),
            spec["stable_branch"], spec["unstable_branch"])
        result = branches.locate_fold(scene, bracket, **spec.get("scan", {})).to_dict()
    elif spec["task"] == "free":
        result = _free_run(scene)
    else:
        raise ValueError(f"unknown task {spec['task']!r}")
    return {"result": result, "wall_s": time.perf_counter() - t0}


def _free_run(scene) -> dict:
    from .simulation import Simulation

    sim = Simulation(scene)
    sim.advance(scene.t_end)
    h = sim.history
    du = h.column("delta_u")
    return {"delta_x": sim.delta_x(), "delta_u": float(du[-1]) if len(du) else math.nan,
            "t": sim.state.t, "area_err": float(h.column("area_err")[-1]),
            "stopped": None if sim.stopped is None else str(sim.stopped)}


# --- running tasks --------------------------------------------------------------------------------

class TaskStore:
    """``OUT/tasks/<key>.json``: a finished task's spec and result (written atomically)."""

    def __init__(self, out: Path):
        self.dir = Path(out) / "tasks"
        self.dir.mkdir(parents=True, exist_ok=True)

    def load(self, spec: dict):
        path = self.dir / f"{task_key(spec)}.json"
        if not path.exists():
            return None
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None  # a file cut short by a killed sweep: recompute
        return data if data.get("spec") == spec else None

    def save(self, spec: dict, done: dict) -> None:
        path = self.dir / f"{task_key(spec)}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"spec": spec, **done}, allow_nan=False))
        os.replace(tmp, path)


class Progress:
    """A one-line progress bar on a stream (a no-op when ``enabled`` is False)."""

    def __init__(self, total: int, stream=sys.stderr, enabled: bool = True):
        self.total, self.done, self.failed, self.stream = total, 0, 0, stream
        self.enabled, self.t0 = enabled, time.perf_counter()

    def add(self, n: int) -> None:
        self.total += n
        self.show()

    def tick(self, failed: bool = False) -> None:
        self.done += 1
        self.failed += failed
        self.show()

    def show(self) -> None:
        if not self.enabled:
            return
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        el = time.perf_counter() - self.t0
        fail = f", {self.failed} failed" if self.failed else ""
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                          f"tasks{fail}, {el / 60:.1f} min")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class Runner:
    """Runs task specs, skipping stored ones: serially here, or on a Dask client."""

    def __init__(self, store: TaskStore, client=None, progress: Progress | None = None):
        self.store, self.client = store, client
        self.progress = progress or Progress(0, enabled=False)
        self.computed = 0
        self.failures: list[tuple[dict, str]] = []

    def run(self, specs: list[dict]) -> list[dict | None]:
        """The stored or computed result of every spec, in order (None for a failed task)."""
        out: list[dict | None] = [None] * len(specs)
        todo = []
        for i, spec in enumerate(specs):
            done = self.store.load(spec)
            if done is not None:
                out[i] = done
            else:
                todo.append(i)
        self.progress.add(len(specs))
        for _ in range(len(specs) - len(todo)):
            self.progress.tick()
        if self.client is None:
            for i in todo:
                out[i] = self._finish(specs[i], lambda i=i: run_task(specs[i]))
            return out
        from distributed import as_completed

        futures = {self.client.submit(run_task, specs[i], key=f"pairflow-{task_key(specs[i])}",
                                      pure=False): i for i in todo}
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = self._finish(specs[i], fut.result)
        return out

    def _finish(self, spec: dict, get) -> dict | None:
        try:
            done = get()
        except Exception as exc:  # a task's own failure must not end the sweep
            self.failures.append((spec, f"{type(exc).__name__}: {exc}"))
            self.progress.tick(failed=True)
            return None
        self.store.save(spec, done)
        self.computed += 1
        self.progress.tick()
        return done


def fold_specs(scan_results: list[tuple[dict, dict]], scan_kw: dict) -> list[dict]:
    """The ``fold`` tasks of one (kind, Ca): brackets of the branches through its scans."""
    from . import branches

    scans = [branches.WidthScan.from_dict(r["result"]) for _, r in scan_results]
    links = branches.link_branches(scans)
    base = scan_results[0][0]["scene"]
    specs = []
    kw = {k: v for k, v in scan_kw.items() if k != "xs"}
    for b in branches.fold_brackets(scans, links):
        specs.append({"task": "fold", "scene": base, "W_pair": b.W_pair, "W_none": b.W_none,
                      "zeros": [z.to_dict() for z in b.zeros], "stable_branch": b.stable_branch,
                      "unstable_branch": b.unstable_branch, "scan": kw})
    return specs


def diagram_name(kind: str, Ca: float) -> str:
    return f"phase_diagram_{kind}_Ca{Ca:g}.json"


# --- the table ------------------------------------------------------------------------------------

def _scene_json(scene: dict, dx: float | None) -> str:
    d = dict(scene)
    if dx is not None and math.isfinite(dx):
        d["dx0"] = float(dx)
    return json.dumps(d, separators=(",", ":"))


def _row(kind, scene, **values) -> dict:
    W = scene["W"]
    row = {c: "" for c in CSV_COLUMNS}
    row.update(kind=kind, Ca=scene["Ca"], W=W, nu=scene["nu"], N=scene["N"], tol=scene["tol"])
    row.update({k: ("" if v is None else v) for k, v in values.items()})
    row["scene"] = _scene_json(scene, values.get("delta_x"))
    return row


def table_rows(results: list[tuple[dict, dict]], diagrams) -> list[dict]:
    """Tidy rows of every finished task (and the branch ids of the diagrams' zeros)."""
    branch_of = {}
    for dg in diagrams:
        for b in dg.branches:
            for w, x, _ in b.points:
                branch_of[(dg.kind, dg.Ca, w, x)] = b.id
    rows = []
    for spec, done in results:
        key, wall, scene = task_key(spec), done["wall_s"], spec["scene"]
        res, kind = done["result"], scene["kind"]
        if spec["task"] == "scan":
            for s in res["samples"]:
                rows.append(_row(kind, scene, row="sample", delta_x=s["delta_x"],
                                 delta_u=s["delta_u"], error=s["error"], t=s["t"],
                                 settled=s["settled"], stopped=res["stopped"], task=key,
                                 wall_s=wall))
            for z in res["zeros"]:
                W = res["W"] if res["W"] != "inf" else None
                rows.append(_row(kind, scene, row="zero", delta_x=z["delta_x"], error=z["error"],
                                 stable=z["stable"], slope=z.get("slope"), task=key, wall_s=wall,
                                 branch=branch_of.get((kind, scene["Ca"], W, z["delta_x"]))))
        elif spec["task"] == "fold":
            row = _row(kind, scene, row="fold", delta_x=res["delta_x"],
                       error=res["delta_x_error"], task=key, wall_s=wall,
                       branch=f"{res['stable_branch']}/{res['unstable_branch']}")
            row["W"] = res["W"]
            row["scene"] = _scene_json({**scene, "W": res["W"]}, res["delta_x"])
            rows.append(row)
        else:
            rows.append(_row(kind, scene, row="free", delta_x=res["delta_x"],
                             delta_u=res["delta_u"], t=res["t"], stopped=res["stopped"],
                             error=res["area_err"], task=key, wall_s=wall))
    order = {"zero": 0, "fold": 1, "sample": 2, "free": 3}
    rows.sort(key=lambda r: (r["kind"], float(r["Ca"]), order[r["row"]], _wkey(r["W"]),
                             float(r["delta_x"] if r["delta_x"] != "" else 0)))
    return rows


def _wkey(W):
    return math.inf if W in (None, "inf") else float(W)


def write_table(path: Path, rows: list[dict]) -> None:
    tmp = Path(path).with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


# --- the whole sweep ------------------------------------------------------------------------------

def sweep(specs: list[dict], out: Path, client=None, progress: bool = True,
          folds: bool = True, scan_kw: dict | None = None) -> dict:
    """Run ``specs`` (and, for scans, the fold tasks they lead to), write the table and the
    diagrams; returns a summary (paths, counts, failures, wall time)."""
    from .branches import Fold, PhaseDiagram, WidthScan

    t0 = time.perf_counter()
    out = Path(out)
    store = TaskStore(out)
    bar = Progress(0, enabled=progress)
    runner = Runner(store, client, bar)
    done = runner.run(specs)
    results = [(s, d) for s, d in zip(specs, done) if d is not None]
    groups: dict[tuple, list] = {}
    for s, d in results:
        if s["task"] == "scan":
            groups.setdefault((s["scene"]["kind"], float(s["scene"]["Ca"])), []).append((s, d))
    fold_done = []
    if folds and groups:
        fspecs = [f for g in groups.values() for f in fold_specs(g, scan_kw or {})]
        fold_done = [(s, d) for s, d in zip(fspecs, runner.run(fspecs)) if d is not None]
    bar.close()
    wall = time.perf_counter() - t0
    diagrams = []
    for (kind, Ca), group in groups.items():
        scans = [WidthScan.from_dict(d["result"]) for _, d in group]
        fl = [Fold.from_dict(d["result"]) for s, d in fold_done
              if (s["scene"]["kind"], float(s["scene"]["Ca"])) == (kind, Ca)]
        task_s = sum(d["wall_s"] for _, d in group) + sum(
            d["wall_s"] for s, d in fold_done if (s["scene"]["kind"], float(s["scene"]["Ca"]))
            == (kind, Ca))
        dg = PhaseDiagram.from_scans(scans, fl, wall_time_s=wall, scene=group[0][0]["scene"])
        diagrams.append(dg)
        text = json.dumps({**dg.to_dict(), "task_time_s": task_s}, allow_nan=False)
        (out / diagram_name(kind, Ca)).write_text(text)
    rows = table_rows(results + fold_done, diagrams)
    write_table(out / "sweep.csv", rows)
    return {"out": str(out), "table": str(out / "sweep.csv"),
            "diagrams": [str(out / diagram_name(d.kind, d.Ca)) for d in diagrams],
            "tasks": len(specs) + sum(1 for _ in fold_done), "computed": runner.computed,
            "failures": runner.failures, "wall_time_s": wall, "rows": len(rows),
            "diagram_objects": diagrams}


def make_client(scheduler: str | None, workers: int | None):
    """``None``: a LocalCluster (``workers`` single-threaded processes, default: the cores);
    ``"serial"``: no Dask; else the address of a running scheduler."""
    if scheduler == "serial":
        return None, None
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    n = workers or os.cpu_count() or 1
    # the dashboard on a free port (":0"): a second sweep on the host must not fail on 8787
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=":0")
    client = Client(cluster)
    print(f"Dask LocalCluster: {n} workers, dashboard {client.dashboard_link}", file=sys.stderr)
    return client, cluster


# --- the command line -----------------------------------------------------------------------------

_EPILOG = """\
examples:
  pairflow sweep --W 2:20:1 --Ca 10 --out runs/diagram          # the Ca = 10 vesicle diagram
  pairflow sweep --kind drop --Ca 0.3 --W 3:20:1 --out runs/drops
  pairflow sweep --analysis free --W 6,13 --dx0 3,6,10 --t-end 500 --out runs/free
  pairflow sweep ... --scheduler tcp://10.0.0.5:8786             # an existing Dask cluster
Run it again with the same options to resume: finished tasks (OUT/tasks/) are not recomputed.
exit status: 0 done, 1 some tasks failed (listed; run again to retry them), 2 invalid input."""


def add_sweep_subparser(sub) -> argparse.ArgumentParser:
    from .scene import KINDS

    p = sub.add_parser("sweep", help="sweep W × Ca × kind (× ΔX_init) on Dask: stationary points "
                                     "and phase diagrams, or free runs",
                       description="Many scenes at once on Dask distributed; resumable; one tidy "
                                   "table.", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    g = p.add_argument_group("the grid")
    g.add_argument("--kind", default="vesicle",
                   help=f"particle kinds, comma-separated ({', '.join(KINDS)}; default vesicle)")
    g.add_argument("--Ca", default="10", help="capillary numbers (default 10)")
    g.add_argument("--W", default="2:20:1", help="channel widths in R (default 2:20:1)")
    g.add_argument("--analysis", choices=("held", "free"), default="held",
                   help="held: ΔU(ΔX) scans of held pairs, stationary points, branches, folds "
                        "(default); free: free runs from each --dx0 to --t-end")
    g.add_argument("--dx0", default="4,10", help="initial distances for --analysis free")
    g.add_argument("--t-end", type=float, default=200.0, help="end time of free runs (τc)")
    a = p.add_argument_group("accuracy (held analysis: see solver.branches)")
    a.add_argument("--N", type=int, default=64, help="nodes per particle (default 64)")
    a.add_argument("--tol", type=float, default=1e-4, help="step tolerance (default 1e-4)")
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


def held_specs(base: dict, kinds, Cas, Ws, dx_max: float | None = None) -> list[dict]:
    """The ``scan`` tasks of a held sweep (``dx_max``: the farthest ΔX, default per W)."""
    from .branches import scan_grid

    specs = []
    for W in Ws:
        kw = {} if dx_max is None else {"xs": [float(x) for x in scan_grid(W, dx_max=dx_max)]}
        specs += scan_specs(base, kinds, Cas, [W], kw)
    return specs


def run_sweep(specs: list[dict], out: Path, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, folds: bool = True) -> dict:
    """:func:`sweep` on the client :func:`make_client` makes (closed afterwards)."""
    client, cluster = make_client(scheduler, workers)
    try:
        return sweep(specs, out, client, progress=progress, folds=folds)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


def specs_from_args(args: argparse.Namespace) -> list[dict]:
    """The tasks ``pairflow sweep``'s options describe (ValueError / SceneError if invalid)."""
    kinds = [k.strip() for k in args.kind.split(",") if k.strip()]
    Cas = parse_values(args.Ca, "Ca")
    Ws = parse_values(args.W, "W")
    base = {"kind": kinds[0], "N": args.N, "tol": args.tol, "nu": args.nu}
    if args.analysis == "held":
        return held_specs(base, kinds, Cas, Ws, args.dx_max)
    return free_specs(base, kinds, Cas, Ws, parse_values(args.dx0, "dx0"), args.t_end)


def main_sweep(args: argparse.Namespace) -> int:
    from .scene import SceneError

    try:
        specs = specs_from_args(args)
    except (ValueError, SceneError) as exc:
        print(f"pairflow sweep: {exc}", file=sys.stderr)
        return 2
    summary = run_sweep(specs, args.out, args.scheduler, args.workers, not args.quiet,
                        not args.no_folds)
    print_summary(summary)
    return 1 if summary["failures"] else 0


def print_summary(summary: dict) -> None:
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
