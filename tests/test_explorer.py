"""The explorer (app.explorer): model, worker, mailbox, flow field, streamlines and exports
without a browser, then end to end in Debian's chromium (served in this process, so the worker
registry is visible)."""
from __future__ import annotations

import html
import io
import math
import threading
import time

import numpy as np
import pytest
from conftest import assert_subprocess_serves
from explorer_browser import STATE_JS, click, pause, series_after_pause, serve_explorer, wait_state
from explorer_pages import SMALL, new_page, small_page

from pairflow.app.explorer import streamlines
from pairflow.app.explorer.frames import build_frame
from pairflow.app.explorer.mailbox import Mailbox
from pairflow.app.explorer.model import (
    ACCURACY,
    AS_LOADED,
    CUSTOM,
    DEFAULT_PRESET,
    ExplorerModel,
    presets,
)
from pairflow.app.explorer.run import DECIMATE_LOG10, RunState, SeriesBuffer
from pairflow.app.explorer.slots import RunSlots, TabSlot
from pairflow.app.explorer.status import RunStatus, ScanState
from pairflow.app.explorer.worker import Worker, live_workers, warm_up
from pairflow.solver.paper import paper_reference
from pairflow.solver.scene import Scene


def series_len(page) -> int:
    return len(page.plots.series.data["t"])


def contour_lines(page) -> int:
    return len(page.plots.contour.line_renderer.data_source.data["xs"])


# --- the model ---------------------------------------------------------------------------------


def test_default_scene_is_the_papers_pairing_scene_at_draft_accuracy():
    model = ExplorerModel()
    scene = model.scene()
    assert model.preset == DEFAULT_PRESET
    assert (scene.kind, scene.W, scene.Ca, scene.dx0, scene.n_particles) == (
        "vesicle", 15.25, 10.0, 10.0, 2)
    assert (scene.N, scene.tol) == (ACCURACY["draft"]["N"], ACCURACY["draft"]["tol"])
    ref = paper_reference(scene)
    assert ref.delta_x == pytest.approx(10.0 - 7.2) and ref.t == 120.0


def test_every_preset_loads_and_editing_marks_it_custom():
    model = ExplorerModel()
    for name, scene in presets().items():
        model.preset = name
        got = model.scene()
        assert (got.kind, got.W, got.Ca, got.dx0, got.shape) == (
            scene.kind, scene.W, scene.Ca, scene.dx0, scene.shape), name
    model.preset = "W=20"
    model.Ca = 5.0
    assert model.preset == CUSTOM and model.scene().W == 20.0


def test_paper_references_follow_physics_md():
    assert paper_reference(presets()["accuracy W=2"]).delta_x == 5.83
    assert paper_reference(presets()["W=13 long branch"]).delta_x == 23.0
    assert paper_reference(presets()["W=13 short branch"]).delta_x == 3.4
    assert paper_reference(presets()["drops Ca=0.3"]) is None


# --- the page without a browser: the worker runs synchronously ---------------------------------


def test_run_grows_the_sources_and_pause_stops_them():
    page = small_page()
    assert series_len(page) == 0
    page.run_button.clicks += 1
    page.worker.process(max_steps=8)
    n = series_len(page)
    assert n > 0
    assert len(page.plots.particles.data["xs"]) == 2
    assert contour_lines(page) > 10
    assert page.plots.now.data["t"][0] > 0
    assert "running" in page.status.object
    page.pause_button.clicks += 1
    page.worker.process(max_steps=8)
    assert series_len(page) == n
    assert "paused" in page.status.object
    t = page.worker.sim.state.t
    page.step_button.clicks += 1
    assert page.worker.sim.state.t > t


def test_reset_clears_the_sources_and_starts_from_t0():
    page = small_page()
    page.run()
    page.worker.process(max_steps=5)
    assert series_len(page) > 0
    page.reset_button.clicks += 1
    assert series_len(page) == 0
    assert page.worker.sim.state.t == 0.0
    assert not page.worker.running


def test_invalid_W_is_refused_with_its_message_and_the_run_goes_on():
    page = small_page()
    page.run()
    page.worker.process(max_steps=3)
    page.model.W = 1.0  # must not raise
    assert page.alert.visible
    assert "W=1.0 is too narrow" in page.alert.object
    assert page.worker.scene.W == 6.0
    n = series_len(page)
    page.worker.process(max_steps=3)
    assert series_len(page) > n
    page.model.W = 7.0
    assert not page.alert.visible and page.worker.scene.W == 7.0


def test_a_parameter_change_restarts_with_the_new_scene():
    page = small_page()
    page.run()
    page.worker.process(max_steps=3)
    page.model.Ca = 5.0
    assert page.worker.scene.Ca == 5.0 and page.worker.sim.state.t == 0.0
    assert series_len(page) == 0
    page.worker.process(max_steps=3)  # still running
    assert series_len(page) > 0


def test_a_stopped_simulation_shows_its_reason_and_keeps_its_history():
    page = new_page()
    page.load_scene_json(Scene(**{**SMALL, "tol": 1e-4}, dt=1.0).to_json())  # far too large
    page.run()
    page.worker.process(max_steps=5)
    assert page.worker.sim.stopped is not None
    assert "stopped" in page.status.object and "area error" in page.status.object
    assert "Recover with" in page.status.object
    assert len(page.worker.sim.history) >= 1
    page.run()  # Run on a stopped run: nothing happens, nothing raises
    page.worker.process(max_steps=2)
    assert "stopped" in page.status.object


def test_an_exception_in_the_worker_is_shown_and_reset_recovers(monkeypatch):
    page = small_page()

    def broken(max_dt=None):
        raise RuntimeError("kernel exploded")

    monkeypatch.setattr(page.worker.sim, "step", broken)
    page.run()
    page.worker.process(max_steps=2)
    assert "error" in page.status.object and "kernel exploded" in page.status.object
    page.reset()
    page.run()
    page.worker.process(max_steps=2)
    assert series_len(page) > 0 and "running" in page.status.object


def test_units_rescale_the_history():
    page = small_page()
    page.run()
    page.worker.process(max_steps=4)
    dx = np.array(page.plots.series.data["delta_x"])
    t = np.array(page.plots.series.data["t"])
    page.model.units = page.model.param.units.objects[1]
    assert np.allclose(page.plots.series.data["delta_x"], 3.0 * dx)
    assert np.allclose(page.plots.series.data["t"], 0.25 * t)
    assert "µm" in page.plots.channel.xaxis[0].axis_label


def test_field_modes_and_hidden_channel_skip_work():
    page = small_page()
    page.model.field = "none"
    page.run()
    page.worker.process(max_steps=2)
    assert page.worker.last_field is None
    page.channel_card.collapsed = True
    page.model.field = "co-moving (u − U_pair)"
    page.worker.process(max_steps=2)
    assert page.worker.last_field is None
    page.channel_card.collapsed = False
    page.worker.process(max_steps=2)
    assert page.worker.last_field.mode == "co-moving"
    page.pause_button.clicks += 1  # paused: the fine grid
    assert page.worker.last_field.flow.psi.shape == streamlines.FINE[::-1]


def test_exports_and_upload_reproduce_the_run():
    page = small_page()
    page.run()
    page.worker.process(max_steps=4)
    page.pause_button.clicks += 1
    csv = page._csv().getvalue().splitlines()
    assert csv[0].startswith("t,delta_x,delta_u")
    assert len(csv) == 1 + len(page.worker.sim.history)
    npz = np.load(io.BytesIO(page._npz().getvalue()))
    assert {"contour_0", "contour_1_lab", "psi", "field_x1"} <= set(npz.files)
    text = page._json().getvalue()
    scene = Scene.from_json(text)
    assert scene.to_dict() == page.worker.scene.to_dict()

    other = new_page()
    odd = Scene(W=13.0, dx0=6.0, N=40, tol=2e-3, Ca=7.0)
    upload(other, odd.to_json())
    assert other.model.accuracy == AS_LOADED
    assert other.worker.scene.to_dict() == odd.to_dict()
    assert not other.alert.visible
    upload(other, '{"W": 3, "nonsense": 1}')
    assert other.alert.visible and "unknown scene key 'nonsense'" in other.alert.object


def upload(page, text: str = "", refused: str = "") -> None:
    """What the page's SceneUpload sends when a file is chosen in the browser."""
    page.upload.param.update(text=text, refused=refused, filename="scene.json",
                             count=page.upload.count + 1)


@pytest.mark.parametrize(("text", "refused", "expected"), [
    ('{"N": ' + "9" * 5000 + "}", "", "holds a number that cannot be read"),
    ("[" * 100_000 + "]" * 100_000, "", "nested too deeply"),
    ("", "scene.json is empty", "scene.json is empty"),
    ("", "big.json has 16.8 MB; a scene file may have at most 2 MB", "at most 2 MB"),
    ("[1, 2]", "", "must be a JSON object"),
    ('{"N": 4096, "n_particles": 32}', "", "131072 boundary nodes is beyond this server's limit"),
    ('{"[x](http://evil.example/)": 1}', "", "unknown scene key '[x](http://evil.example/)'"),
], ids=["5000 digits", "deep", "empty", "too large", "not an object", "too many nodes",
        "markdown key"])
def test_a_bad_upload_gets_a_message_and_the_scene_stays(text, refused, expected):
    page = small_page()
    before = page.worker.scene.to_dict()
    upload(page, text, refused)
    assert page.alert.visible and "Not applied" in page.alert.object
    assert html.escape(expected, quote=False) in page.alert.object
    assert "<a " not in page.alert.object and "href" not in page.alert.object
    assert page.worker.scene.to_dict() == before


def test_the_node_limit_gives_the_memory_estimate_and_headless_keeps_the_range():
    page = small_page()
    upload(page, Scene(W=20.0, N=512, dx0=6.0).to_json())  # 1024 nodes: at the limit
    assert not page.alert.visible and page.worker.scene.N == 512
    upload(page, Scene(W=20.0, N=1024, dx0=6.0).to_json())
    assert "2048 boundary nodes" in page.alert.object and "0.8 GB" in page.alert.object
    assert "--max-nodes" in page.alert.object and page.worker.scene.N == 512
    # the widgets are held to it too: publication accuracy (N = 128) for 32 particles
    page.model.param.update(n_particles=32, accuracy="publication", W=40.0)
    assert "4096 boundary nodes" in page.alert.object
    Scene(N=1024, W=20.0, dx0=6.0)  # the solver itself (pairflow run) still accepts it


@pytest.mark.parametrize(("name", "value", "expected"), [
    ("W", -1.0, "W=-1.0 must lie in (0, 10000]"), ("W", 1e308, "W=1e+308 must lie in"),
    ("Ca", 0.0, "Ca=0.0 must be > 0"), ("nu", 1.5, "nu=1.5 must lie in (0, 1]"),
    ("n_particles", 0, "n_particles=0 must lie in [1, 32]"),
    ("n_particles", 33, "n_particles=33 must lie in [1, 32]"),
    ("t_end", 0.0, "t_end=0.0 must be > 0"),
])
def test_widget_values_beyond_the_fields_bounds_get_the_message(name, value, expected):
    """Set as a widget sets them: the value reaches the model (no traceback in param) and the
    page says why it is not applied."""
    page = small_page()
    before = page.worker.scene.to_dict()
    page.w[name].value = value
    assert page.alert.visible and html.escape(expected, quote=False) in page.alert.object
    assert page.worker.scene.to_dict() == before


def test_log_time_swaps_the_figure():
    page = small_page()
    page.model.log_time = True
    assert page.dx_pane.object is page.plots.dx_log
    page.model.log_time = False
    assert page.dx_pane.object is page.plots.dx_linear


# --- the worker's pieces -----------------------------------------------------------------------


def test_decimation_keeps_a_thousand_points_a_decade():
    series = SeriesBuffer()
    for t in np.geomspace(1e-3, 1e3, 100_000):
        series.record((t, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0))
    t = series.drain()["t"]
    assert 5000 <= len(t) <= 6001
    assert np.all(np.diff(np.log10(t)) >= DECIMATE_LOG10 - 1e-12)
    assert len(series.drain()["t"]) == 0  # drained: the next frame starts empty


def test_a_run_holding_still_sends_its_newest_point_once():
    series = SeriesBuffer()
    for t in (1.0, 2.0, 2.001, 2.002):  # the last two within DECIMATE_LOG10 of 2.0
        series.record((t, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0))
    assert list(series.drain()["t"]) == [1.0, 2.0]  # running: decimated
    assert list(series.drain(last=True)["t"]) == [2.002]  # paused: where the shapes are
    assert len(series.drain(last=True)["t"]) == 0  # once
    series.record((2.003, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0))
    assert len(series.drain()["t"]) == 0  # decimated against the point sent at the pause


def test_mailbox_delivers_only_the_latest_and_asks_for_one_take_at_a_time():
    box: Mailbox[int] = Mailbox()
    assert box.take() is None and not box.full
    assert box.put(1) is True  # empty: the caller schedules a take
    assert box.put(2) is False and box.put(3) is False  # a take is due already
    assert box.full
    assert box.take() == 3 and box.take() is None
    assert box.put(4) is True  # taken: the next put schedules again
    box.close()
    assert box.closed and box.take() is None  # what waited is dropped
    assert box.put(5) is False and box.take() is None


def test_mailbox_between_threads_never_loses_the_last_item():
    # a producer puts 0..n-1 while a consumer takes whenever a put asked for it: the values seen
    # increase, and the last one put is the last one seen
    box: Mailbox[int] = Mailbox()
    due = threading.Semaphore(0)
    seen = []
    n = 20_000

    def consume():
        while True:
            due.acquire()
            item = box.take()
            if item is None:
                continue
            seen.append(item)
            if item == n - 1:
                return

    consumer = threading.Thread(target=consume)
    consumer.start()
    for i in range(n):
        if box.put(i):
            due.release()
    consumer.join(30)
    assert not consumer.is_alive()
    assert seen[-1] == n - 1 and np.all(np.diff(seen) > 0)


def test_statuses_are_strings_and_only_queued_and_computing_scans_are_busy():
    assert RunStatus.RUNNING == "running" and f"{RunStatus.QUEUED}" == "queued"
    assert {s for s in ScanState if s.busy} == {ScanState.QUEUED, ScanState.COMPUTING}


def test_a_paused_frame_with_new_points_defers_the_fine_field_to_the_next_frame():
    run = RunState(Scene(**SMALL))
    for _ in range(3):
        assert run.step_once()
    run.set_status(RunStatus.PAUSED)
    first = build_frame(run, 1, "induced", defer_fine=True)
    assert len(first.points["t"]) > 0 and first.field is None and run.wants_frame("induced")
    second = build_frame(run, 2, "induced", defer_fine=True)
    assert len(second.points["t"]) == 0
    assert second.field.flow.psi.shape == streamlines.FINE[::-1]
    assert not run.wants_frame("induced")  # paused: one fine field, then nothing more to send
    # without deferring (synchronous callers) the points and the fine field come together
    run.step_once()
    run.field_dirty = True
    third = build_frame(run, 3, "induced")
    assert len(third.points["t"]) > 0 and third.field is not None


def test_run_slots_queue_in_order_and_free_on_pause():
    slots = RunSlots(1)
    frames = {1: [], 2: []}
    a = Worker(Scene(**SMALL), frames[1].append, slots=slots, field_mode=None)
    b = Worker(Scene(**SMALL), frames[2].append, slots=slots, field_mode=None)
    a.run()
    b.run()
    a.process(max_steps=1)
    b.process(max_steps=1)
    assert frames[1][-1].status == RunStatus.RUNNING
    assert frames[2][-1].status == RunStatus.QUEUED
    assert "number 1 in line" in frames[2][-1].message
    a.pause()
    b.process(max_steps=1)
    assert frames[2][-1].status == RunStatus.RUNNING and slots.running == 1


def test_a_tabs_runs_take_turns_on_one_host_slot():
    """Three runs of one tab hold one host slot between them and advance in turns, a slice each;
    another tab's run takes the host's other slot; the tab's slot is free once all three pause.
    The twin: the same three runs on the host's slots directly fill both slots and leave the
    other tab queued."""
    def rounds(workers, n):
        for _ in range(n):
            for w in workers:
                w.process(max_steps=2)

    host = RunSlots(2)
    tab = TabSlot(host)
    runs = [Worker(Scene(**SMALL), lambda f: None, slots=tab, field_mode=None) for _ in range(3)]
    other = Worker(Scene(**SMALL), lambda f: None, slots=host, field_mode=None)
    for w in runs:
        w.run()
    rounds(runs, 3)
    assert host.running == 1
    assert [w.state.n_steps for w in runs] == [6, 6, 6]
    assert all(w.state.status == RunStatus.RUNNING for w in runs)  # in turns, not queued
    other.run()
    other.process(max_steps=2)
    assert other.state.status == RunStatus.RUNNING and host.running == 2
    for w in runs:
        w.pause()
    assert host.running == 1 and tab.queue_message(runs[0]).startswith("waiting")

    twin_host = RunSlots(2)
    twins = [Worker(Scene(**SMALL), lambda f: None, slots=twin_host, field_mode=None)
             for _ in range(3)]
    for w in twins:
        w.run()
    rounds(twins, 3)
    assert twin_host.running == 2 and twins[2].state.status == RunStatus.QUEUED


def test_step_waits_for_a_slot_like_run():
    """Step is a computation: with the only slot taken by another run it queues, steps nothing,
    and takes its step once the slot is free (it then gives the slot back)."""
    slots = RunSlots(1)
    frames: list = []
    a = Worker(Scene(**SMALL), lambda f: None, slots=slots, field_mode=None)
    b = Worker(Scene(**SMALL), frames.append, slots=slots, field_mode=None)
    a.run()
    a.process(max_steps=1)
    b.step(1)
    assert frames[-1].status == RunStatus.QUEUED and "Step waits" in frames[-1].message
    assert b.sim.state.t == 0.0 and b.state.n_steps == 0
    a.pause()
    b.process()
    assert b.state.n_steps == 1 and b.sim.state.t > 0.0
    assert frames[-1].status == RunStatus.PAUSED and slots.running == 0


def test_threaded_worker_runs_without_blocking_and_stops():
    frames = []
    w = Worker(Scene(**SMALL), frames.append, schedule=lambda fn: fn(), field_mode=None,
               slots=RunSlots(1)).start()
    assert w in live_workers()
    w.run()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not (frames and frames[-1].t > 0.05):
        time.sleep(0.05)
    w.stop()
    assert frames[-1].t > 0.05
    assert not w.alive and w not in live_workers()


# --- streamlines -----------------------------------------------------------------------------


def test_levels():
    psi = np.linspace(-3.0, 2.0, 50)[:, None] * np.ones((1, 4))
    lv = streamlines.stream_levels(psi, n=5)
    assert len(lv) == 10 and np.all(np.diff(lv) > 0) and not np.any(lv == 0)
    band = np.abs(np.linspace(-3.0, 2.0, 50)) < 0.5
    lv = streamlines.banded_levels(psi, band, n_band=10, n_outer=6)
    inner = lv[(lv > -0.5) & (lv < 0.5)]
    assert len(inner) >= 10 and np.all(np.diff(lv) > 0)
    assert lv.min() > psi.min() and lv.max() < psi.max()


def test_warm_up_runs():
    assert warm_up() > 0.0  # seconds taken: it ran a step and a field, and raised nothing


def test_panel_serve_of_the_script_answers(free_port):
    """``panel serve app/explorer/serve.py`` (not installed: the script finds the package)."""
    import os
    import sys
    from pathlib import Path

    panel = Path(sys.executable).with_name("panel")
    assert_subprocess_serves(
        [str(panel), "serve", "app/explorer/serve.py", "--port", str(free_port), "--address",
         "127.0.0.1", f"--allow-websocket-origin=127.0.0.1:{free_port}", "--liveness"],
        free_port, path="/serve", cwd=Path(__file__).resolve().parents[1],
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})


# --- end to end --------------------------------------------------------------------------------

@pytest.fixture
def explorer_url():
    """The explorer served in this process as ``pairflow serve`` serves it, with sessions freed
    5 s after their tab closes; two run slots (both sessions of a test run at once)."""
    with serve_explorer(max_running=2, session_lifetime_ms=5000) as (base, _):
        yield f"{base}/"


@pytest.mark.e2e
def test_explorer_runs_pauses_resets_and_refuses_invalid_input(explorer_url, page):
    failed = []
    page.on("requestfailed", lambda r: failed.append(r.url))
    before = set(live_workers())
    # the default scene, running on past its t_end = 120 τc: a run reaches that in 6 s on an
    # idle machine, and on CI it had paused itself before the second wait below (stop 36)
    page.goto(f"{explorer_url}?t_end=1e6")
    s0 = wait_state(page, "s.series > 3 && s.lines > 0 && s.particles === 2")  # autorun
    s1 = wait_state(page, f"s.series > {s0['series']}")
    assert s1["lines"] > 0
    pause(page)
    a = series_after_pause(page)
    time.sleep(1.0)
    assert page.evaluate(STATE_JS)["series"] == a
    # the tab echoed the frames it applied (pacing.py): every one, once it is paused
    (worker,) = set(live_workers()) - before
    deadline = time.monotonic() + 15  # the paused run's fine field may still be on its way
    while (counts := worker._pacing.pacer.counts)[1] < counts[0]:
        assert time.monotonic() < deadline, f"frames sent, applied by the tab: {counts}"
        time.sleep(0.1)
    assert counts[1] == counts[0] > 3, counts
    click(page, "Reset")
    wait_state(page, "s.series === 0")
    # W and Ca typed in, Run: the new scene runs
    for label, value in (("Channel width W", "8"), ("Capillary number Ca", "12")):
        box = page.locator(f"text={label}").locator("xpath=..").locator("input")
        box.first.fill(value)
        box.first.press("Enter")
    # Panel renders panes in shadow roots: Playwright's text locators pierce them
    page.get_by_text("W = 8 R, Ca = 12").first.wait_for(timeout=15_000)
    click(page, "Run")
    wait_state(page, "s.series > 3 && s.lines > 0")
    # an invalid W: the reason shows, the page keeps working
    box = page.locator("text=Channel width W").locator("xpath=..").locator("input").first
    box.fill("1")
    box.press("Enter")
    page.get_by_text("W=1.0 is too narrow").first.wait_for(timeout=15_000)
    assert page.errors == [], failed


@pytest.mark.e2e
def test_two_sessions_run_independently_and_closing_one_frees_its_worker(explorer_url, browser):
    before = len(live_workers())
    pages = []
    for _ in range(2):
        ctx = browser.new_context(viewport={"width": 1400, "height": 900})
        pages.append((ctx, ctx.new_page()))
    # the default scene pauses itself at t = 120 τc, which a run reaches in 15-40 s: on CI the
    # running page had got there, and its series stopped growing, before the check below; no
    # streamlines, which this test does not look at (they took a fifth of its time); at 2 τc/s,
    # a frame at a time as at full speed, without two runs taking both cores from the others
    for _, p in pages:
        p.goto(f"{explorer_url}?t_end=1e6&streamlines=none&speed=2")
    for _, p in pages:
        wait_state(p, "s.series > 3", timeout=60_000)
    assert len(live_workers()) == before + 2
    # pausing one leaves the other running
    pause(pages[0][1])
    n0 = series_after_pause(pages[0][1])
    n1 = pages[1][1].evaluate(STATE_JS)["series"]
    # the running page's next frame may wait behind the event loop on a loaded machine: wait for
    # it (a fixed 1.5 s failed once in CI), then check the paused page got nothing meanwhile
    wait_state(pages[1][1], f"s.series > {n1}", timeout=30_000)
    assert pages[0][1].evaluate(STATE_JS)["series"] == n0
    pages[1][0].close()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(live_workers()) > before + 1:
        time.sleep(0.2)
    assert len(live_workers()) == before + 1
    pages[0][0].close()


def test_collapsed_cards_build_their_figures_when_first_opened():
    """The phase diagram's and the diagnostics' figures (and the log-time ΔX(t)) are no part of a
    new page; opened, they show the whole run so far (their sources followed every frame)."""
    page = small_page()
    page.run()
    page.worker.process(max_steps=3)
    assert "figure" not in page.phase.__dict__ and not page.plots._built("_diagnostics")
    assert not page.plots._built("dx_log")
    page.phase_card.collapsed = False
    assert page.phase_card.objects == [page.phase.layout] and "figure" in page.phase.__dict__
    page.diagnostics_card.collapsed = False
    errors = page.plots.errors
    assert page.plots._built("_diagnostics") and errors.xaxis[0].axis_label == "t (τc)"
    assert all(r.data_source is page.plots.series for r in errors.renderers)
    assert len(page.plots.series.data["t"]) == series_len(page) > 0
    page.diagnostics_card.collapsed = True
    page.diagnostics_card.collapsed = False  # built once
    assert page.plots.errors is errors


def test_ended_sessions_trim_the_heap_once_per_burst(monkeypatch):
    from pairflow.app.explorer import hosting

    trims: list[float] = []

    def fake_trim():
        trims.append(time.monotonic())
        hosting._trim_due = None

    monkeypatch.setattr(hosting, "TRIM_INTERVAL", 0.05)
    monkeypatch.setattr(hosting, "_trim_now", fake_trim)
    with hosting._trim_lock:  # a trim that earlier tests' sessions scheduled
        if hosting._trim_due is not None:
            hosting._trim_due.cancel()
        hosting._trim_due = None
    for _ in range(5):  # five tabs closing together
        hosting.release_memory()
    time.sleep(0.4)
    assert len(trims) == 1
    hosting.release_memory()
    time.sleep(0.4)
    assert len(trims) == 2
    monkeypatch.undo()
    hosting._trim_now()  # the real one: gc and glibc's malloc_trim, raising nothing


def test_a_trim_collects_garbage_only_when_no_page_is_open(monkeypatch):
    """A full collection holds the GIL: with 30 tabs open it stopped the event loop and every
    worker for 0.25-1.33 s, and 11 of the load test's 28 such collections were the trims' own.
    So a trim while a page is open only trims the heap; once the last page
    has stopped, it collects first. Its twin is the trim before, which collected always."""
    import gc

    from pairflow.app.explorer import hosting

    collected: list[float] = []
    monkeypatch.setattr(gc, "collect", lambda *a: collected.append(time.monotonic()) or 0)
    monkeypatch.setattr(hosting, "TRIM_INTERVAL", 0.05)
    with hosting._trim_lock:  # a trim that earlier tests' sessions scheduled
        if hosting._trim_due is not None:
            hosting._trim_due.cancel()
        hosting._trim_due = None
    monkeypatch.setattr(hosting, "_open_pages", 0)
    hosting.page_opened()
    hosting.page_opened()
    hosting.release_memory()  # one of two pages stops: its trim leaves the collector alone
    time.sleep(0.4)
    assert hosting._trim_due is None and collected == []
    hosting.release_memory()  # the last one
    time.sleep(0.4)
    assert hosting._trim_due is None and len(collected) == 1


def test_the_initial_relaxation_is_faded_and_the_pairs_du_sets_the_axis():
    """ΔU(ΔX): points before ``relaxation_time(Ca)`` go to the faded line, later ones to the
    pair's, which alone then scales the axis; the split follows a change of units, and a reset
    starts over. Its twin: a run that has not passed the relaxation still ranges on all of it."""
    from pairflow.solver.analysis import relaxation_time

    assert relaxation_time(10.0) == 3.0 and relaxation_time(0.3) == pytest.approx(10.0)
    page = small_page()
    relax, pair, now = page.plots._du_renderers
    page.plots.set_relaxation(1e9)  # the twin: never past it, the whole trace sets the range
    page.run()
    page.worker.process(max_steps=3)
    assert np.isnan(np.array(page.plots.series.data["du_pair"])).all()
    assert page.plots.du.y_range.renderers == [relax, pair, now]
    page.reset_button.clicks += 1
    page.plots.set_relaxation(0.05)  # short, so a few steps pass it
    page.run()
    while np.array(page.plots.series.data["t"]).max(initial=0.0) < 0.1:
        page.worker.process(max_steps=3)
    data = page.plots.series.data
    t, du = np.array(data["t"]), np.array(data["delta_u"])
    early = t < 0.05
    assert early.any() and (~early).any()
    assert np.allclose(np.array(data["du_relax"])[early], du[early])
    assert np.isnan(np.array(data["du_relax"])[~early]).all()
    assert np.allclose(np.array(data["du_pair"])[~early], du[~early])
    assert np.isnan(np.array(data["du_pair"])[early]).all()
    assert page.plots.du.y_range.renderers == [pair, now]
    page.model.units = page.model.param.units.objects[1]
    data = page.plots.series.data
    assert np.allclose(np.array(data["du_pair"])[~early], np.array(data["delta_u"])[~early])
    page.reset_button.clicks += 1
    assert page.plots.du.y_range.renderers == [relax, pair, now]


SIDEBAR_JS = """() => {
  const out = [];
  const walk = (root) => {
    for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) walk(el.shadowRoot);
      if (['BUTTON', 'INPUT', 'SELECT', 'LABEL'].includes(el.tagName)) {
        const r = el.getBoundingClientRect();
        if (r.width > 0 && r.left < 300) out.push([el.tagName, el.textContent.trim(), r.right]);
      }
    }
  };
  walk(document);
  return out;
}"""


@pytest.mark.parametrize("width", [1600, 1280])
@pytest.mark.e2e
def test_the_sidebar_holds_its_controls(browser, width):
    """Every control of the 320 px sidebar ends inside it (issue 16: at 1600 px the Reset button
    stuck out by 31 px), and Run, Pause, Step and Reset share one row."""
    from explorer_browser import serve_explorer, wait_state

    with serve_explorer() as (base, _):
        ctx = browser.new_context(viewport={"width": width, "height": 1000})
        page = ctx.new_page()
        page.goto(f"{base}/")
        wait_state(page, "s.series > 1", timeout=60_000)
        controls = page.evaluate(SIDEBAR_JS)
        assert len(controls) > 20
        outside = [c for c in controls if c[2] > 320.5]
        assert outside == []
        rows = {c[1]: c for c in controls if c[0] == "BUTTON"}
        tops = page.evaluate("""() => { const t = {}; const walk = (r) => { for (const e of
          r.querySelectorAll('*')) { if (e.shadowRoot) walk(e.shadowRoot); if (e.tagName ===
          'BUTTON') t[e.textContent.trim()] = e.getBoundingClientRect().top; } }; walk(document);
          return t; }""")
        assert len({tops[k] for k in ("▶ Run", "❚❚ Pause", "Step", "⟲ Reset")}) == 1, rows
        ctx.close()


def test_fast_forward_runs_to_the_pause_time_at_full_speed_then_draws_the_field(monkeypatch):
    """Fast-forward paces its steps at infinite speed whatever the playback speed, computes no
    streamlines on the way, stops at 'Pause at t' and then draws the fine field there. Its twin:
    a plain Run paces at the chosen 0.5 τc/s."""
    from pairflow.app.explorer import frames, run
    from pairflow.app.explorer.run import RunState

    fields, speeds = [], []
    real, pace = frames._streamlines, RunState.pace_wait
    monkeypatch.setattr(frames, "_streamlines", lambda run, mode, running: (
        fields.append((run.sim.state.t, mode)) or real(run, mode, running)))
    monkeypatch.setattr(RunState, "pace_wait",
                        lambda self, speed: speeds.append(speed) or pace(self, speed))
    # a point every 0.1 decade: the last step is not one of them, the series must still end
    # where the run arrived
    monkeypatch.setattr(run, "DECIMATE_LOG10", 0.1)
    page = small_page()
    page.model.speed = "0.5 τc/s"
    page.model.t_end = 0.6
    assert page.worker.scene.t_end == 0.6
    fields.clear()
    page.fast_button.clicks += 1
    assert page.worker.fast_forwarding
    for _ in range(200):
        page.worker.process(max_steps=5)  # a frame every 5 steps: some frames on the way
        if not page.worker.running:
            break
    sim = page.worker.sim
    assert sim.state.t == pytest.approx(0.6, abs=1e-12) and not page.worker.running
    assert speeds and set(speeds) == {math.inf}
    assert "reached t_end = 0.6" in page.status.object
    assert page.plots.series.data["t"][-1] == pytest.approx(0.6 * page.plots.scales.T)
    on_the_way = [m for t, m in fields if t < 0.6 - 1e-9]
    assert len(on_the_way) > 2 and all(m is None for m in on_the_way)
    assert page.worker.last_field is not None  # the field of where it arrived
    speeds.clear()
    twin = small_page()
    twin.model.speed = "0.5 τc/s"
    twin.run()
    twin.worker.process(max_steps=5)
    assert speeds and set(speeds) == {0.5}

NOW_JS = """() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || docs.length === 0) return null;
  for (const m of docs[0].all_models) {
    if (m.constructor.__name__ !== "ColumnDataSource") continue;
    const d = m.data instanceof Map ? Object.fromEntries(m.data) : m.data;
    if ("delta_u" in d && !("nu_err" in d) && d.t.length) return [d.t[0], d.delta_x[0]];
  }
  return null;
}"""


def test_run_to_the_steady_state_stops_at_the_stationary_distance_past_t_end():
    """"Run to the steady state" from the W = 20 pair at ΔX_init = 4 runs past 'Pause at t'
    (10 τc) and pauses once the pair is within 0.01 R of its stable stationary ΔX, 2.502 ± 0.005
    in our diagram, saying so. The twin: at W = 11, below the fold, the pair started at 4 drifts
    towards the far branch and is still running after as many steps."""
    def run_to_steady(fields, rounds):
        page = new_page()
        page.load_scene_json(Scene(**fields).to_json())
        page.steady_button.clicks += 1
        for _ in range(rounds):
            page.worker.process(max_steps=20)
            if not page.worker.running:
                break
        return page

    pair = dict(kind="vesicle", Ca=10.0, N=64, tol=1e-3, dx0=4.0, t_end=10.0)
    page = run_to_steady(dict(pair, W=20.0), 100)
    sim = page.worker.sim
    assert not page.worker.running and sim.state.t > 30.0
    assert sim.delta_x() == pytest.approx(2.502, abs=0.015)
    assert "steady at t = " in page.status.object and "stationary value 2.5" in page.status.object
    far = run_to_steady(dict(pair, W=11.0), 15)
    assert far.worker.running and far.worker.sim.state.t > 30.0
    assert "to the steady state" in far.worker.state.message


@pytest.mark.e2e
def test_fast_forward_in_the_page_lands_where_a_headless_run_does(page):
    """A link opens the W = 6 pair with 'Pause at t' = 40 τc at 0.5 τc/s; Fast-forward, from
    where it was paused, lands there (the page's ΔX equal to a headless run's to 1e-6) and then
    draws the streamlines. (At full speed, on a slow hour, the run reached 40 τc before the
    Pause landed, and Fast-forward then ran on as a plain Run.)"""
    from explorer_browser import STATE_JS, serve_explorer, wait_state

    from pairflow.app.explorer.links import search_of
    from pairflow.app.explorer.model import ACCURACY, presets
    from pairflow.solver.simulation import Simulation

    scene = Scene.from_dict({**presets()["W=6"].to_dict(), **ACCURACY["draft"], "t_end": 40.0})
    sim = Simulation(scene)
    assert sim.advance(40.0)
    with serve_explorer() as (base, _):
        t, dx = open_paused_then(page, f"{base}/{search_of(scene)}&speed=0.5",
                                 "Fast-forward", "reached t_end = 40 τc", 180_000)
        assert t == pytest.approx(40.0, abs=1e-9)
        assert dx == pytest.approx(sim.delta_x(), abs=1e-6)
        wait_state(page, "s.lines > 10", timeout=60_000)  # the field of where it arrived
        assert page.evaluate(STATE_JS)["series"] > 20
        assert page.errors == []


def open_paused_then(page, url: str, button: str, arrived: str, timeout: int,
                     before_end: bool = True):
    """Open ``url``, pause its run once it has points (``before_end``: and before its t_end),
    click ``button`` and wait for the status text ``arrived``; -> the page's (t, ΔX) then."""
    from explorer_browser import live_workers, pause, wait_state

    page.goto(url)
    wait_state(page, "s.series > 1", timeout=60_000)
    pause(page)
    at = [w.sim.state.t for w in live_workers() if w.sim is not None and w.state.reached_end]
    assert not (before_end and at), f"the run reached its t_end before the Pause landed (t = {at})"
    page.locator("button", has_text=button).first.click()
    page.get_by_text(arrived).first.wait_for(timeout=timeout)
    return page.evaluate(NOW_JS)


@pytest.mark.e2e
def test_run_to_the_steady_state_in_the_page(page):
    """In chromium: a link opens the W = 20 pair from ΔX_init = 4 with 'Pause at t' = 10 τc;
    "Run to the steady state" goes past it and pauses at the stationary ΔX, 2.50, saying so."""
    from explorer_browser import serve_explorer

    from pairflow.app.explorer.links import search_of

    scene = Scene(kind="vesicle", W=20.0, Ca=10.0, dx0=4.0, N=64, tol=1e-3, t_end=10.0)
    with serve_explorer() as (base, _):
        url = f"{base}/{search_of(scene)}&streamlines=none"  # not checked, and they cost CPU
        t, dx = open_paused_then(page, url, "Run to the steady state",
                                 "steady at t =", 120_000, before_end=False)
        assert t > 30.0 and dx == pytest.approx(2.502, abs=0.015)
        assert page.errors == []
