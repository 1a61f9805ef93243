"""Headless runs: ``pairflow run`` / ``python -m pairflow run`` (app.run_cli over solver.headless
and solver.checkpoint; the progress line of app.progress)."""
from __future__ import annotations

import io
import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pairflow.app.cli import main as pairflow_main
from pairflow.app.progress import Progress
from pairflow.solver import headless
from pairflow.solver.checkpoint import CHECKPOINT_FILE, HISTORY_FILE, SCENE_FILE, SHAPES_FILE
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import History, Simulation

ROOT = Path(__file__).resolve().parents[1]
# two drops, cheap: N = 32, about 20 adaptive steps per 0.5 τc
DROPS = ["--kind", "drop", "--W", "6", "--Ca", "0.3", "--N", "32", "--dx0", "5",
         "--output-dt", "0.1", "--quiet"]
T2 = 0.3


def run(capsys, *argv):
    try:
        status = pairflow_main(["run", *map(str, argv)])
    except SystemExit as e:  # a value argparse refuses itself (--kind): exit status 2 as well
        status = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return status, out, err


def read_history(d: Path) -> tuple[list[str], np.ndarray]:
    lines = (d / HISTORY_FILE).read_text().splitlines()
    data = np.loadtxt(d / HISTORY_FILE, delimiter=",", skiprows=1, ndmin=2)
    return lines[0].split(","), data


def assert_same_run(a: Path, b: Path, tol: float = 0.0):
    ha, hb = read_history(a)[1], read_history(b)[1]
    assert ha.shape == hb.shape
    assert np.array_equal(np.isnan(ha), np.isnan(hb))
    assert np.nanmax(np.abs(ha - hb)) <= tol
    with np.load(a / SHAPES_FILE) as sa, np.load(b / SHAPES_FILE) as sb:
        assert sorted(sa.files) == sorted(sb.files)
        for k in sa.files:
            assert np.max(np.abs(sa[k] - sb[k])) <= tol, k


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted run to T2."""
    d = tmp_path_factory.mktemp("whole")
    assert pairflow_main(["run", *DROPS, "--t-end", str(T2), "--out", str(d)]) == 0
    return d


def test_drop_run_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    status, stdout, _ = run(capsys, *DROPS, "--t-end", 0.2, "--out", out)
    assert status == 0
    assert {p.name for p in out.iterdir()} == {SCENE_FILE, HISTORY_FILE, SHAPES_FILE,
                                              CHECKPOINT_FILE}  # no temporary files left
    scene = Scene.from_json((out / SCENE_FILE).read_text())
    assert (scene.kind, scene.W, scene.Ca, scene.N, scene.dx0, scene.t_end) == \
        ("drop", 6.0, 0.3, 32, 5.0, 0.2)

    header, hist = read_history(out)
    for col in ("t", "delta_x", "delta_u", "area_err", "perimeter_err", "nu_err", "dt",
                "tension_min", "tension_max", "x1_0", "x2_0", "x1_1", "x2_1"):
        assert col in header
    assert header[:len(History.COLUMNS)] == list(History.COLUMNS)
    assert hist.shape[1] == len(header) and hist.shape[0] > 3
    t = hist[:, header.index("t")]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] == pytest.approx(0.2, abs=1e-12)
    dx = hist[:, header.index("delta_x")]
    x1 = hist[:, header.index("x1_0")] - hist[:, header.index("x1_1")]
    assert np.allclose(dx, x1, atol=1e-12)  # ΔX is the centroids' distance
    assert np.all(hist[:, header.index("area_err")] < 1e-3)

    with np.load(out / SHAPES_FILE) as s:
        assert {"contour_0", "contour_1", "t"} <= set(s.files)
        assert s["contour_0"].shape == (32, 2)
        assert float(s["t"]) == pytest.approx(0.2, abs=1e-12)
        lead = s["contour_0"][:, 0].mean()
    assert lead == pytest.approx(hist[-1, header.index("x1_0")], abs=0.1)
    with np.load(out / CHECKPOINT_FILE, allow_pickle=False) as c:
        assert {"nodes_0", "multipliers_1", "reference_speeds_0", "t", "offset", "dt",
                "rejected", "history_t", "history_centroids"} <= set(c.files)

    m = re.search(r"final ΔX = (\S+)", stdout)
    assert m, stdout
    assert float(m.group(1)) == pytest.approx(dx[-1], abs=1e-9)
    assert "area error" in stdout and "perimeter error" in stdout


@pytest.mark.parametrize("argv, value", [
    (["--Ca", "-1"], "Ca=-1"),
    (["--kind", "capsule"], "capsule"),
    (["--W", "0.5"], "W=0.5"),
    (["--N", "63"], "N=63"),
    (["--preset", "no such preset"], "no such preset"),
])
def test_bad_input_exits_2_with_the_value(tmp_path, capsys, argv, value):
    out = tmp_path / "bad"
    status, stdout, err = run(capsys, *argv, "--out", out)
    assert status == 2
    assert value in err
    assert not out.exists()  # nothing is written for a scene that cannot run


def test_bad_input_through_pairflow(tmp_path, capsys):
    status, _, err = run(capsys, "--W", "0.5", "--out", tmp_path / "x")
    assert status == 2 and "W=0.5 is too narrow" in err


@pytest.mark.parametrize("t1", [0.2, 0.15], ids=["on the output grid", "off the grid"])
def test_resume_gives_the_uninterrupted_run(reference, tmp_path, capsys, t1):
    out = tmp_path / "split"
    assert run(capsys, *DROPS, "--t-end", t1, "--out", out)[0] == 0
    with np.load(out / SHAPES_FILE) as s:
        assert float(s["t"]) == pytest.approx(t1, abs=1e-12)  # the files hold the end state
    status, stdout, _ = run(capsys, *DROPS, "--t-end", T2, "--out", out, "--resume")
    assert status == 0 and "final ΔX" in stdout
    assert_same_run(reference, out)
    assert json.loads((out / SCENE_FILE).read_text())["t_end"] == T2


@pytest.mark.parametrize(("signum", "expected"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_resume_after_an_interrupt_mid_interval(reference, tmp_path, capsys, monkeypatch, signum,
                                                expected):
    """Ctrl-C, or the SIGTERM of ``docker stop`` / ``timeout``, between two output times: a
    checkpoint there, the shell's exit status, and the resumed run is the same."""
    step, calls = Simulation.step, []

    def interrupted_step(self, max_dt=None):
        calls.append(1)
        if len(calls) == 7:
            signal.raise_signal(signum)  # the handler only sets a flag
        return step(self, max_dt)

    out = tmp_path / "cut"
    monkeypatch.setattr(Simulation, "step", interrupted_step)
    before = signal.getsignal(signum)
    status, _, err = run(capsys, *DROPS, "--t-end", T2, "--out", out)
    assert status == expected and "--resume" in err
    assert signal.Signals(signum).name in err
    assert signal.getsignal(signum) == before  # the handler was given back
    with np.load(out / CHECKPOINT_FILE) as c:
        t_cut = float(c["t"])
    assert 0.0 < t_cut < T2 and len(read_history(out)[1]) == 8
    monkeypatch.setattr(Simulation, "step", step)
    assert run(capsys, *DROPS, "--t-end", T2, "--out", out, "--resume")[0] == 0
    assert_same_run(reference, out)


def test_temporaries_of_a_killed_write_are_removed(tmp_path, capsys):
    """A SIGKILL during ``atomic_write`` leaves ``.<file>.<random>.tmp``: a resume (and a fresh
    run) removes them, and leaves other files alone."""
    out = tmp_path / "killed"
    assert run(capsys, *DROPS, "--t-end", 0.1, "--out", out, "--quiet")[0] == 0
    stale = [out / f".{name}.k1ll3d.tmp" for name in (HISTORY_FILE, SHAPES_FILE)]
    keep = out / "notes.tmp"
    for path in [*stale, keep]:
        path.write_text("half-written")
    assert run(capsys, *DROPS, "--t-end", 0.15, "--out", out, "--resume", "--quiet")[0] == 0
    assert not any(p.exists() for p in stale) and keep.exists()
    stale[0].write_text("half-written")
    assert run(capsys, *DROPS, "--t-end", 0.1, "--out", out, "--overwrite", "--quiet")[0] == 0
    assert not stale[0].exists()


def test_resume_refuses_another_scene(reference, tmp_path, capsys):
    out = tmp_path / "other"
    assert run(capsys, *DROPS, "--t-end", 0.1, "--out", out)[0] == 0
    status, _, err = run(capsys, *DROPS, "--Ca", 0.5, "--t-end", T2, "--out", out, "--resume")
    assert status == 2 and "Ca (given 0.5, in the run 0.3)" in err
    # without scene options, --resume takes DIR's scene (and --t-end may change)
    status, _, _ = run(capsys, "--t-end", 0.2, "--out", out, "--resume", "--quiet")
    assert status == 0
    # a fresh run into a used DIR is refused unless --overwrite
    status, _, err = run(capsys, *DROPS, "--t-end", 0.1, "--out", out)
    assert status == 2 and "--resume" in err and "--overwrite" in err
    status, _, err = run(capsys, *DROPS, "--out", tmp_path / "empty", "--resume")
    assert status == 2 and "no checkpoint" in err


def test_scene_file_with_an_override(tmp_path, capsys):
    scene = Scene(kind="drop", W=6.0, Ca=0.3, N=32, dx0=5.0, nu=0.8, t_end=0.05,
                  output_dt=0.05)
    path = tmp_path / "scene.json"
    path.write_text(scene.to_json())
    out = tmp_path / "run"
    status, stdout, _ = run(capsys, "--scene", path, "--Ca", "0.5", "--quiet", "--out", out)
    assert status == 0 and "final ΔX" in stdout
    written = Scene.from_json((out / SCENE_FILE).read_text()).to_dict()
    assert written == scene.replace(Ca=0.5).to_dict()


def test_preset_with_overrides(tmp_path, capsys):
    out = tmp_path / "preset"
    status, _, _ = run(capsys, "--preset", "drops Ca=0.3", "--N", 32, "--dx0", 5, "--t-end",
                       0.02, "--quiet", "--out", out)
    assert status == 0
    written = Scene.from_json((out / SCENE_FILE).read_text()).to_dict()
    assert written == Scene.presets()["drops Ca=0.3"].replace(N=32, dx0=5.0, t_end=0.02).to_dict()


def test_a_stop_writes_everything_and_exits_3(tmp_path, capsys):
    # the first step (dt = 1e-3) is accepted; then the step may not shrink below dt_min
    out = tmp_path / "stop"
    status, stdout, err = run(capsys, *DROPS, "--tol", "1e-6", "--dt-min", "0.01", "--t-end", 1,
                              "--out", out)
    assert status == 3
    assert "time step underflow" in err and "t = 0.001" in err and "Recover with" in err
    assert "final ΔX" in stdout
    assert {SCENE_FILE, HISTORY_FILE, SHAPES_FILE, CHECKPOINT_FILE} <= {p.name for p in
                                                                         out.iterdir()}
    assert len(read_history(out)[1]) == 2


def test_python_m_pairflow_run_help(tmp_path):
    # run outside the repository: the installed package answers, not the source tree
    p = subprocess.run([sys.executable, "-m", "pairflow", "run", "--help"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    for opt in ("--kind", "--W", "--Ca", "--preset", "--scene", "--out", "--resume",
                "--checkpoint-every"):
        assert opt in p.stdout


def test_vesicle_resume_keeps_tensions_and_stretches(tmp_path, capsys):
    """Vesicles carry multipliers (tension) and reference stretches across the checkpoint."""
    ves = ["--kind", "vesicle", "--W", "6", "--N", "16", "--dx0", "6", "--output-dt", "0.05",
           "--quiet"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert run(capsys, *ves, "--t-end", 0.1, "--out", whole)[0] == 0
    assert run(capsys, *ves, "--t-end", 0.07, "--out", split)[0] == 0
    assert run(capsys, *ves, "--t-end", 0.1, "--out", split, "--resume")[0] == 0
    assert_same_run(whole, split)
    header, hist = read_history(whole)
    assert np.all(np.isfinite(hist[1:, header.index("tension_max")]))


def test_the_run_loop_without_the_command_line(reference, tmp_path):
    """solver.headless takes plain arguments: the same files as ``pairflow run``, the same
    refusals (a used directory), a stop request honoured with a checkpoint to resume from."""
    scene = Scene.from_json((reference / SCENE_FILE).read_text())
    out = tmp_path / "api"
    asked = []
    run = headless.open_run(scene, out)
    assert run.run(stop_requested=lambda: asked.append(1) or len(asked) > 5) == \
        headless.INTERRUPTED
    with pytest.raises(headless.RunExists):
        headless.open_run(scene, out)
    with pytest.raises(headless.SceneMismatch, match="Ca"):
        headless.open_run(scene.replace(Ca=0.5), out, resume=True)
    steps = []
    resumed = headless.open_run(scene, out, resume=True)
    assert resumed.run(on_step=lambda sim: steps.append(sim.state.t)) == headless.DONE
    assert steps and steps[-1] == pytest.approx(T2, abs=1e-12)
    assert_same_run(reference, out)


def test_history_to_csv_is_the_history_file(reference):
    """One writer: ``History.to_csv`` on an open text file gives history.csv's bytes."""
    from pairflow.solver import checkpoint as ck

    sim = Simulation(Scene.from_json((reference / SCENE_FILE).read_text()))
    ck.restore(sim, ck.load(reference / CHECKPOINT_FILE))
    buf = io.StringIO()
    sim.history.to_csv(buf)
    # the checkpoint holds the history up to its state: the file's, or (a t_end off the output
    # grid, as 3·0.1 ≠ 0.3 is) all of it but the last step
    text = buf.getvalue()
    written = (reference / HISTORY_FILE).read_text()
    assert written.startswith(text) and written.count("\n") - text.count("\n") in (0, 1)
    assert buf.getvalue().splitlines()[0].split(",") == sim.history.csv_header()


def test_progress_line():
    log = io.StringIO()  # not a terminal: a line when forced, and the last one on close
    p = Progress(10.0, "τc", label="t = ", per="steps", stream=log)
    p.update(1.0, note="ΔX = 5", force=True)
    p.update(2.5, note="ΔX = 4.9")
    assert log.getvalue().count("\n") == 1 and "t = 1 / 10 τc" in log.getvalue()
    p.close()
    last = log.getvalue().splitlines()[-1]
    assert "t = 2.5 / 10 τc" in last and "steps/s" in last and "ETA" in last
    assert last.endswith("ΔX = 4.9")
    bar = io.StringIO()
    p = Progress(0, "tasks", bar=True, stream=bar)
    p.update(3, total=4, force=True)
    assert bar.getvalue().startswith("[" + "#" * 22 + "." * 8 + "] 3 / 4 tasks")
    quiet = io.StringIO()
    p = Progress(10.0, "τc", stream=quiet, quiet=True)
    p.update(5.0, force=True)
    p.close()
    assert quiet.getvalue() == ""


def test_the_command_line_offers_the_scenes_schemes():
    from pairflow.app import run_cli
    from pairflow.solver.fields import SCHEMES

    assert run_cli.SCHEMES == SCHEMES
