"""The explorer's compared runs and its tour ("The paper in six steps"): on synchronous pages,
in headless runs of the presets, and end to end in Debian's chromium."""
from __future__ import annotations

import numpy as np
import pytest
from explorer_pages import SMALL, new_page, small_page

from pairflow.solver.scene import Scene


def test_compared_runs_draw_over_the_figures_within_the_cap_and_clear():
    """A preset's runs step in their own workers and stream their ΔX(t) over the page's ΔX(t),
    ΔU(ΔX) and (when it appears) log-time figures, taking turns on the tab's one slot (the tab
    queues as a whole while the host is full); the units rescale them; a fourth compared run
    is refused with the reason in the page; Clear stops them and takes their lines away."""
    from pairflow.app.explorer.compare import COMPARE_PRESETS, MAX_COMPARED

    page = small_page()  # its own slots: one
    host = page.tab_slot.host
    other_tab = object()
    assert host.acquire(other_tab, timeout=0)  # another tab holds the host's only slot
    name = next(iter(COMPARE_PRESETS))
    page.compare_preset.value = name
    page.compare_preset_button.clicks += 1
    runs = page.compare.runs
    assert [r.scene.dx0 for r in runs] == [7.0, 10.0] and {r.scene.W for r in runs} == {13.0}
    for r in runs:
        r.worker.process(max_steps=3)
    # the whole tab waits in line, as one run would
    assert all(r.worker.state.status == "queued" and r.worker.sim.state.t == 0.0 for r in runs)
    assert "queued" in page.compare.rows() and "number 1 in line" in runs[1].worker.state.message
    host.release(other_tab)
    for _ in range(4):
        for r in runs:
            r.worker.process(max_steps=3)
        assert host.running == 1  # the tab's two runs in turns on its one slot
    assert all(len(r.source.data["t"]) > 2 for r in runs)
    assert [r.worker.state.n_steps for r in runs] == [12, 12]  # turn about, a slice each
    assert runs[0].source.data["delta_x"][0] == pytest.approx(7.0, abs=0.05)

    def lines(fig, run):
        return sum(1 for g in fig.renderers if getattr(g, "data_source", None) is run.source)

    assert all(lines(page.plots.du, r) == 1 and lines(page.plots.dx_linear, r) == 1
               for r in runs)
    page.model.log_time = True
    assert all(lines(page.plots.dx_log, r) == 1 for r in runs)
    t = np.array(runs[0].source.data["t"])
    page.model.units = page.model.param.units.objects[1]
    assert np.allclose(runs[0].source.data["t"], 0.25 * t)
    # their channels, stacked under the page's: walls and particles in their colour
    strips = [pane.object for pane in page.compare_strips.objects]
    assert strips == [r.strip.figure for r in runs]
    xs = runs[1].strip.particles.data["xs"]
    gap = np.mean(xs[1]) - np.mean(xs[0])  # the pair's centres, about its ΔX apart
    L = page.plots.scales.L  # µm per R: the strips follow the units too
    assert L == 3.0 and len(xs) == 2
    assert abs(abs(gap) / L - runs[1].last.stats["delta_x"]) < 0.5
    assert runs[1].strip.walls.data["top"][0] == pytest.approx(-6.5 * L)  # W = 13
    page.compare.add(Scene(**SMALL))
    assert len(page.compare.runs) == MAX_COMPARED
    page.compare_add_button.clicks += 1
    assert page.alert.visible and "3 runs are compared already" in page.alert.object
    assert "W = 13, ΔX_init = 7" in page.compare_rows.object
    page.compare_clear_button.clicks += 1
    assert page.compare.runs == [] and lines(page.plots.du, runs[0]) == 0
    assert runs[0].worker.slots.running == 0  # their slots are free again


@pytest.mark.e2e
def test_the_papers_bistable_pair_compared_in_one_view(page):
    """In chromium: open "Compare runs", compare W = 13 from 7 and from 10; both runs' ΔX(t)
    reach the page's figures (their own data sources, growing), within the host's two slots."""
    from explorer_browser import serve_explorer, wait_state

    count = """() => {
      const docs = window.Bokeh && window.Bokeh.documents;
      if (!docs || docs.length === 0) return 0;
      let n = 0;
      for (const m of docs[0].all_models) {
        if (m.constructor.__name__ !== "ColumnDataSource") continue;
        const d = m.data instanceof Map ? Object.fromEntries(m.data) : m.data;
        const keys = Object.keys(d).sort().join(",");
        if (keys === "delta_u,delta_x,t" && d.t.length > 5) n += 1;
      }
      return n;
    }"""
    with serve_explorer(max_running=3) as (base, _):
        page.goto(f"{base}/?streamlines=none")  # no streamlines: not checked, and they cost CPU
        wait_state(page, "s.series > 1", timeout=60_000)
        page.get_by_text("Compare runs").first.click()
        page.locator("button", has_text="Compare these").first.wait_for(timeout=30_000)
        page.locator("button", has_text="Compare these").first.click()
        page.wait_for_function(f"() => ({count})() >= 2", timeout=90_000)
        page.get_by_text("W = 13, ΔX_init = 10").first.wait_for(timeout=30_000)
        assert page.errors == []


def test_every_comparison_preset_is_a_scene_that_starts():
    """The presets are scenes whose particles fit and do not overlap (a ΔX_init of 3 at W = 20
    did: the ellipses are 3.5 R long)."""
    from pairflow.app.explorer.compare import COMPARE_PRESETS, preset_scenes

    for name in COMPARE_PRESETS:
        for scene, _ in preset_scenes(name):
            assert len(scene.initial_curves()) == 2


def test_the_w13_comparison_ends_on_two_branches_and_the_papers_start_would_not():
    """The bistability preset as the page runs it (draft accuracy): from ΔX_init = 7 the pair
    closes between t = 20 and 100 τc, from 10 it opens. The twin is the paper's start 7.75,
    which opens here (the ellipses' relaxation carries it past the unstable 8.03): a preset
    built on it would show one branch, not two."""
    from pairflow.app.explorer.compare import COMPARE_PRESETS
    from pairflow.solver.simulation import Simulation

    def drift(fields) -> float:
        sim = Simulation(Scene(**fields))
        assert sim.advance(20.0)
        x20 = sim.history.column("delta_x")[-1]
        assert sim.advance(100.0)
        return sim.history.column("delta_x")[-1] - x20

    close, far = COMPARE_PRESETS["W = 13 from ΔX_init 7 and 10 (two branches)"]
    assert drift(close) < -0.2  # measured -0.31
    assert drift(far) > 0.2  # measured +0.37
    assert drift(dict(close, dx0=7.75)) > 0.05  # measured +0.16


def test_every_tour_step_loads_its_scene_its_comparison_and_its_figure():
    from pairflow.app.explorer.compare import COMPARE_PRESETS
    from pairflow.app.explorer.model import ACCURACY
    from pairflow.app.explorer.tour import TOUR, figure_path

    page = new_page()
    for i, step in enumerate(TOUR):
        page.show_tour_step(i)
        want = Scene(**{**step.scene, **ACCURACY["draft"]})
        assert page._scene.to_dict() == want.to_dict(), step.title
        assert page.worker.running
        n = len(COMPARE_PRESETS[step.compare]) if step.compare else 0
        assert len(page.compare.runs) == n
        assert step.title in page.tour_text.object and step.paper in page.tour_text.object
        assert figure_path(step.figure) is not None, step.figure  # shipped in static/figures
        assert page.tour_figure.visible and page.tour_figure.object == figure_path(step.figure)
    page.stop()


@pytest.mark.e2e
def test_the_tour_in_the_browser(page):
    """"The paper in six steps" in chromium: two steps chosen in its menu (a vesicle pair and
    the drop pair, neither the menu's first) show their title, their scene in the page's note
    and their figure. What every step loads (its scene, its compared runs, its figure) is checked
    without a browser above; six steps here took 40-50 s, most of it their compared runs."""
    from explorer_browser import serve_explorer, wait_state

    from pairflow.app.explorer.tour import TOUR

    with serve_explorer(max_running=4) as (base, _):
        page.goto(f"{base}/?streamlines=none")  # no streamlines: not checked, and they cost CPU
        wait_state(page, "s.series > 1", timeout=60_000)
        page.get_by_text("The paper in six steps").first.click()
        button = page.locator("button", has_text="Show this step").first
        button.wait_for(timeout=30_000)
        for step in (TOUR[1], TOUR[-1]):
            assert step.compare is None  # the compared runs are the other browser test's
            page.locator("select").filter(has_text=TOUR[0].title).first.select_option(
                label=step.title)
            button.click()
            page.locator("h3", has_text=step.title).first.wait_for(timeout=90_000)
            W = step.scene["W"]
            page.get_by_text(f"W = {W:g} R, Ca = {step.scene['Ca']:g}, ΔX_init = "
                             f"{step.scene['dx0']:g} R").first.wait_for(timeout=90_000)
            assert page.locator("img").count() >= 1
        assert page.errors == []
