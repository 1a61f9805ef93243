"""The explorer's Phase diagram view (app.explorer.phase, .diagrams, .scan): the diagram files,
what the sources hold, tapping a point, the moving point, "Recompute this W" (synthetic and real
scans), and the view in Debian's chromium.

The precomputed diagrams are synthetic, written to a temporary directory: ``diagrams.STATIC_DIR``
is monkeypatched for the in-process page, the ``PAIRFLOW_STATIC_DIR`` variable for the served one.
"""
from __future__ import annotations

import math
import shutil
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from bokeh.models import Line
from explorer_browser import pause, series_after_pause, wait_state
from test_explorer import SMALL, new_page, small_page

from pairflow.app.explorer import diagrams, phase, scan
from pairflow.app.explorer.diagrams import available, nearest
from pairflow.app.explorer.page import create_app
from pairflow.app.explorer.scan import ScanJob
from pairflow.app.explorer.slots import RunSlots
from pairflow.app.explorer.status import ScanState
from pairflow.app.explorer.worker import live_workers, warm_up
from pairflow.solver import branches
from pairflow.solver.branches import Branch
from pairflow.solver.folds import Fold
from pairflow.solver.phase_diagram import PhaseDiagram
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import History

ROOT = Path(__file__).resolve().parents[1]

DX = History.COLUMNS.index("delta_x")


def synthetic(kind: str = "vesicle", Ca: float = 10.0, wall: float = 1800.0) -> PhaseDiagram:
    """Two stable branches, one unstable one, and the fold where the unstable one meets the
    first stable one (values made up; the second point of the unstable branch has no error)."""
    scene = Scene(kind=kind, Ca=Ca, W=8.0, dx0=10.0, N=48, tol=1e-3).to_dict()
    return PhaseDiagram(kind, Ca, [], [
        Branch(0, True, [(4.0, 3.5, 0.01), (6.0, 3.6, 0.02), (8.0, 3.8, 0.05)]),
        Branch(1, False, [(4.0, 6.0, 0.1), (6.0, 5.2, math.inf), (8.0, 4.5, 0.2)]),
        Branch(2, True, [(8.0, 13.0, 0.1), (12.0, 20.0, 0.2), (16.0, 27.0, 0.3)]),
    ], [Fold(9.0, 0.25, 4.1, 0.3, 0, 1, "below")], wall, scene)


def write(directory, d: PhaseDiagram) -> None:
    (directory / f"phase_diagram_{d.kind}_Ca{d.Ca:g}.json").write_text(d.to_json())


@pytest.fixture
def static(tmp_path, monkeypatch):
    """An empty diagram directory the in-process loader reads (the variable unset)."""
    monkeypatch.delenv(diagrams.STATIC_ENV, raising=False)
    monkeypatch.setattr(diagrams, "STATIC_DIR", tmp_path)
    return tmp_path


@pytest.fixture
def diagram(static) -> PhaseDiagram:
    d = synthetic()
    write(static, d)
    return d


def index_of(page, W, dx) -> int:
    data = page.phase.points.data
    return next(i for i in range(len(data["W"]))
                if data["W"][i] == W and data["delta_x"][i] == dx)


class FakeCurve:
    """ΔU(ΔX) = (ΔX − 5)(8 − ΔX)/100 in place of held pairs: zeros at 5 (unstable: − to +)
    and at 8 (stable: + to −), each evaluation instant."""

    made = 0

    def __init__(self, scene, atol, t_max):
        type(self).made += 1
        self.runs = {}

    def __call__(self, x, atol=None):
        x = float(x)
        if x not in self.runs:
            self.runs[x] = SimpleNamespace(delta_x=x, delta_u=(x - 5.0) * (8.0 - x) / 100.0,
                                           error=1e-9, t=10.0, settled=True)
        return self.runs[x].delta_u


class GatedCurve(FakeCurve):
    """FakeCurve whose evaluations wait for ``gate``: a scan that stays running."""

    gate = threading.Event()

    def __call__(self, x, atol=None):
        assert self.gate.wait(20), "the test never opened the gate"
        return super().__call__(x, atol)


# --- the files ---------------------------------------------------------------------------------


def test_loader_reads_every_diagram_and_picks_the_nearest_ca_of_the_kind(static):
    for d in (synthetic("vesicle", 10.0), synthetic("vesicle", 100.0), synthetic("drop", 0.3)):
        write(static, d)
    (static / "phase_diagram_broken.json").write_text("{not json")
    (static / "other.json").write_text("{}")  # not a diagram's name: not read
    files, bad = available()
    assert sorted((f.diagram.kind, f.diagram.Ca) for f in files) == [
        ("drop", 0.3), ("vesicle", 10.0), ("vesicle", 100.0)]
    assert len(bad) == 1 and "phase_diagram_broken.json" in bad[0]
    # nearest in log Ca: 30 is nearer 10 (×3) than 100 (×3.3), 40 nearer 100 (×2.5 vs ×4)
    assert nearest(files, "vesicle", 30.0).diagram.Ca == 10.0
    assert nearest(files, "vesicle", 40.0).diagram.Ca == 100.0
    assert nearest(files, "drop", 5.0).diagram.Ca == 0.3
    assert nearest([f for f in files if f.diagram.kind == "vesicle"], "drop", 0.3) is None


def test_the_environment_variable_replaces_the_static_dir(tmp_path, monkeypatch):
    write(tmp_path, synthetic("drop", 0.3))
    monkeypatch.setenv(diagrams.STATIC_ENV, str(tmp_path))
    assert diagrams.static_dir() == tmp_path
    assert [f.diagram.kind for f in available()[0]] == ["drop"]


def test_the_installed_diagrams_are_the_pairflow_static_package():
    # the shipped diagrams are found in the installed data package, whatever the working directory
    import pairflow.static

    assert diagrams._default_static_dir() == Path(pairflow.static.__file__).parent
    shipped = sorted(p.name for p in (ROOT / "static").glob("phase_diagram_*.json"))
    found = sorted(f.path.name for f in available(diagrams._default_static_dir())[0])
    assert shipped and found == shipped


# --- the view's sources ------------------------------------------------------------------------


def test_the_sources_hold_exactly_the_branch_points_and_the_fold(diagram):
    page = new_page()  # vesicle, Ca = 10: the diagram's
    v = page.phase
    got = sorted(zip(v.points.data["W"], v.points.data["delta_x"], v.points.data["stable"],
                     v.points.data["branch"], strict=True))
    want = sorted((p["W"], p["delta_x"], p["stable"], p["branch"]) for p in diagram.points())
    assert got == want and len(got) == 9
    # the error bars: finite errors as whiskers, the unknown one none
    i = index_of(page, 6.0, 3.6)
    assert (v.points.data["lower"][i], v.points.data["upper"][i]) == pytest.approx((3.58, 3.62))
    j = index_of(page, 6.0, 5.2)
    assert math.isnan(v.points.data["lower"][j]) and "?" in v.points.data["err_text"][j]
    # one line per stability, branches separated by NaN; solid stable, dashed unstable
    stable = np.array(v.stable_line.data["delta_x"])
    assert np.isnan(stable).sum() == 1
    assert sorted(stable[~np.isnan(stable)]) == [3.5, 3.6, 3.8, 13.0, 20.0, 27.0]
    assert list(v.unstable_line.data["delta_x"]) == [6.0, 5.2, 4.5]
    lines = {r.data_source.name: r.glyph for r in v.figure.renderers
             if type(r.glyph).__name__ == "Line"}
    assert lines["phase_stable_line"].line_dash == []
    assert lines["phase_unstable_line"].line_dash == Line(line_dash="dashed").line_dash != []
    legends = {item.label["value"] for item in v.figure.legend[0].items}
    assert {"stable", "unstable", "fold (saddle-node)"} <= legends
    # the fold: a star at (W, ΔX) with its W error as a whisker
    assert list(v.folds.data["W"]) == [9.0] and list(v.folds.data["delta_x"]) == [4.1]
    assert (v.folds.data["left"][0], v.folds.data["right"][0]) == (8.75, 9.25)
    stars = [r for r in v.figure.renderers if r.data_source is v.folds]
    assert stars and stars[0].glyph.marker == "star"
    # the caption names the diagram
    text = v.caption.object
    assert "vesicle, Ca = 10" in text and "computed in 30.0 min" in text
    assert "phase_diagram_vesicle_Ca10.json" in text and "differs" not in text


def test_caption_says_when_the_ca_differs_and_when_no_diagram_matches(diagram):
    page = new_page()
    page.model.Ca = 12.0
    text = page.phase.caption.object
    assert "Ca = 10" in text and "Ca = 12 differs" in text
    assert len(page.phase.points.data["W"]) == 9  # the nearest one is drawn
    page.model.kind = "drop"
    text = page.phase.caption.object
    assert "no precomputed diagram for drop, Ca = 12" in text
    assert len(page.phase.points.data["W"]) == 0 and len(page.phase.folds.data["W"]) == 0


def test_the_fold_line_view_draws_the_diagrams_line_and_marks_the_scene(static):
    """A diagram with a ``fold_line`` (kept through its JSON) is drawn in the fold-line figure
    in increasing Ca, the running scene's (Ca, W) marked and moved with it; a diagram without
    one draws nothing there and the caption says so."""
    d = synthetic()
    d.fold_line = [{"Ca": 20.0, "W": 8.8, "delta_x": 4.0}, {"Ca": 5.0, "W": 9.2, "delta_x": 4.2},
                   {"Ca": 10.0, "W": 9.0, "delta_x": 4.1}]
    write(static, d)
    write(static, synthetic("drop", 0.3))
    page = new_page()
    v = page.phase
    assert list(v.fold_line.data["Ca"]) == [5.0, 10.0, 20.0]
    assert list(v.fold_line.data["W"]) == [9.2, 9.0, 8.8]
    assert "fold line (below right) is the fold followed in Ca from 5 to 20" in v.caption.object
    assert v.fold_scene.data == {"Ca": [page.model.Ca], "W": [page.model.W]}
    page.model.W = 11.0
    assert v.fold_scene.data["W"] == [11.0]
    page.model.kind = "drop"
    assert len(v.fold_line.data["Ca"]) == 0
    assert "This diagram has no fold line." in v.caption.object


def test_an_empty_directory_says_no_precomputed_diagram(static):
    page = new_page()
    assert "no precomputed diagram for vesicle, Ca = 10" in page.phase.caption.object
    assert len(page.phase.points.data["W"]) == 0


# --- tapping a point ---------------------------------------------------------------------------


def test_tapping_a_point_loads_its_scene(diagram):
    page = new_page()
    page.model.Ca = 12.0  # the nearest diagram (Ca = 10) is shown: the tap sets its Ca
    page.phase.points.selected.indices = [index_of(page, 12.0, 20.0)]  # as Bokeh's TapTool
    m = page.model
    assert (m.kind, m.Ca, m.W, m.unbounded, m.dx0, m.nu) == ("vesicle", 10.0, 12.0, False, 20.0,
                                                             0.65)
    s = page.worker.scene
    assert (s.W, s.Ca, s.dx0) == (12.0, 10.0, 20.0) and not page.alert.visible
    assert page.phase.points.selected.indices == []  # tapping it again loads it again


def test_tapping_a_point_too_close_for_the_initial_shape_shows_the_scene_error(diagram):
    page = new_page()
    before = page.worker.scene.to_dict()
    page.phase.points.selected.indices = [index_of(page, 4.0, 3.5)]  # ellipses along x overlap
    assert page.model.dx0 == 3.5 and page.model.W == 4.0
    assert page.alert.visible and "dx0=3.5" in page.alert.object
    assert page.worker.scene.to_dict() == before  # the last valid scene goes on


# --- the moving point --------------------------------------------------------------------------


def test_the_current_point_follows_the_frames_and_stays_one_point(static):
    page = small_page()  # W = 6
    page.run()
    for _ in range(3):
        page.worker.process(max_steps=4)
        dx = page.worker.sim.history.rows[-1][DX]
        assert page.phase.current.data == {"W": [6.0], "delta_x": [pytest.approx(dx)]}
    assert page.worker.sim.state.t > 0
    page.model.unbounded = True  # no W: not placed, and the caption says so
    page.worker.process(max_steps=2)
    assert page.phase.current.data == {"W": [], "delta_x": []}
    assert "unbounded" in page.phase.caption.object


# --- "Recompute this W" ------------------------------------------------------------------------


def test_recompute_overlays_the_scan_of_a_synthetic_evaluator(diagram):
    page = small_page()  # W = 6; accuracy as loaded
    v = page.phase
    seen = []
    v.status.param.watch(lambda e: seen.append(e.new), ["object"])
    v.scan_method = "relaxation"
    v.scan_kw = {"xs": [4.0, 6.0, 7.0, 9.0, 10.0], "evaluator": FakeCurve}
    v.recompute_button.clicks += 1
    scan = v.last_scan
    assert scan is not None and scan.W == 6.0 and scan.kind == "vesicle"
    assert [z.stable for z in scan.zeros] == [False, True]
    assert [z.delta_x for z in scan.zeros] == pytest.approx([5.0, 8.0], abs=0.02)
    assert list(v.scan_zeros.data["W"]) == [6.0, 6.0]
    assert list(v.scan_zeros.data["delta_x"]) == [z.delta_x for z in scan.zeros]
    assert v.scan_zeros.data["fill"] == ["white", diagrams.SCAN_COLOUR]  # unstable open
    assert list(v.scan_samples.data["delta_x"]) == [s.delta_x for s in scan.samples]
    assert list(v.scan_samples.data["delta_u"]) == [s.delta_u for s in scan.samples]
    assert any(s.startswith("computing W = 6 R (") for s in seen)
    assert "done, W = 6 R: 2 stationary point(s)" in v.status.object
    assert not v.recompute_button.disabled and v.cancel_button.disabled
    assert "W = 6 R" in v.scan_figure.title.text
    # another kind: the overlay belonged to the other diagram and goes
    page.model.kind = "drop"
    assert len(v.scan_zeros.data["W"]) == 0 and len(v.scan_samples.data["delta_x"]) == 0


def test_recompute_runs_the_real_scan_on_a_tiny_scene(static):
    page = new_page()
    page.load_scene_json(Scene(W=6.0, N=32, tol=1e-4, dx0=10.0).to_json())
    v = page.phase
    # three samples far to near, then the refinement of a sign change (~15 s on one core)
    v.scan_method = "relaxation"
    v.scan_kw = {"xs": [8.0, 10.0, 13.0], "xtol": 0.3}
    v.recompute_button.clicks += 1  # synchronous without a document
    scan = v.last_scan
    assert scan is not None and scan.W == 6.0 and scan.scene["N"] == 32
    assert len(scan.samples) >= 3
    assert list(v.scan_samples.data["delta_x"]) == [s.delta_x for s in scan.samples]
    assert list(v.scan_samples.data["delta_u"]) == [s.delta_u for s in scan.samples]
    signs = np.sign([s.delta_u for s in scan.samples])
    assert (len(scan.zeros) > 0) == bool(np.any(signs[:-1] * signs[1:] < 0))
    assert list(v.scan_zeros.data["delta_x"]) == [z.delta_x for z in scan.zeros]
    assert v.scan_zeros.data["stable"] == [z.stable for z in scan.zeros]
    assert "done, W = 6 R" in v.status.object


def test_recompute_solves_the_width_by_newton_by_default(static):
    """The default "Recompute this W" (``phase.RECOMPUTE_METHOD``): held Newton solves at the
    scene's width, for a drop pair at W = 11, Ca = 0.3 (N = 32; a few seconds): the stable
    short pair and the unstable one of the drop diagram (3.048 and 5.793 at N = 32, as the
    Newton sweep and the continuation tests find them), their pair rates of opposite sign, and
    exact samples (no settling error)."""
    page = new_page()
    page.load_scene_json(Scene(kind="drop", W=11.0, Ca=0.3, N=32, tol=1e-4, dx0=6.0).to_json())
    v = page.phase
    assert v.scan_method == "newton"
    v.scan_kw = {"dx_max": 8.0}
    v.recompute_button.clicks += 1
    scan = v.last_scan
    assert scan is not None and scan.W == 11.0 and scan.kind == "drop"
    assert [z.stable for z in scan.zeros] == [True, False]
    assert [z.delta_x for z in scan.zeros] == pytest.approx([3.048, 5.793], abs=0.005)
    assert scan.zeros[0].slope < 0 < scan.zeros[1].slope
    assert all(s.error == 0.0 and s.settled for s in scan.samples)
    assert v.scan_zeros.data["stable"] == [True, False]
    assert "done, W = 11 R: 2 stationary point(s)" in v.status.object
    with pytest.raises(ValueError, match="scan method 'bisection'"):
        v.job.start(page.model.scene(), "bisection")


def test_recompute_continues_from_the_diagrams_states_where_they_fit(static, monkeypatch):
    """With the shipped Ca = 10 diagram and its states in the directory, "Recompute this W"
    continues from them for a scene they fit (W within their widths, same N); for N = 48, or
    W = 25 beyond their widths, it scans the width; the status says which. (The computations
    are stand-ins that record their call: tests/test_recompute.py checks the real ones.)"""
    for name in ("phase_diagram_vesicle_Ca10.json", "phase_diagram_vesicle_Ca10.states.npz"):
        shutil.copy(ROOT / "static" / name, static / name)
    calls = []

    def stand_in(method):
        def run(scene, should_stop=None, on_sample=None, **kw):
            calls.append((method, scene.W, scene.N, sorted(kw)))
            return branches.WidthScan(scene.kind, scene.Ca, scene.W, [], [], 0.0, None,
                                      scene.to_dict())
        return run

    monkeypatch.setitem(scan.SCANS, "continuation", stand_in("continuation"))
    monkeypatch.setitem(scan.SCANS, "newton", stand_in("newton"))
    page = new_page()
    v = page.phase
    statuses = []
    for W, N in ((12.25, 64), (12.25, 48), (25.0, 64)):
        page.load_scene_json(Scene(kind="vesicle", W=W, Ca=10.0, N=N, dx0=4.0).to_json())
        v.recompute_button.clicks += 1
        statuses.append(v.status.object)
    assert calls == [("continuation", 12.25, 64, ["diagram", "states"]),
                     ("newton", 12.25, 48, []), ("newton", 25.0, 64, [])]
    assert "by continuation from the diagram's neighbouring points" in statuses[0]
    assert "from 0 samples" in statuses[1] and "continuation" not in statuses[1]
    # a states file that cannot be read is no states: the width is scanned, nothing breaks
    (static / "phase_diagram_vesicle_Ca10.states.npz").write_bytes(b"not a zip file")
    assert diagrams.states_of(v.shown) is None
    page.load_scene_json(Scene(kind="vesicle", W=12.25, Ca=10.0, N=64, dx0=4.0).to_json())
    v.recompute_button.clicks += 1
    assert calls[-1] == ("newton", 12.25, 64, [])


def test_go_to_the_stationary_state_from_the_running_pair(static):
    """"Go to the stationary state" without a run says so; after a few steps of a pair of
    circular drops at W = 11, Ca = 0.3 started at ΔX = 4.1 (N = 32), Newton from the run's
    current shapes lands on the pair it is heading for, the stable short one (3.048, as
    "Recompute this W" finds it; the unstable 5.793 is as near by ΔX, and a plain secant went
    there), shown with its stability and pair rate; the run's own state is left alone."""
    page = new_page()
    v = page.phase
    shapes = v.shapes
    v.shapes = lambda: None  # as before a simulation exists
    v.stationary_button.clicks += 1
    assert "No run to start from yet" in v.status.object
    v.shapes = shapes
    page.load_scene_json(Scene(kind="drop", shape="circle", W=11.0, Ca=0.3, N=32, tol=1e-4,
                               dx0=4.1).to_json())
    page.run_button.clicks += 1
    page.worker.process(max_steps=5)
    page.pause_button.clicks += 1  # this page's one run slot goes back to the job
    page.worker.process(max_steps=1)
    t = page.worker.sim.state.t
    x_run = page.worker.sim.delta_x()
    v.stationary_button.clicks += 1
    scan = v.last_scan
    assert scan is not None and len(scan.zeros) == 1, v.status.object
    z = scan.zeros[0]
    assert z.stable and z.slope < 0 and abs(z.delta_x - 3.048) < 0.005
    assert abs(x_run - 3.048) > 0.05  # it went there, the run had not
    assert "stable, dΔU/dΔX = -" in v.status.object
    assert page.worker.sim.state.t == t and page.worker.sim.delta_x() == x_run


def test_a_second_click_while_a_scan_runs_starts_nothing_and_cancel_ends_it(static):
    page = small_page()
    v = page.phase
    v.job.threaded = True  # as when served; its updates are delivered on the scan's thread
    GatedCurve.gate.clear()
    GatedCurve.made = 0
    v.scan_method = "relaxation"
    v.scan_kw = {"xs": [4.0, 6.0, 9.0], "evaluator": GatedCurve}
    v.recompute_button.clicks += 1
    v.recompute_button.clicks += 1
    assert v.job.busy and v.recompute_button.disabled and not v.cancel_button.disabled
    v.cancel_button.clicks += 1
    GatedCurve.gate.set()
    v.job._thread.join(10)
    assert GatedCurve.made == 1 and not v.job.alive
    assert v.status.object.startswith("cancelled, W = 6 R") and not v.recompute_button.disabled
    assert v.job.slots.running == 0


def test_stopping_the_session_stops_the_scan_and_delivers_nothing_more(static):
    updates = []
    job = ScanJob(updates.append, slots=RunSlots(1), threaded=True)
    GatedCurve.gate.clear()
    assert job.start(Scene(**SMALL), "relaxation", xs=[4.0, 6.0, 9.0], evaluator=GatedCurve)
    assert not job.start(Scene(**SMALL), "relaxation", xs=[4.0], evaluator=GatedCurve)
    deadline = time.monotonic() + 10
    while not updates and time.monotonic() < deadline:
        time.sleep(0.01)
    assert updates[-1].state == ScanState.COMPUTING
    threading.Timer(0.2, GatedCurve.gate.set).start()
    n = len(updates)
    job.stop()
    assert not job.alive and len(updates) == n and job.slots.running == 0
    assert not job.start(Scene(**SMALL), "relaxation", evaluator=FakeCurve)


class Counter:
    """Counts the calls of a method (monkeypatched on its class) and sets ``stop_at`` on the
    ``at``-th one. After the stop, a call beyond ``limit`` raises: the computation ignored the
    stop, and it ends here rather than run on for minutes in the test's background."""

    def __init__(self, monkeypatch, cls, name: str, at: int, limit: int = 30):
        self.calls, self.at, self.limit = 0, at, limit
        self.stop_at: int | None = None
        self.stopped = threading.Event()
        real = getattr(cls, name)

        def counted(obj, *args, **kw):
            self.calls += 1
            if self.calls == self.at:
                self.stopped.set()  # the test thread stops the job now
            if self.stop_at is not None and self.calls - self.stop_at > self.limit:
                raise RuntimeError(f"{self.limit} calls of {name} after the stop")
            return real(obj, *args, **kw)

        monkeypatch.setattr(cls, name, counted)

    @property
    def after_stop(self) -> int:
        assert self.stop_at is not None
        return self.calls - self.stop_at


@pytest.mark.parametrize("method", ["relaxation", "newton"])
def test_a_lost_connection_stops_the_scan_inside_its_held_run(method, monkeypatch):
    """The session's stop (a lost connection; the Cancel button the same) reaches into the held
    run in progress: a held relaxation (tolerances it never meets, so that the run would go on
    to its t_max, hundreds of steps) ends at the next time step, a held Newton solve at its next
    iteration, and the thread ends and frees its slot at once. They used to go on to the end of
    the run (minutes at N = 64) holding the slot, and only then see the stop."""
    from pairflow.solver.simulation import Simulation
    from pairflow.solver.steady import SteadyProblem

    updates: list = []
    slots = RunSlots(1)
    job = ScanJob(updates.append, slots=slots, threaded=True)
    if method == "relaxation":
        count = Counter(monkeypatch, Simulation, "step", at=5)
        kw = dict(xs=[6.0], atol=1e-14, t_max=1e4)
        scene = Scene(**SMALL)
    else:
        # the preconditioner is built once per Newton iteration: the first held solve's first
        # (after the seed run's relaxation)
        count = Counter(monkeypatch, SteadyProblem, "preconditioner", at=1, limit=10)
        kw = dict(dx_max=8.0)
        scene = Scene(kind="drop", W=11.0, Ca=0.3, N=32, tol=1e-4, dx0=6.0)
    assert job.start(scene, method, **kw)
    assert count.stopped.wait(120), "the scan never reached its held run"
    count.stop_at = count.calls
    job.stop(timeout=10)
    assert not job.alive and slots.running == 0
    assert count.after_stop <= 1  # the step, or the iteration, under way when it was asked
    assert updates == [] or updates[-1].state != ScanState.ERROR


def test_page_stop_stops_the_phase_job_too(static):
    page = small_page()
    page.stop()
    assert not page.phase.job.start(page.worker.scene, "relaxation", evaluator=FakeCurve)


def test_a_busy_host_queues_the_threaded_scan_until_a_slot_frees():
    slots = RunSlots(1)
    slots.acquire("someone")
    updates = []
    job = ScanJob(updates.append, slots=slots, threaded=True)
    assert job.start(Scene(**SMALL), "relaxation", xs=[4.0, 6.0, 9.0], evaluator=FakeCurve)
    deadline = time.monotonic() + 10
    while not updates and time.monotonic() < deadline:
        time.sleep(0.01)
    assert updates[0].state == ScanState.QUEUED
    slots.release("someone")
    job._thread.join(10)
    assert updates[-1].state == ScanState.DONE and len(updates[-1].scan.zeros) == 2


# --- end to end --------------------------------------------------------------------------------

PHASE_JS = """
() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || docs.length === 0) return null;
  const col = (src, n) => (src.data instanceof Map ? src.data.get(n) : src.data[n]);
  const out = {points: null, current: null, width: 0};
  for (const m of docs[0].all_models) {
    if (m.name === "phase_points") out.points = col(m, "W").length;
    if (m.name === "phase_current") out.current = [...col(m, "W")];
    if (m.name === "phase_scan_zeros") out.zeros = col(m, "W").length;
    if (m.name === "phase_scan_samples") out.samples = col(m, "delta_x").length;
    const k = m.constructor.__name__;
    if ((k === "Figure" || k === "Plot") && m.title && m.title.text &&
        m.title.text.startsWith("Stationary interdistances")) {
      const view = window.Bokeh.index.find_one(m);
      if (view != null) out.width = view.canvas_view.el.getBoundingClientRect().width;
    }
  }
  return out;
}
"""

POINT_XY_JS = """
([W, dx]) => {
  for (const m of window.Bokeh.documents[0].all_models) {
    const k = m.constructor.__name__;
    if ((k === "Figure" || k === "Plot") && m.title && m.title.text &&
        m.title.text.startsWith("Stationary interdistances")) {
      const view = window.Bokeh.index.find_one(m);
      view.canvas_view.el.scrollIntoView({block: "center"});  // mouse clicks need the viewport
      const r = view.canvas_view.el.getBoundingClientRect();
      return [r.left + view.frame.x_scale.compute(W), r.top + view.frame.y_scale.compute(dx)];
    }
  }
  return null;
}
"""


def wait_phase(page, cond: str, timeout=30_000):
    page.wait_for_function(f"(js) => {{ const s = eval(js)(); return s !== null && ({cond}); }}",
                           arg=PHASE_JS, timeout=timeout)


@pytest.fixture
def phase_url(tmp_path, monkeypatch, serve_app):
    """The explorer served in this process with the synthetic diagram where the served page
    looks (``PAIRFLOW_STATIC_DIR``); workers left running are stopped after.

    conftest's ``serve_app`` keeps Bokeh's default session lifetimes. ``explorer_url`` (of
    test_explorer) frees unused sessions after 5 s: on a loaded machine a page whose websocket
    connects later than that gets its session rebuilt from scratch outside the page render, with
    stylesheet links to the CDN (console errors offline), which is not what this test is about."""
    write(tmp_path, synthetic())
    monkeypatch.setenv(diagrams.STATIC_ENV, str(tmp_path))
    warm_up()
    existing = set(live_workers())
    yield serve_app(create_app)
    for w in set(live_workers()) - existing:  # stopping a server destroys no session
        w.stop()


@pytest.mark.e2e
def test_phase_diagram_renders_follows_the_run_and_a_click_loads_a_point(phase_url, page,
                                                                          monkeypatch):
    failed = []
    page.on("requestfailed", lambda r: failed.append(r.url))
    # the session's "Recompute this W" relaxes held pairs, which FakeCurve replaces below
    monkeypatch.setattr(phase, "RECOMPUTE_METHOD", "relaxation")
    page.goto(f"{phase_url}?streamlines=none")  # no streamlines: not checked, and they cost CPU
    wait_state(page, "s.series > 3")  # the default scene runs (W = 15.25)
    page.get_by_text("Phase diagram", exact=True).first.click()
    wait_phase(page, "s.points === 9 && s.width > 100 && s.current.length === 1")
    assert page.evaluate(PHASE_JS)["current"] == [15.25]
    page.get_by_text("computed in 30.0 min").first.wait_for(timeout=10_000)
    # a real click on the canvas at the point (12, 20): the TapTool selects it, the server
    # loads its scene and the W box shows 12. Paused first: the moving point must not rescale
    # the axes between reading the point's pixel and clicking it
    pause(page)
    series_after_pause(page)
    x, y = page.evaluate(POINT_XY_JS, [12.0, 20.0])
    page.mouse.click(x, y)
    box = page.locator("text=Channel width W").locator("xpath=..").locator("input").first
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and box.input_value() != "12":
        time.sleep(0.1)
    assert box.input_value() == "12"
    page.get_by_text("W = 12 R, Ca = 10, ΔX_init = 20 R").first.wait_for(timeout=15_000)
    wait_phase(page, "s.current[0] === 12")
    # "Recompute this W" in the server's scan thread, held pairs replaced by FakeCurve: the
    # progress and the result come back through the document's next-tick callbacks
    monkeypatch.setattr(branches, "HeldCurve", FakeCurve)
    page.locator("button", has_text="Recompute this W").first.click()
    page.get_by_text("done, W = 12 R: 2 stationary point(s)").first.wait_for(timeout=30_000)
    wait_phase(page, "s.zeros === 2 && s.samples > 10")
    assert page.errors == [], failed


@pytest.fixture
def shipped_url(monkeypatch, serve_app):
    """The explorer served in this process with the installed package's own diagrams and
    states (``PAIRFLOW_STATIC_DIR`` unset); workers left running are stopped after."""
    monkeypatch.delenv(diagrams.STATIC_ENV, raising=False)
    warm_up()
    existing = set(live_workers())
    yield serve_app(create_app)
    for w in set(live_workers()) - existing:
        w.stop()


@pytest.mark.e2e
def test_recompute_in_the_browser_continues_from_the_shipped_diagram(shipped_url, page):
    """The served default scene (W = 15.25, Ca = 10, N = 64) with the installed diagrams:
    "Recompute this W" continues from the shipped Ca = 10 states (their file found in the
    installed data package, in the server's scan thread) and shows the width's three
    stationary pairs, the short stable, the unstable and the long stable one, on the
    diagram."""
    page.goto(f"{shipped_url}?streamlines=none")  # no streamlines: not checked, and they cost CPU
    wait_state(page, "s.series > 3")
    pause(page)  # the scan takes the tab's run slot
    page.get_by_text("Phase diagram", exact=True).first.click()
    wait_phase(page, "s.points > 40")
    page.locator("button", has_text="Recompute this W").first.click()
    page.get_by_text("3 stationary point(s) by continuation from the diagram's neighbouring "
                     "points").first.wait_for(timeout=90_000)
    wait_phase(page, "s.zeros === 3")
    assert page.errors == []


def test_each_point_carries_its_pair_rate_and_leading_shape_mode(static):
    """The hover's stability numbers: a held diagram's zero slopes (at W = 4, where a stable and
    an unstable zero share ΔX = 6.0 in this made-up scan, each gets its own), a Newton diagram's
    eigenvalues, and a plain "not in this diagram" for a point with neither."""
    from pairflow.solver.branches import Sample, WidthScan, Zero

    d = synthetic()
    d.scans = [WidthScan("vesicle", 10.0, 4.0, [Sample(3.0, 0.1, 0.0, 5.0, True)],
                         [Zero(3.5, 0.01, True, -0.02), Zero(6.0, 0.1, False, 0.01),
                          Zero(6.0, 0.1, True, -0.5)], 1.0)]
    # Newton entries: at W = 6 a stable one listed after an unstable one of the same ΔX
    d.eigenvalues = [{"W": 6.0, "delta_x": 3.6, "pair_rate": 0.07, "stable": False,
                      "shape": [[2.0, 0.0]]},
                     {"W": 6.0, "delta_x": 3.6, "pair_rate": -0.05, "stable": True,
                      "shape": [[-1.2, 4.5], [-0.3, 0.0], [-1.2, -4.5]]}]
    write(static, d)
    page = new_page()
    data = page.phase.points.data
    keys = list(zip(data["W"], data["delta_x"], strict=True))
    rate = dict(zip(keys, data["rate"], strict=True))
    text = dict(zip(keys, data["rate_text"], strict=True))
    shape = dict(zip(keys, data["shape_text"], strict=True))
    assert rate[(4.0, 3.5)] == -0.02 and "relaxes in ~50 τc" in text[(4.0, 3.5)]
    assert rate[(4.0, 6.0)] == 0.01 and "departs" in text[(4.0, 6.0)]  # the unstable one's
    assert rate[(6.0, 3.6)] == -0.05 and shape[(6.0, 3.6)] == "-0.3 /τc (decays)"
    assert shape[(4.0, 3.5)] == "not computed for this diagram"
    assert math.isnan(rate[(8.0, 3.8)]) and text[(8.0, 3.8)] == "not in this diagram"
    assert "contradicts" not in " ".join(data["rate_text"])
    hover = [t for t in page.phase.figure.tools if type(t).__name__ == "HoverTool"
             and t.renderers[0].data_source is page.phase.points]
    assert ("pair rate dΔU/dΔX", "@rate_text") in hover[0].tooltips


def test_the_published_diagrams_rates_agree_in_sign_with_their_stability():
    """Every point of the vesicle Ca = 10 and drop Ca = 0.3 diagrams in static/ has a measured
    pair rate, negative exactly where it is stable. (Ca = 100 has two unstable points whose
    stored slopes came from two unsettled samples on one side of the zero; the tooltip says
    so: see ``branches._zero_with_settling``.)"""
    files, bad = available(ROOT / "static")
    assert not bad
    for f in files:
        data = diagrams.branch_points(f.diagram)
        rate, stable = np.asarray(data["rate"]), np.asarray(data["stable"])
        wrong = [(w, x) for w, x, r, s in zip(data["W"], data["delta_x"], rate, stable,
                                               strict=True) if (r < 0) != s]
        assert np.isfinite(rate).all(), f.path.name
        if f.diagram.Ca != 100.0:
            assert wrong == [], (f.path.name, wrong)
