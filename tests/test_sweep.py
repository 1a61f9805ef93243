"""``pairflow sweep`` (solver.sweep, solver.taskstore, app.sweep_cli): the grid syntax, resuming
without recomputing, the Dask path against the serial one, the tidy table, the command line's
errors."""
from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pairflow.solver import sweep
from pairflow.solver.scene import Scene

# free runs of tiny scenes: a fraction of a second each
BASE = {"kind": "vesicle", "N": 32, "tol": 1e-3, "nu": 0.65}


def tiny_specs():
    return sweep.free_specs(BASE, ["vesicle", "drop"], [10.0], [6.0, 8.0], [5.0], t_end=0.3)


def read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def numbers(rows):
    """The rows without their wall times (the only column a recomputation may change)."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def test_parse_values():
    assert sweep.parse_values("2,3.5", "W") == [2.0, 3.5]
    assert sweep.parse_values("2:4:0.5", "W") == [2.0, 2.5, 3.0, 3.5, 4.0]
    assert sweep.parse_values("5, 2:3:1 ,2", "W") == [2.0, 3.0, 5.0]
    for bad in ("", "2:1:1", "2:4:0", "a", "1:2"):
        with pytest.raises(ValueError, match="--W"):
            sweep.parse_values(bad, "W")


def test_sweep_resumes_without_recomputing(tmp_path, monkeypatch):
    specs = tiny_specs()
    first = sweep.sweep(specs, tmp_path)
    assert first["computed"] == len(specs) == 4 and not first["failures"]
    table = read(tmp_path / "sweep.csv")
    assert len(table) == 4 and {r["row"] for r in table} == {"free"}

    calls = []
    real = sweep.run_task
    monkeypatch.setattr(sweep, "run_task", lambda spec: calls.append(spec) or real(spec))
    again = sweep.sweep(specs, tmp_path)
    assert again["computed"] == 0 and calls == []
    assert read(tmp_path / "sweep.csv") == table

    # a task lost (or killed half-written) is the only one recomputed
    victim = tmp_path / "tasks" / f"{sweep.task_key(specs[2])}.json"
    victim.write_text('{"spec": ')
    third = sweep.sweep(specs, tmp_path)
    assert third["computed"] == 1 and calls == [specs[2]]
    assert numbers(read(tmp_path / "sweep.csv")) == numbers(table)  # the same numbers again


def test_table_rows_reproduce_their_scene(tmp_path):
    sweep.sweep(tiny_specs(), tmp_path)
    for row in read(tmp_path / "sweep.csv"):
        sc = Scene.from_json(row["scene"])
        assert (sc.kind, sc.Ca, sc.W, sc.N) == (row["kind"], float(row["Ca"]), float(row["W"]),
                                                int(row["N"]))
        assert float(row["t"]) == pytest.approx(0.3)
        assert row["stopped"] == ""
        assert float(row["delta_x"]) > 4.5  # moved from 5, not wildly


def test_a_failing_task_is_reported_and_the_rest_finish(tmp_path, monkeypatch):
    specs = tiny_specs()
    real = sweep.run_task

    def flaky(spec):
        if spec is specs[1] or spec == specs[1]:
            raise RuntimeError("worker lost")
        return real(spec)

    monkeypatch.setattr(sweep, "run_task", flaky)
    out = sweep.sweep(specs, tmp_path)
    assert out["computed"] == 3 and len(out["failures"]) == 1
    assert "worker lost" in out["failures"][0][1]
    monkeypatch.setattr(sweep, "run_task", real)
    assert sweep.sweep(specs, tmp_path)["computed"] == 1  # retried


def test_dask_path_gives_the_serial_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    specs = tiny_specs()
    sweep.sweep(specs, tmp_path / "serial")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        out = sweep.sweep(specs, tmp_path / "dask", client=client)
    assert out["computed"] == len(specs) and not out["failures"]
    a, b = read(tmp_path / "serial" / "sweep.csv"), read(tmp_path / "dask" / "sweep.csv")
    assert numbers(a) == numbers(b)


def test_a_failed_scan_between_two_widths_still_leaves_their_fold(tmp_path, monkeypatch):
    """A fold bracket across a width whose scan failed (12.5 here) is found once every scan is
    in, from the scans on both sides, as before folds started early; the twin without the
    failing width gives the same fold."""
    from test_branches import W_FOLD, synthetic

    from pairflow.solver import branches

    curve, _ = synthetic()
    monkeypatch.setattr(branches, "HeldCurve", curve)
    real = sweep.run_task

    def failing(spec, should_stop=None):
        if spec["task"] == "scan" and spec["scene"]["W"] == 12.5:
            raise RuntimeError("worker lost")
        return real(spec)

    monkeypatch.setattr(sweep, "run_task", failing)
    folds = {}
    for name, widths in (("gap", [11.0, 12.0, 12.5, 13.0, 14.0]),
                         ("twin", [11.0, 12.0, 13.0, 14.0])):
        specs = sweep.scan_specs(BASE, ["vesicle"], [10.0], widths, {})
        out = sweep.sweep(specs, tmp_path / name)
        assert len(out["failures"]) == (name == "gap")
        dg = json.loads((tmp_path / name / sweep.diagram_name("vesicle", 10.0)).read_text())
        (folds[name],) = dg["folds"]
    assert folds["gap"] == folds["twin"]
    assert abs(folds["gap"]["W"] - W_FOLD) <= folds["gap"]["W_error"]


def test_the_sweeps_cluster_sends_each_worker_one_task_at_a_time():
    """``make_client``'s LocalCluster keeps no task queued on a worker behind the one it runs
    (``WORKER_SATURATION``), so that a fold task submitted ahead of the queued scans starts at
    the next free slot. The process's own Dask setting (default 1.1: two tasks for one thread) is
    left as it was."""
    import dask
    pytest.importorskip("distributed")

    client, cluster = sweep.make_client(None, 1)
    try:
        assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.WORKER_SATURATION) \
            == sweep.WORKER_SATURATION == 1.0
    finally:
        client.close()
        cluster.close()
    assert dask.config.get("distributed.scheduler.worker-saturation") != 1.0  # not left set


def test_held_sweep_continues_branches_and_locates_the_fold(tmp_path, monkeypatch):
    """The held path of ``pairflow sweep`` end to end — scans per width, zeros into the table with
    their branch ids, the fold task, the diagram file — on the synthetic ΔU(ΔX; W) of
    test_branches (known fold at W = 12.3) in place of held pairs (the held pairs themselves are
    tested in test_branches and test_analysis)."""
    from test_branches import W_FOLD, synthetic

    from pairflow.solver import branches

    curve, calls = synthetic()
    monkeypatch.setattr(branches, "HeldCurve", curve)
    specs = sweep.scan_specs(BASE, ["vesicle"], [10.0], [11.0, 12.0, 13.0, 14.0], {})
    out = sweep.sweep(specs, tmp_path)
    assert not out["failures"] and out["tasks"] == 5  # four scans and one fold
    rows = read(tmp_path / "sweep.csv")
    zeros = [r for r in rows if r["row"] == "zero"]
    assert [(r["W"], r["stable"]) for r in zeros if float(r["delta_x"]) < 10] == [
        ("13.0", "True"), ("13.0", "False"), ("14.0", "True"), ("14.0", "False")]
    far = {r["branch"] for r in zeros if float(r["delta_x"]) > 10}
    assert len(far) == 1  # one branch through all four widths
    (fold,) = [r for r in rows if r["row"] == "fold"]
    dg = json.loads((tmp_path / sweep.diagram_name("vesicle", 10.0)).read_text())
    (f,) = dg["folds"]
    assert abs(f["W"] - W_FOLD) <= f["W_error"] and float(fold["W"]) == f["W"]
    assert len(dg["branches"]) == 3 and dg["wall_time_s"] > 0
    n = len(calls)
    sweep.sweep(specs, tmp_path)
    assert len(calls) == n  # resumed: nothing evaluated again


def test_a_fold_runs_as_soon_as_its_two_widths_are_scanned_and_gets_its_branch_ids(
        tmp_path, monkeypatch):
    """The fold between W = 12 and 13 is computed right after the scan at 13, before the scan
    at 14 (not after every scan: on a cluster it runs beside the scans still queued); its
    spec names no branch, and the diagram gives it the ids of the stable and unstable branches
    that end at W = 13."""
    from test_branches import synthetic

    from pairflow.solver import branches

    curve, _ = synthetic()
    monkeypatch.setattr(branches, "HeldCurve", curve)
    order = []
    real = sweep.run_task

    def recorded(spec, should_stop=None):
        order.append((spec["task"], spec["scene"]["W"]))
        assert "stable_branch" not in spec
        return real(spec)

    monkeypatch.setattr(sweep, "run_task", recorded)
    specs = sweep.scan_specs(BASE, ["vesicle"], [10.0], [11.0, 12.0, 13.0, 14.0], {})
    sweep.sweep(specs, tmp_path)
    assert [task for task, _ in order] == ["scan", "scan", "scan", "fold", "scan"]
    dg = json.loads((tmp_path / sweep.diagram_name("vesicle", 10.0)).read_text())
    (f,) = dg["folds"]
    ends = {b["id"]: b["stable"] for b in dg["branches"]
            if [p["W"] for p in b["points"]] == [13.0, 14.0]}
    assert ends == {f["stable_branch"]: True, f["unstable_branch"]: False}


def test_a_failing_fold_task_is_counted_once(tmp_path, monkeypatch):
    """tasks = computed + reused + failed also when a fold task fails (it was left out of
    ``tasks``, and the summary printed "-1 reused")."""
    from test_branches import synthetic

    from pairflow.solver import branches, folds

    curve, _ = synthetic()
    monkeypatch.setattr(branches, "HeldCurve", curve)

    def no_fold(*args, **kwargs):
        raise ValueError("no fold here")

    monkeypatch.setattr(folds, "locate_fold", no_fold)
    specs = sweep.scan_specs(BASE, ["vesicle"], [10.0], [11.0, 12.0, 13.0, 14.0], {})
    out = sweep.sweep(specs, tmp_path)
    assert out["tasks"] == 5 and out["computed"] == 4 and len(out["failures"]) == 1
    again = sweep.sweep(specs, tmp_path)
    assert again["tasks"] == 5 and again["computed"] == 0 and len(again["failures"]) == 1


def test_command_line_errors(capsys, tmp_path):
    from pairflow.app.cli import main

    assert main(["sweep", "--W", "2:1:1", "--out", str(tmp_path)]) == 2
    assert "--W '2:1:1'" in capsys.readouterr().err
    assert main(["sweep", "--kind", "capsule", "--W", "6", "--out", str(tmp_path)]) == 2
    assert "capsule" in capsys.readouterr().err
    assert main(["sweep", "--W", "1.0", "--out", str(tmp_path)]) == 2  # narrower than the particle
    assert "W=1.0" in capsys.readouterr().err
    assert main(["sweep", "--kind", " , ", "--W", "6", "--out", str(tmp_path)]) == 2
    assert "no particle kind" in capsys.readouterr().err


def test_progress_is_reported_as_tasks_finish(tmp_path):
    specs = tiny_specs()
    seen = []
    sweep.sweep(specs, tmp_path, progress=lambda *a: seen.append(a))
    assert seen[0] == (0, 4, 0) and seen[-1] == (4, 4, 0)
    assert [f for f, _, _ in seen] == sorted(f for f, _, _ in seen)  # never backwards
    seen.clear()
    sweep.sweep(specs, tmp_path, progress=lambda *a: seen.append(a))
    assert seen == [(4, 4, 0)]  # all reused, at once


def test_the_grid_from_options_or_from_python():
    from pairflow.app.cli import build_parser

    ns = build_parser().parse_args(["sweep", "--kind", "vesicle,drop", "--Ca", "10", "--W",
                                    "6,8", "--analysis", "free", "--dx0", "5", "--t-end", "0.3",
                                    "--N", "32", "--tol", "1e-3", "--out", "x"])
    assert sweep.specs_from_args(ns) == tiny_specs() == sweep.grid_specs(
        "vesicle,drop", "10", "6,8", analysis="free", dx0="5", t_end=0.3, N=32, tol=1e-3)


def test_the_time_scheme_reaches_every_tasks_scene(capsys):
    """``--scheme bdf2`` puts BDF2 in every task's scene, so a held sweep relaxes its pairs with
    it, and its tasks are stored apart from the step-doubling ones (another task key); the
    default is the Scene's step doubling, and an unknown scheme is refused by name."""
    from pairflow.app.cli import build_parser, main
    from pairflow.solver.taskstore import task_key

    args = ["sweep", "--W", "6,8", "--out", "x"]
    default = sweep.specs_from_args(build_parser().parse_args(args))
    bdf2 = sweep.specs_from_args(build_parser().parse_args([*args, "--scheme", "bdf2"]))
    assert [s["scene"]["scheme"] for s in default] == ["implicit"] * 2 == [
        s["scene"]["scheme"] for s in sweep.grid_specs(W="6,8")]
    assert [s["scene"]["scheme"] for s in bdf2] == ["bdf2"] * 2
    assert not {task_key(s) for s in default} & {task_key(s) for s in bdf2}
    with pytest.raises(SystemExit) as exc:
        main([*args, "--scheme", "rk4"])
    assert exc.value.code == 2 and "'rk4'" in capsys.readouterr().err


def test_command_line_sweep_serial(capsys, tmp_path):
    from pairflow.app.cli import main

    argv = ["sweep", "--analysis", "free", "--kind", "drop", "--Ca", "0.3", "--W", "6",
            "--dx0", "5", "--t-end", "0.1", "--N", "32", "--tol", "1e-3", "--scheduler",
            "serial", "--out", str(tmp_path)]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "1 tasks computed, 0 reused, 0 failed" in out
    assert "1 / 1 tasks" in err  # the bar's last state
    assert main([*argv, "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "0 tasks computed, 1 reused" in out and err == ""
    rows = read(tmp_path / "sweep.csv")
    assert len(rows) == 1 and rows[0]["scheme"] == "implicit" and rows[0]["tol"] == "0.001"


def test_newton_sweep_solves_the_diagram_directly(capsys, tmp_path):
    """``--analysis newton`` on drops (N = 32, Ca = 0.3) at W = 10 and 11: seeds at both
    widths, the branches followed by continuation. The diagram has the fold between W = 10 and
    11 (10.355 at N = 32: test_continuation), a stable branch of short pairs and an unstable
    one meeting there, every point's pair rate of the sign its stability says, and the fold and
    the points in sweep.csv; a rerun reuses the two tasks. (A fold that two seeds reach is kept
    once: test_continuation's synthetic parts; with a third seed at 10.5 this test took 50 s.)"""
    from pairflow.app.cli import main
    from pairflow.solver.phase_diagram import PhaseDiagram

    argv = ["sweep", "--analysis", "newton", "--kind", "drop", "--Ca", "0.3", "--W",
            "10,11", "--N", "32", "--dx-max", "8", "--scheduler", "serial", "--quiet",
            "--out", str(tmp_path)]
    assert main(argv) == 0
    out, _ = capsys.readouterr()
    assert "2 tasks computed" in out
    dg = PhaseDiagram.from_json((tmp_path / sweep.diagram_name("drop", 0.3)).read_text())
    assert len(dg.folds) >= 1
    f = min(dg.folds, key=lambda f: abs(f.W - 10.355))
    assert abs(f.W - 10.355) < 1e-3 and f.W_error < 1e-4 and f.side == "above"
    st, un = dg.branches[f.stable_branch], dg.branches[f.unstable_branch]
    assert st.stable and not un.stable
    assert min(x for _, x, _ in st.points) < f.delta_x < min(x for _, x, _ in un.points)
    assert all(w > f.W for w, _, _ in st.points + un.points)
    assert dg.eigenvalues
    for e in dg.eigenvalues:
        assert (e["pair_rate"] < 0) == dg.branches[e["branch"]].stable
        # the shape modes at fixed ΔX, resolved ones found: complex ones in conjugate pairs (a
        # real linearisation), and decaying ones among them. (Not all decay: at W = 11 the
        # close pair's leading one, +0.014 ± 0.020i /τc at N = 32 and 64, is a lateral
        # oscillation of the centred pair; docs/steady.md, "Stability")
        lam = np.array([complex(re, im) for re, im in e["shape"]])
        assert len(lam) >= 3 and (lam.real < 0).any(), e
        for z in lam[:-1]:  # the last may be half of a pair cut off by the count
            assert abs(z.imag) < 1e-12 or np.abs(lam - z.conjugate()).min() < 1e-8, e
    rows = read(tmp_path / "sweep.csv")
    assert [float(r["W"]) for r in rows if r["row"] == "fold"] == [f.W]
    assert sum(abs(g.W - f.W) < 1e-3 for g in dg.folds) == 1
    # beside the diagram, every point's stationary state ("Recompute this W" continues from
    # them): the same points, under the same branches, contours of N = 32 nodes ΔX apart
    from pairflow.solver import diagram_states

    states = diagram_states.load(diagram_states.states_path(
        tmp_path / sweep.diagram_name("drop", 0.3)))
    assert sorted(zip(states.W, states.delta_x, states.branch, strict=True)) == sorted(
        (p["W"], p["delta_x"], p["branch"]) for p in dg.points())
    assert states.N == 32 and states.sigmas.shape[2] == 0  # drops carry no tension
    for i in range(len(states)):
        c0, c1 = states.contours(i)
        assert c0.centroid[0] - c1.centroid[0] == pytest.approx(states.delta_x[i], abs=1e-9)
    assert sum(r["row"] == "zero" for r in rows) >= len(dg.eigenvalues)
    assert main(argv) == 0
    assert "0 tasks computed, 2 reused" in capsys.readouterr()[0]


def test_newton_sweep_needs_two_finite_widths(capsys, tmp_path):
    from pairflow.app.cli import main

    assert main(["sweep", "--analysis", "newton", "--W", "6", "--out", str(tmp_path)]) == 2
    assert "needs two or more finite widths, got --W 6" in capsys.readouterr().err


def test_sigterm_keeps_the_finished_tasks_and_the_rerun_resumes(tmp_path):
    """``pairflow sweep`` as ``docker stop`` or ``timeout`` ends it, in a subprocess: SIGTERM
    once the first of four serial free runs is stored exits 143 (it used to die of the signal,
    status -15 here, with no word of what was kept), says what was kept and how to go on, keeps
    the finished tasks, stores no half-done one (the one running stops within a step), writes
    no table of a partial grid; the same command again computes only the rest."""
    from pairflow.app.cli import main

    out = tmp_path / "sweep"
    argv = ["sweep", "--analysis", "free", "--kind", "drop", "--Ca", "0.3", "--W", "6,7,8,9",
            "--dx0", "5", "--t-end", "2", "--N", "32", "--tol", "1e-3", "--scheduler",
            "serial", "--quiet", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-m", "pairflow", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list((out / "tasks").glob("*.json")):
            assert proc.poll() is None and time.monotonic() < deadline, "no task finished"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    kept = len(list((out / "tasks").glob("*.json")))
    assert 1 <= kept < 4 and "Traceback" not in err
    assert "interrupted (SIGTERM)" in err and f"{kept} finished tasks are kept" in err
    assert "run the same command again" in err
    assert not (out / "sweep.csv").exists()
    assert main(argv) == 0
    assert len(read(out / "sweep.csv")) == 4
    done = [json.loads(p.read_text()) for p in (out / "tasks").glob("*.json")]
    assert len(done) == 4 and all(d["result"]["t"] == pytest.approx(2) for d in done)


def test_a_stop_inside_a_serial_task_stores_it_not_and_runs_nothing_more(tmp_path, monkeypatch):
    """``should_stop`` given to the sweep (what the signals set): asked True in the second
    task's run, that run ends at its next step (``Cancelled``: not stored, not failed), no later
    task starts, the first task stays stored, no table is written; the next sweep reuses the
    first and computes the other three."""
    from pairflow.solver.simulation import Simulation

    specs = tiny_specs()
    runs: list[list] = []  # the steps of each free run, by run
    real_step = Simulation.step

    def step(self, max_dt=None):
        if not runs or runs[-1][0] is not self:
            runs.append([self])
        runs[-1].append(1)
        return real_step(self, max_dt)

    monkeypatch.setattr(Simulation, "step", step)
    stop_after = 3  # steps of the second run

    def should_stop():
        return len(runs) >= 2 and len(runs[1]) - 1 >= stop_after

    out = sweep.sweep(specs, tmp_path, should_stop=should_stop)
    assert out["interrupted"] and out["computed"] == 1 and out["kept"] == 1
    assert not out["failures"] and not (tmp_path / "sweep.csv").exists()
    assert len(runs) == 2 and len(runs[1]) - 1 == stop_after  # stopped inside the run
    monkeypatch.setattr(Simulation, "step", real_step)
    again = sweep.sweep(specs, tmp_path)
    assert again["computed"] == 3 and not again["interrupted"] and not again["failures"]
