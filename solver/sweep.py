"""Sweeps: many scenes at once, on Dask distributed, resumable, as one tidy table (the
computation of ``pairflow sweep``, whose options :mod:`pairflow.app.sweep_cli` parses).

A sweep is a grid kind × Ca × W (× ΔX_init for free runs) turned into *tasks*, each a JSON spec:

- ``scan`` (``--analysis held``, the default): :func:`solver.branches.scan_width` at one
  (kind, Ca, W): the held-pair ΔU(ΔX) samples and the stationary points of that width;
- ``fold``: as soon as two neighbouring widths of a (kind, Ca) are scanned, every fold bracket
  between them (:func:`solver.folds.fold_brackets`) is narrowed by bisection in W
  (:func:`solver.folds.locate_fold`), ahead of the scans still queued; once every width is in,
  the branches are continued through them (:func:`solver.branches.link_branches`) and each fold
  is given the ids of the two branches it joins;
- ``steady`` (``--analysis newton``): :func:`solver.stationary.seeded_branches` at a seed width
  of one (kind, Ca): the stationary pairs found by held Newton solves there, their branches
  followed by pseudo-arclength continuation across every width of the grid, the folds refined
  (docs/steady.md); the seeds of a (kind, Ca) make one diagram;
- ``free`` (``--analysis free``): a free run from ΔX_init to t_end (the paper's way).

Each finished task is written to ``OUT/tasks/<key>.json`` (``key``: a hash of its spec;
:mod:`solver.taskstore`), so a sweep run again skips what is done and recomputes only what is
missing or failed. Results: ``OUT/sweep.csv`` (one row per held sample, stationary point, fold or
free run, with the scene JSON that reproduces it) and, for held sweeps,
``OUT/phase_diagram_<kind>_Ca<Ca>.json`` (:class:`solver.phase_diagram.PhaseDiagram`, the explorer's
format).

Tasks run (:func:`run_sweep`) on a ``distributed.LocalCluster`` (one single-threaded worker
process per core) unless ``scheduler`` names a running scheduler, or ``scheduler="serial"`` runs
them one after another in this process (no Dask: for debugging, and the reference the Dask path
is tested against).

A sweep given ``should_stop`` (``pairflow sweep`` under SIGINT / SIGTERM: ``app.interrupt``) ends
early once it says True: the tasks finished so far stay in ``OUT/tasks/``, what was running is
dropped (serially, stopped within a time step or a Newton iteration of a scan or a free run;
on Dask, cancelled), no table or diagram is written, and the summary says ``interrupted``.
Running the sweep again resumes it.
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from functools import partial
from pathlib import Path

from . import diagram_states
from .cancel import ShouldStop
from .greens import is_unbounded
from .taskstore import TASK_VERSION, ProgressCallback, TaskRunner, TaskStore, task_key

__all__ = ["CSV_COLUMNS", "TASK_VERSION", "task_key", "TaskStore", "parse_values", "scan_specs",
           "held_specs", "newton_specs", "free_specs", "grid_specs", "specs_from_args",
           "run_task", "fold_specs", "diagram_name", "table_rows", "write_table", "sweep",
           "make_client", "run_sweep"]

CSV_COLUMNS = ("row", "kind", "Ca", "W", "nu", "N", "scheme", "tol", "delta_x", "delta_u", "error",
               "stable", "slope", "branch", "t", "settled", "stopped", "task", "wall_s", "scene")
"""The tidy table's columns: ``row`` is sample | zero | fold | free; ``scene`` is the scene JSON
(its ``dx0`` the row's ΔX) that reproduces the row."""


# --- the grid -----------------------------------------------------------------------------------

def parse_values(text: str, name: str) -> list[float]:
    """``"2,3.5,5"`` or ``"2:20:0.5"`` (start:stop:step, stop included) or a mix, as floats."""
    out: list[float] = []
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


def held_specs(base: dict, kinds, Cas, Ws, dx_max: float | None = None) -> list[dict]:
    """The ``scan`` tasks of a held sweep (``dx_max``: the farthest ΔX, default per W)."""
    from .branches import scan_grid

    specs = []
    for W in Ws:
        kw = {} if dx_max is None else {"xs": [float(x) for x in scan_grid(W, dx_max=dx_max)]}
        specs += scan_specs(base, kinds, Cas, [W], kw)
    return specs


def newton_specs(base: dict, kinds, Cas, Ws, dx_max: float | None = None) -> list[dict]:
    """The ``steady`` tasks of a Newton sweep: per (kind, Ca) the narrowest width (its branches
    followed up in W), the widest (followed down) and, with more than two widths, the one
    nearest their geometric mean (followed both ways: a branch that exists only inside the range
    at one end, as the W ≥ 4 branch at Ca = 10, is seeded there; one task per direction). Each
    seed scans ΔX from ``branches.SCAN_DX_MIN`` to ``dx_max`` (default max(10, 2.4 W)); every
    point gets its shape eigenvalues (``spectra``: in the task's key, so a stored task without
    them is not reused) and keeps its contours (``keep_states``: the diagram's ``.states.npz``,
    from which the explorer's "Recompute this W" continues)."""
    from .branches import SCAN_DX_MIN
    from .scene import Scene

    Ws = sorted(float(w) for w in Ws)
    if any(is_unbounded(w) for w in Ws) or len(Ws) < 2:
        raise ValueError(f"--analysis newton follows branches in W: it needs two or more finite "
                         f"widths, got --W {','.join(f'{w:g}' for w in Ws)}")
    seeds: list[tuple[float, float, str | None]] = [(Ws[0], 1.0, None), (Ws[-1], -1.0, None)]
    if len(Ws) > 2:
        # the middle seed is two tasks, one per direction: each scans its seeds again (~12 s at
        # Ca = 10), and two workers then share a diagram's work evenly (one task both ways was
        # the longest, and the other worker ran the two ends one after the other)
        mid = min(Ws[1:-1], key=lambda w: abs(math.log(w / math.sqrt(Ws[0] * Ws[-1]))))
        seeds += [(mid, -1.0, f"W{mid:g}-"), (mid, 1.0, f"W{mid:g}+")]
    specs = []
    for kind in kinds:
        for Ca in Cas:
            for W, direction, label in seeds:
                top = float(dx_max) if dx_max is not None else max(10.0, 2.4 * W)
                start = min(top, 4.0 + 0.5 * W)  # the seed's relaxation, its first shapes
                scene = Scene.from_dict({**base, "kind": kind, "Ca": Ca, "W": W, "dx0": start})
                specs.append({"task": "steady", "scene": scene.to_dict(), "widths": Ws,
                              "seed": {"dx_min": SCAN_DX_MIN, "dx_max": top, "dx_start": start,
                                       "directions": [direction], "spectra": True,
                                       "keep_states": True,
                                       **({"label": label} if label else {})}})
    return specs


def grid_specs(kind: str = "vesicle", Ca: str = "10", W: str = "2:20:1", *,
               analysis: str = "held", N: int = 64, tol: float = 1e-4, nu: float = 0.65,
               dx_max: float | None = None, dx0: str = "4,10", t_end: float = 200.0,
               scheme: str = "implicit") -> list[dict]:
    """The tasks of a grid given as ``pairflow sweep`` takes it: ``kind`` comma-separated,
    ``Ca``, ``W`` and ``dx0`` as :func:`parse_values` reads them; ``analysis`` held (scans,
    ``dx_max``) or free (runs from each ``dx0`` to ``t_end``); ``scheme``, ``tol``, ``N`` and
    ``nu`` go into every task's scene (the time scheme of held and free runs: step doubling,
    ``implicit``, or ``bdf2``). ValueError / SceneError if invalid (the message names the
    option and the value)."""
    kinds = [k.strip() for k in str(kind).split(",") if k.strip()]
    if not kinds:
        raise ValueError(f"--kind {kind!r} gives no particle kind")
    Cas = parse_values(Ca, "Ca")
    Ws = parse_values(W, "W")
    base = {"kind": kinds[0], "N": N, "tol": tol, "nu": nu, "scheme": scheme}
    if analysis == "held":
        return held_specs(base, kinds, Cas, Ws, dx_max)
    if analysis == "free":
        return free_specs(base, kinds, Cas, Ws, parse_values(dx0, "dx0"), t_end)
    if analysis == "newton":
        return newton_specs(base, kinds, Cas, Ws, dx_max)
    raise ValueError(f"--analysis {analysis!r}: expected held, newton or free")


GRID_OPTIONS = ("kind", "Ca", "W", "analysis", "N", "tol", "nu", "dx_max", "dx0", "t_end",
                "scheme")
"""The parameters of :func:`grid_specs`, the attributes :func:`specs_from_args` reads."""


def specs_from_args(args) -> list[dict]:
    """:func:`grid_specs` of the attributes :data:`GRID_OPTIONS` of ``args`` (``pairflow
    sweep``'s parsed options, or any namespace holding them)."""
    return grid_specs(**{name: getattr(args, name) for name in GRID_OPTIONS})


# --- what a worker runs -------------------------------------------------------------------------

def run_task(spec: dict, should_stop: ShouldStop = None) -> dict:
    """Compute one task (in a worker process); returns its JSON-ready result. ``should_stop``
    (serial sweeps) reaches the time steps and Newton iterations of scans, free runs and the
    seed scans of steady tasks: True cuts them short (the result is then not to be stored) or
    raises ``solver.cancel.Cancelled``; fold tasks and continuation stop only between tasks."""
    from . import branches, folds
    from .scene import Scene

    t0 = time.perf_counter()
    scene = Scene.from_dict(spec["scene"])
    if spec["task"] == "scan":
        kw = dict(spec.get("scan", {}))
        if "xs" in kw and kw["xs"] is not None:
            kw["xs"] = list(kw["xs"])
        result = branches.scan_width(scene, **kw, should_stop=should_stop).to_dict()
    elif spec["task"] == "fold":
        # the bracket's pair of zeros at W_pair (two: unpacking checks it)
        z0, z1 = (branches.Zero.from_dict(z) for z in spec["zeros"])
        # branch ids are the sweep's to give (``_with_branch_ids``): -1 until then
        bracket = folds.FoldBracket(spec["W_pair"], spec["W_none"], (z0, z1), -1, -1)
        result = folds.locate_fold(scene, bracket, **spec.get("scan", {})).to_dict()
    elif spec["task"] == "steady":
        from . import stationary

        sc = spec["scene"]
        result = stationary.seeded_branches(sc["kind"], float(sc["W"]), float(sc["Ca"]),
                                            int(sc["N"]), spec["widths"], scene={"nu": sc["nu"]},
                                            should_stop=should_stop, **spec["seed"])
    elif spec["task"] == "free":
        result = _free_run(scene, should_stop)
    else:
        raise ValueError(f"unknown task {spec['task']!r}")
    return {"result": result, "wall_s": time.perf_counter() - t0}


def _free_run(scene, should_stop: ShouldStop = None) -> dict:
    from .simulation import Simulation

    sim = Simulation(scene)
    sim.advance(scene.t_end, should_stop)
    h = sim.history
    du = h.column("delta_u")
    return {"delta_x": sim.delta_x(), "delta_u": float(du[-1]) if len(du) else math.nan,
            "t": sim.state.t, "area_err": float(h.column("area_err")[-1]),
            "stopped": None if sim.stopped is None else str(sim.stopped)}


# --- the fold tasks -------------------------------------------------------------------------------

def fold_specs(scan_results: list[tuple[dict, dict]], scan_kw: dict,
               brackets: list | None = None) -> list[dict]:
    """The ``fold`` tasks of one (kind, Ca): brackets of the branches through its scans
    (``brackets``, if the caller has them: :func:`_brackets` of the same scans). A bracket lies
    between two neighbouring widths and depends on those two scans alone, so the specs name no
    branch (the ids depend on every narrower width): :func:`_with_branch_ids` gives the folds
    their branches once all scans are in."""
    # the scene of the bracket's width with the pair: the same spec whether the bracket was
    # found from its two scans or from all of them (the task store then knows it as one task)
    scene_at = {_width(s["scene"]["W"]): s["scene"] for s, _ in scan_results}
    kw = {k: v for k, v in scan_kw.items() if k != "xs"}
    return [{"task": "fold", "scene": scene_at[b.W_pair], "W_pair": b.W_pair, "W_none": b.W_none,
             "zeros": [z.to_dict() for z in b.zeros], "scan": kw}
            for b in (_brackets(scan_results) if brackets is None else brackets)]


def _brackets(scan_results: list[tuple[dict, dict]]) -> list:
    """``folds.fold_brackets`` of the scans of one (kind, Ca), through their branches."""
    from . import branches, folds

    scans = [branches.WidthScan.from_dict(r["result"]) for _, r in scan_results]
    return folds.fold_brackets(scans, branches.link_branches(scans))


class _FoldFollower:
    """``TaskRunner.run``'s ``follow`` for a sweep: as each scan arrives, the fold tasks between
    it and a neighbouring width already done (:func:`fold_specs` of the two), so that a fold is
    located while the remaining scans run instead of after the last. ``added`` holds the specs
    given, in order. Widths whose scan failed leave their neighbours unpaired here: ``sweep``
    brackets across them once every scan is in, as :func:`fold_specs` of all the scans."""

    def __init__(self, specs: list[dict], scan_kw: dict):
        self.scan_kw = scan_kw
        self.widths: dict[tuple, list[float]] = {}
        for s in specs:
            W = _width(s["scene"]["W"]) if s["task"] == "scan" else None
            if W is not None:
                self.widths.setdefault(_group(s), []).append(W)
        self.widths = {g: sorted(set(ws)) for g, ws in self.widths.items()}
        self.got: dict[tuple, dict[float, tuple[dict, dict]]] = {}
        self.added: list[dict] = []

    def __call__(self, spec: dict, done: dict) -> list[dict]:
        W = _width(spec["scene"]["W"]) if spec["task"] == "scan" else None
        if W is None:
            return []
        g = _group(spec)
        got = self.got.setdefault(g, {})
        got[W] = (spec, done)
        ws = self.widths[g]
        k = ws.index(W)
        new = []
        for a, b in ((k - 1, k), (k, k + 1)):
            if 0 <= a and b < len(ws) and ws[a] in got and ws[b] in got:
                new += fold_specs([got[ws[a]], got[ws[b]]], self.scan_kw)
        self.added += new
        return new


def _with_branch_ids(fold_done: list[tuple[dict, dict]],
                     brackets: dict[tuple, list]) -> list[tuple[dict, dict]]:
    """The fold results with the ids of the branches they join in their group's diagram
    (``brackets``: :func:`_brackets` of each (kind, Ca)'s scans, matched by widths and zeros),
    in width order whatever order they finished in."""
    ids = {(g, b.W_pair, b.W_none, tuple(sorted(z.delta_x for z in b.zeros))):
           (b.stable_branch, b.unstable_branch) for g, bs in brackets.items() for b in bs}
    out = []
    for s, d in fold_done:
        key = (_group(s), s["W_pair"], s["W_none"], tuple(sorted(z["delta_x"] for z in s["zeros"])))
        st, un = ids.get(key, (-1, -1))
        out.append((s, {**d, "result": {**d["result"], "stable_branch": st,
                                        "unstable_branch": un}}))
    return sorted(out, key=lambda sd: (_group(sd[0]), min(sd[0]["W_pair"], sd[0]["W_none"])))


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
    row.update(kind=kind, Ca=scene["Ca"], W=W, nu=scene["nu"], N=scene["N"],
               scheme=scene["scheme"], tol=scene["tol"])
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
                W = _width(res["W"])
                rows.append(_row(kind, scene, row="zero", delta_x=z["delta_x"], error=z["error"],
                                 stable=z["stable"], slope=z.get("slope"), task=key, wall_s=wall,
                                 branch=branch_of.get((kind, scene["Ca"], W, z["delta_x"]))))
        elif spec["task"] == "steady":
            for p in res["points"]:
                row = _row(kind, scene, row="zero", delta_x=p["delta_x"], error=p["resolution"],
                           stable=p["stable"], slope=p["pair_rate"], task=key, wall_s=wall,
                           branch=branch_of.get((kind, scene["Ca"], p["W"], p["delta_x"])))
                row["W"] = p["W"]
                row["scene"] = _scene_json({**scene, "W": p["W"]}, p["delta_x"])
                rows.append(row)
            for f in res["folds"]:
                row = _row(kind, scene, row="fold", delta_x=f["delta_x"],
                           error=f["delta_x_error"], task=key, wall_s=wall, branch=f["branch"])
                row["W"] = f["W"]
                row["scene"] = _scene_json({**scene, "W": f["W"]}, f["delta_x"])
                rows.append(row)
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


def _width(W) -> float | None:
    """A width as the scans write it (a number, ``"inf"`` or None) as the branches hold it: None
    for unbounded flow."""
    return None if W is None or is_unbounded(float(W)) else float(W)


def _wkey(W) -> float:
    w = _width(W)
    return math.inf if w is None else w


def write_table(path: Path, rows: list[dict]) -> None:
    tmp = Path(path).with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


# --- the whole sweep ------------------------------------------------------------------------------

def sweep(specs: list[dict], out: str | os.PathLike, client=None,
          progress: ProgressCallback | None = None, folds: bool = True,
          scan_kw: dict | None = None, should_stop: ShouldStop = None) -> dict:
    """Run ``specs`` (and, for scans, the fold tasks they lead to, each as soon as the two scans
    it needs are done) serially or on the Dask
    ``client``, write the table and the diagrams; returns a summary (paths, counts, failures,
    wall time, ``interrupted``). ``progress(finished, total, failed)`` is called as tasks
    finish; ``should_stop()`` True ends the sweep early (the module's docstring)."""
    from . import stationary
    from .branches import WidthScan
    from .folds import Fold
    from .phase_diagram import PhaseDiagram

    t0 = time.perf_counter()
    out = Path(out)
    # run_task looked up now, not bound at import: a test may replace it (serial runs). Only a
    # serial task is given should_stop: a Dask task is pickled to a worker, the flag is not.
    compute = run_task if client is not None or should_stop is None else partial(
        run_task, should_stop=should_stop)
    runner = TaskRunner(TaskStore(out), compute, client, progress, should_stop)
    follow = _FoldFollower(specs, scan_kw or {}) if folds else None
    done = runner.run(specs, follow, priority=1)
    every = specs + (follow.added if follow is not None else [])
    if runner.interrupted:
        return _interrupted(out, every, runner, time.perf_counter() - t0)
    groups: dict[tuple, list] = {}
    for s, d in zip(every, done, strict=True):
        if d is not None and s["task"] == "scan":
            groups.setdefault(_group(s), []).append((s, d))
    brackets = {g: _brackets(group) for g, group in groups.items()} if folds else {}
    if follow is not None:
        # the folds are those of all the scans that are in: the early ones, and any across a
        # width whose scan failed (the follower pairs only neighbours of the grid)
        late = [f for g, group in groups.items()
                for f in fold_specs(group, scan_kw or {}, brackets[g]) if f not in follow.added]
        if late:
            done = done + runner.run(late)
            every = every + late
    if runner.interrupted:
        return _interrupted(out, every, runner, time.perf_counter() - t0)
    results = [(s, d) for s, d in zip(every, done, strict=True)
               if d is not None and s["task"] != "fold"]
    solved: dict[tuple, list] = {}
    for s, d in results:
        if s["task"] == "steady":
            solved.setdefault(_group(s), []).append((s, d))
    fold_done = _with_branch_ids([(s, d) for s, d in zip(every, done, strict=True)
                                  if d is not None and s["task"] == "fold"], brackets)
    wall = time.perf_counter() - t0
    diagrams = []
    for (kind, Ca), group in groups.items():
        scans = [WidthScan.from_dict(d["result"]) for _, d in group]
        fl = [Fold.from_dict(d["result"]) for s, d in fold_done if _group(s) == (kind, Ca)]
        task_s = sum(d["wall_s"] for _, d in group) + sum(
            d["wall_s"] for s, d in fold_done if _group(s) == (kind, Ca))
        dg = PhaseDiagram.from_scans(scans, fl, wall_time_s=wall, scene=group[0][0]["scene"])
        diagrams.append(dg)
        text = json.dumps({**dg.to_dict(), "task_time_s": task_s}, allow_nan=False)
        (out / diagram_name(kind, Ca)).write_text(text)
    for (kind, Ca), group in solved.items():
        parts = [d["result"] for _, d in group]
        dg = stationary.diagram(parts, kind, Ca, wall_time_s=wall, scene=group[0][0]["scene"])
        diagrams.append(dg)
        text = json.dumps({**dg.to_dict(), "task_time_s": sum(d["wall_s"] for _, d in group)},
                          allow_nan=False)
        (out / diagram_name(kind, Ca)).write_text(text)
        # the points' contours, from which "Recompute this W" continues (solver.diagram_states)
        diagram_states.save(diagram_states.states_path(out / diagram_name(kind, Ca)), parts, dg)
    rows = table_rows(results + fold_done, diagrams)
    write_table(out / "sweep.csv", rows)
    return {"out": str(out), "table": str(out / "sweep.csv"),
            "diagrams": [str(out / diagram_name(d.kind, d.Ca)) for d in diagrams],
            "tasks": len(every), "computed": runner.computed,
            "failures": runner.failures, "wall_time_s": wall, "rows": len(rows),
            "diagram_objects": diagrams, "interrupted": False}


def _interrupted(out: Path, specs: list[dict], runner: TaskRunner, wall: float) -> dict:
    """The summary of a sweep stopped early: no table, no diagrams (they would show the
    finished part of the grid as if it were all of it); its finished tasks are in
    ``OUT/tasks``."""
    return {"out": str(out), "table": None, "diagrams": [], "tasks": len(specs),
            "computed": runner.computed, "failures": runner.failures, "wall_time_s": wall,
            "rows": 0, "diagram_objects": [], "interrupted": True,
            "kept": len(list(runner.store.dir.glob("*.json")))}


def _group(spec: dict) -> tuple[str, float]:
    """The (kind, Ca) of a task: one phase diagram each."""
    return spec["scene"]["kind"], float(spec["scene"]["Ca"])


def make_client(scheduler: str | None, workers: int | None):
    """``(client, cluster)``: ``scheduler=None``: a LocalCluster (``workers`` single-threaded
    processes, default: the cores; its dashboard at ``client.dashboard_link``); ``"serial"``: no
    Dask, ``(None, None)``; else the address of a running scheduler (cluster None)."""
    if scheduler == "serial":
        return None, None
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    import dask

    n = workers or os.cpu_count() or 1
    # the dashboard on a free port (":0"): a second sweep on the host must not fail on 8787.
    # WORKER_SATURATION: a worker holds only the task it runs, none queued behind it, so that a
    # fold task submitted ahead of the queued scans (``_FoldFollower``) starts at the next free
    # slot (with the default 1.1 it waited behind a scan already sent: 43 s in the Ca = 10 run)
    with dask.config.set({"distributed.scheduler.worker-saturation": WORKER_SATURATION}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
    return Client(cluster), cluster


WORKER_SATURATION = 1.0
"""Tasks a sweep's LocalCluster sends each worker thread at a time (Dask's default 1.1 rounds
up to 2 for one thread): 1, since a task takes seconds to minutes and the scheduler's round trip
for the next one is milliseconds."""


def run_sweep(specs: list[dict], out: str | os.PathLike, scheduler: str | None = None,
              workers: int | None = None, progress: ProgressCallback | None = None,
              folds: bool = True, on_client=None, should_stop: ShouldStop = None) -> dict:
    """:func:`sweep` on the client :func:`make_client` makes (closed afterwards: a
    LocalCluster's workers end with it); ``on_client(client)`` once it runs (``pairflow sweep``
    shows its dashboard link); ``should_stop`` as :func:`sweep`'s."""
    client, cluster = make_client(scheduler, workers)
    try:
        if on_client is not None and client is not None:
            on_client(client)
        return sweep(specs, out, client, progress=progress, folds=folds,
                     should_stop=should_stop)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
