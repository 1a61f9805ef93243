"""One browser session of the explorer: controls, figures, and the worker that feeds them.

:func:`create_app` builds an :class:`ExplorerPage`. Served, it captures the session's document,
starts the worker thread (frames come back through ``doc.add_next_tick_callback``), runs the
default scene at once and stops the worker when the session is destroyed. Without a document
(unit tests) the worker is synchronous: ``page.worker.process(max_steps=n)`` steps it and the
frame is drawn before it returns.
"""
from __future__ import annotations

import html
import io
import logging
import math
import threading
import time
from collections.abc import Mapping

import numpy as np
import panel as pn
from panel.io.state import set_curdoc

from pairflow.solver.analysis import relaxation_time
from pairflow.solver.greens import is_unbounded
from pairflow.solver.paper import paper_reference
from pairflow.solver.scene import Scene, SceneError, parse_json

from . import pieces
from .compare import COMPARE_PRESETS, Comparison
from .connection import in_document, session_connected, watch_connection
from .frames import Frame
from .hosting import page_opened, release_memory
from .links import apply_link, search_of
from .model import ACCURACY, ExplorerModel
from .pacing import FramePacer
from .phase import PhaseView
from .plots import ExplorerPlots
from .slots import SLOTS, RunSlots, TabSlot
from .status import RunStatus
from .tour import TOUR, figure_path
from .upload import SceneUpload
from .worker import Worker

log = logging.getLogger(__name__)

SIDEBAR_PIECE = 7
"""Controls of the sidebar put in the document per piece, served (``ExplorerPage.start``): seven
cost 55-110 ms of the loop on an idle core, against 190-290 ms for a card of figures (measured
when the first piece also carried the page's frame: up to 250 ms; the frame is now a piece of
its own)."""

_SCENE_PARAMS = ("kind", "unbounded", "W", "Ca", "dx0", "nu", "n_particles", "shape",
                 "accuracy", "t_end")
_STATUS_COLOURS = {RunStatus.RUNNING: "#2a7d2a", RunStatus.QUEUED: "#b8860b",
                   RunStatus.PAUSED: "#1f4e8c", RunStatus.STARTING: "#555555",
                   RunStatus.STOPPED: "#b03a2e", RunStatus.ERROR: "#b03a2e"}


def _fmt(v, spec=".3g", unit="") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:{spec}}{(' ' + unit) if unit else ''}"


class ExplorerPage:
    """Controls bound to an :class:`ExplorerModel`, the :class:`ExplorerPlots`, one
    :class:`Worker`, the :class:`~app.explorer.phase.PhaseView`; ``layout`` is the servable
    page."""

    def __init__(self, model: ExplorerModel | None = None, doc=None, autorun: bool = False,
                 slots: RunSlots = SLOTS, link: Mapping | None = None, location=None):
        self.model = model or ExplorerModel()
        self.doc = doc
        self.location = location  # the session's pn.state.location: the link follows the view
        self.periodic = None  # in a notebook, the callback that steps the worker (notebook.py)
        self.plots = ExplorerPlots(self.model.units)
        # HTML, not Alert's Markdown: user text (a key of an uploaded scene) is shown escaped,
        # as text; Markdown made "[x](http://evil.example/)" a live link
        self.alert = pn.pane.HTML("", visible=False, sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", min_height=24)
        self.stats = pn.pane.HTML("", width=300)
        self.scene_note = pn.pane.HTML("", sizing_mode="stretch_width")
        self._build_controls()
        link_error = None
        try:
            if link:
                apply_link(self.model, link)
        except SceneError as exc:
            link_error = SceneError(f"the link's scene: {exc}")
        self._scene = self._initial_scene()
        if link_error is not None:
            self._show_error(link_error)
        # a frame and the pacer's counter of it go to the tab in one message (one hold)
        schedule = self._doc_schedule() if doc is not None else None
        # the page's run and its compared runs take turns on one slot of the host's cap
        self.tab_slot = TabSlot(slots)
        # served, a worker's next frame waits until the tab has applied its last (pacing.py)
        self.pacer = FramePacer() if doc is not None else None
        if self.pacer is not None:
            self.pacer.attach(self.plots.series)
        self.worker = Worker(self._scene, self._on_frame, schedule=schedule, slots=self.tab_slot,
                             field_mode=self.model.field_mode, speed=self.model.speed_value,
                             connected=(lambda: session_connected(doc)) if doc is not None
                             else None, on_disconnect=lambda: self.phase.stop(),
                             pacer=self.pacer)
        self.plots.set_reference(paper_reference(self._scene))
        self.plots.set_relaxation(relaxation_time(self._scene.Ca))
        self._describe(self._scene)
        self.compare = Comparison(
            self._compared_figures, lambda: self.plots.scales,
            schedule=schedule,
            slots=self.tab_slot,
            connected=(lambda: session_connected(doc)) if doc is not None else None,
            on_frame=self._compared_frame, pacer=self.pacer)
        self._rows_drawn = 0.0
        self.phase = PhaseView(self.model, doc=doc, slots=slots)
        self.phase.shapes = self._current_shapes
        self.phase.set_scene(self._scene)
        self.layout = self._build_layout()
        self.model.param.watch(self._scene_edited, list(_SCENE_PARAMS))
        self.model.param.watch(self._units_changed, ["units"])
        self.model.param.watch(lambda e: self.worker.set_speed(self.model.speed_value), ["speed"])
        self.model.param.watch(self._field_changed, ["field"])
        self.model.param.watch(self._log_time_changed, ["log_time"])
        self.model.param.watch(self._update_link, ["field", "log_time", "units", "speed"])
        self._autorun = autorun
        page_opened()  # stop() counts it out (hosting: no full collection while pages are open)

    def start(self) -> None:
        """Start the worker (and the default run, with ``autorun``). Served, this runs once the
        page is in the document (:class:`_ServedPage`, after ``pn.state.onload``): a frame drawn
        before the server has rendered the page would build models before the document knows
        where its CSS is served from, and they then ask the CDN for it (a page that breaks
        offline)."""
        if self.doc is None or not self._queued:
            self._start_worker()
            return
        pieces.submit(self.doc, lambda: self._add_queued(0))

    def _add_queued(self, i: int) -> None:
        """Put the page's ``i``-th queued piece (a few sidebar controls, or one card of the main
        column) in, then queue the next in the server's line of pieces (:mod:`.pieces`: one
        piece at a time for all tabs, the loop free between two), and start the worker after
        the last: one callback that built the whole page stalled the loop (``/liveness``, other
        tabs' frames) for 0.6-0.9 s per new tab. A piece costs 55-290 ms of the loop on an idle
        core: its Bokeh models, the patch that sends them, and a walk of Bokeh's over the whole
        document's models (``Document.models.recompute``, up to 150 ms by itself once most of
        the page is in), so fewer, larger pieces would not cost less in all."""
        doc = self.doc
        if not session_connected(doc):
            return
        container, objects = self._queued[i]
        in_document(doc, lambda: container.extend(objects))
        if i + 1 < len(self._queued):
            pieces.submit(doc, lambda: self._add_queued(i + 1))
        else:
            self._start_worker()

    def _start_worker(self) -> None:
        self.worker.start()
        if self._autorun:
            self.worker.run()

    def _current_shapes(self) -> dict | None:
        """The running pair's contours (co-moving frame) and tensions, and its starting areas
        and perimeters, copied from the worker's last state (None before any run)."""
        sim = self.worker.sim
        snap = self.worker.snapshot_arrays()
        if sim is None or "contour_0" not in snap:
            return None
        n = len(sim.area0)
        return {"curves": [snap[f"contour_{i}"] for i in range(n)],
                "sigmas": [snap[f"tension_{i}"] for i in range(n)],
                "area": [float(a) for a in sim.area0],
                "perimeter": [float(p) for p in sim.perimeter0]}

    def stop(self) -> None:
        """Stop the worker, the compared runs and a running phase-diagram scan (the session is
        gone), and have the session's memory given back to the system."""
        if self.periodic is not None:
            self.periodic.stop()
        self.worker.stop()
        self.compare.clear()
        self.phase.stop()
        release_memory()

    # ---- controls ----------------------------------------------------------------------------
    def _build_controls(self) -> None:
        m = self.model
        W = pn.widgets
        self.w = {
            "preset": W.Select.from_param(m.param.preset, name="Paper's scene"),
            "kind": W.RadioButtonGroup.from_param(m.param.kind, name="Particle"),
            "unbounded": W.Checkbox.from_param(m.param.unbounded),
            "W": W.FloatInput.from_param(m.param.W, start=None, end=None),
            "Ca": W.FloatInput.from_param(m.param.Ca, start=None, end=None),
            "dx0": W.FloatInput.from_param(m.param.dx0, start=None, end=None),
            "nu": W.FloatInput.from_param(m.param.nu, start=None, end=None),
            "n_particles": W.IntInput.from_param(m.param.n_particles, start=None, end=None),
            "shape": W.Select.from_param(m.param.shape),
            "accuracy": W.RadioButtonGroup.from_param(m.param.accuracy),
            "t_end": W.FloatInput.from_param(m.param.t_end, start=None, end=None),
            "speed": W.Select.from_param(m.param.speed),
            "units": W.RadioButtonGroup.from_param(m.param.units, orientation="vertical"),
            "field": W.RadioButtonGroup.from_param(m.param.field),
            "log_time": W.Checkbox.from_param(m.param.log_time),
        }
        self.w["W"].disabled = m.unbounded
        m.param.watch(lambda e: setattr(self.w["W"], "disabled", e.new), ["unbounded"])
        # one row inside the 320 px sidebar (issue 16: with 10 px margins Reset overflowed it)
        tight = dict(margin=(5, 3))
        self.run_button = W.Button(label="▶ Run", color="success", width=64, **tight)
        self.pause_button = W.Button(label="❚❚ Pause", color="primary", width=80, **tight)
        self.step_button = W.Button(label="Step", width=56, **tight)
        self.reset_button = W.Button(label="⟲ Reset", color="warning", width=72, **tight)
        held = self._held
        self.run_button.on_click(held(self.run))
        self.pause_button.on_click(held(lambda: self.worker.pause()))
        self.step_button.on_click(held(lambda: self.worker.step(1)))
        self.reset_button.on_click(held(self.reset))
        self.fast_button = W.Button(label="▶▶ Fast-forward to this t", width=200,
                                    description="Run to 'Pause at t' at full speed: a frame a "
                                    "second, streamlines when it arrives")
        self.fast_button.on_click(held(lambda: self.worker.fast_forward()))
        self.steady_button = W.Button(label="▶▶ Run to the steady state", width=200,
                                      description="Fast-forward, past 'Pause at t', until the "
                                      "pair is within 0.01 R of the stable stationary ΔX it "
                                      "approaches (estimated from ΔU against ΔX)")
        self.steady_button.on_click(held(lambda: self.worker.run_to_steady()))
        self.csv_download = W.FileDownload(callback=self._csv, filename="pairflow-delta-x.csv",
                                           label="ΔX(t) history (CSV)", color="light")
        self.json_download = W.FileDownload(callback=self._json, filename="pairflow-scene.json",
                                            label="Scene (JSON)", color="light")
        self.npz_download = W.FileDownload(callback=self._npz, filename="pairflow-state.npz",
                                           label="Shapes + field (NPZ)", color="light")
        self.compare_preset = W.Select(label="The paper's comparisons",
                                       options=list(COMPARE_PRESETS), width=300)
        self.compare_preset_button = W.Button(label="Compare these", width=130)
        self.compare_add_button = W.Button(label="Add the controls' scene", width=180)
        self.compare_clear_button = W.Button(label="Clear", width=70)
        self.compare_preset_button.on_click(held(
            lambda: self._compare(lambda: self.compare.add_preset(self.compare_preset.value))))
        self.compare_add_button.on_click(held(
            lambda: self._compare(lambda: self.compare.add(self.model.scene()))))
        self.compare_clear_button.on_click(held(lambda: self._compare(self.compare.clear)))
        self.compare_rows = pn.pane.HTML("<i>No run compared yet.</i>",
                                         sizing_mode="stretch_width")
        # the compared runs' channels, stacked under the page's own in the channel card
        self.compare_strips = pn.Column(sizing_mode="stretch_width")
        self.tour_step = W.Select(label="Step", options={s.title: i for i, s in enumerate(TOUR)},
                                  width=300)
        self.tour_button = W.Button(label="Show this step", color="primary", width=130)
        self.tour_button.on_click(held(lambda: self.show_tour_step(self.tour_step.value)))
        self.tour_text = pn.pane.HTML("", sizing_mode="stretch_width")
        self.tour_figure = pn.pane.PNG(None, width=620, visible=False)
        self.upload = SceneUpload()
        self.upload.param.watch(self._uploaded, ["count"])

    def _build_layout(self):
        w = self.w
        p = self.plots
        self.channel_card = pn.Card(
            pn.Row(pn.pane.HTML("<b>Streamlines</b> (iso-lines of ψ, equal flux between "
                                "neighbours; colour: speed)"), w["field"]),
            pn.pane.Bokeh(p.channel), self.compare_strips,
            title="Channel", collapsed=False, sizing_mode="stretch_width")
        self.channel_card.param.watch(self._field_changed, ["collapsed"])
        # one pane, two figures: Bokeh cannot switch an axis between linear and log in place
        self.dx_pane = pn.pane.Bokeh(p.dx_log if self.model.log_time else p.dx_linear)
        pair_figures = pn.Row(self.dx_pane)  # served, ΔU(ΔX) goes in one tick later
        dynamics = pn.Card(w["log_time"], pair_figures, title="Pair dynamics",
                           sizing_mode="stretch_width")
        self.diagnostics_card = _lazy_card(
            "Diagnostics",
            lambda: pn.Row(pn.pane.Bokeh(p.errors), pn.pane.Bokeh(p.steps), self.stats))
        self.phase_card = _lazy_card("Phase diagram", lambda: self.phase.layout)
        self.compare_card = _lazy_card("Compare runs", lambda: pn.Column(
            pn.pane.HTML("Up to 3 more scenes, their ΔX(t) and ΔU(ΔX) drawn over the figures "
                         "above in their colour. This tab's runs share one run slot and take "
                         "turns: four runs each go at a quarter of the speed of one."),
            pn.Row(self.compare_preset, self.compare_preset_button),
            pn.Row(self.compare_add_button, self.compare_clear_button),
            self.compare_rows, sizing_mode="stretch_width"))
        controls = [
            pn.Row(self.run_button, self.pause_button, self.step_button, self.reset_button),
            w["preset"], w["kind"], w["unbounded"], w["W"], w["Ca"], w["dx0"], w["nu"],
            w["n_particles"], w["shape"],
            pn.pane.HTML("<b>Accuracy</b>"), w["accuracy"], w["t_end"], self.fast_button,
            self.steady_button,
            w["speed"],
            pn.pane.HTML("<b>Units</b>"), w["units"],
            pn.pane.HTML("<b>Export</b>"), self.csv_download, self.json_download,
            self.npz_download,
            pn.pane.HTML("<b>Load a scene</b> (JSON)"), self.upload,
        ]
        sidebar = pn.Column(
            pn.pane.HTML("<h2 style='margin:4px 0'>pairflow</h2>"
                         "<div>Soft particles pairing in Poiseuille flow between two walls "
                         "(Aouane et al., Phys. Rev. Fluids 2017)</div>"),
            width=320,
        )
        main = pn.Column(self.status, self.alert, self.scene_note, sizing_mode="stretch_width")
        self.tour_card = _lazy_card("The paper in six steps", lambda: pn.Column(
            pn.Row(self.tour_step, self.tour_button), self.tour_text, self.tour_figure,
            sizing_mode="stretch_width"))
        # served, start() puts these in one at a time (the server's line of pieces, .pieces); a page
        # without a server has them at once.
        # The pair dynamics' two figures go in as two pieces: their patch to the tab is the largest
        self._queued: list[tuple[pn.layout.ListPanel, list]] = [
            (sidebar, controls[k:k + SIDEBAR_PIECE])
            for k in range(0, len(controls), SIDEBAR_PIECE)]
        self._queued += [(main, [self.channel_card]), (main, [dynamics]),
                         (pair_figures, [pn.pane.Bokeh(p.du)])]
        self._queued += [(main, [card]) for card in (self.tour_card, self.compare_card,
                                                     self.phase_card, self.diagnostics_card)]
        if self.doc is None:
            for container, objects in self._queued:
                container.extend(objects)
            self._queued = []
        return pn.Row(sidebar, main, sizing_mode="stretch_width")

    # ---- actions -----------------------------------------------------------------------------
    def _initial_scene(self) -> Scene:
        try:
            return self.model.scene()
        except SceneError as exc:
            self._show_error(exc)
            return Scene(W=15.25, dx0=10.0, **ACCURACY["draft"])

    def run(self) -> None:
        self.worker.run()

    def reset(self) -> None:
        """Back to t = 0 of the scene the controls show (paused), or of the last valid one."""
        try:
            scene = self.model.scene()
        except SceneError as exc:
            self._show_error(exc)
            scene = self._scene
        else:
            self._hide_error()
        self.worker.pause()
        self._apply_scene(scene)

    def _scene_edited(self, *events) -> None:
        try:
            scene = self.model.scene()
        except SceneError as exc:
            self._show_error(exc)
            return
        self._hide_error()
        self._apply_scene(scene)

    def _apply_scene(self, scene: Scene) -> None:
        self._scene = scene
        self.plots.set_reference(paper_reference(scene))
        self.plots.set_relaxation(relaxation_time(scene.Ca))
        self._describe(scene)
        self.phase.set_scene(scene)
        self.worker.reset(scene)
        self._update_link()

    def _update_link(self, *events) -> None:
        """The URL's query follows the running scene and the view (a link reproduces both)."""
        if self.location is None:
            return
        search = search_of(self._scene, self.model)
        if self.location.search != search:
            self.location.search = search

    def _field_changed(self, *events) -> None:
        visible = not self.channel_card.collapsed
        self.worker.set_field(self.model.field_mode if visible else None)
        if self.model.field_mode is None:
            self.plots.hide_field()

    def _log_time_changed(self, event) -> None:
        first = event.new and not self.plots._built("dx_log")
        self.dx_pane.object = self.plots.dx_log if event.new else self.plots.dx_linear
        if first:
            self.compare.attach(self.plots.dx_log, "t", "delta_x")

    def _units_changed(self, event) -> None:
        self.plots.set_units(event.new)
        self.compare.rescale()

    # ---- the tour ----------------------------------------------------------------------------
    def show_tour_step(self, i: int) -> None:
        """Load step ``i`` of :data:`~.tour.TOUR`: its scene (at the chosen accuracy), running;
        the runs it compares (or none); its text and the paper's figure as we reproduce it."""
        step = TOUR[i]
        accuracy = ACCURACY.get(self.model.accuracy, ACCURACY["draft"])
        scene = Scene(**{**step.scene, **accuracy})
        self.model.load(scene)  # applies it (the page's watcher), paused
        self._compare(lambda: self.compare.add_preset(step.compare) if step.compare
                      else self.compare.clear())
        self.run()
        png = figure_path(step.figure)
        self.tour_figure.object = png
        self.tour_figure.visible = png is not None
        missing = ("" if png is not None or step.figure is None else
                   f"<br><i>(figure {html.escape(step.figure)} not generated: python "
                   "benchmarks/figures.py)</i>")
        self.tour_text.object = (f"<h3 style='margin:4px 0'>{html.escape(step.title)}</h3>"
                                 f"<p>{html.escape(step.text)}</p><p style='color:#2a7d2a'>"
                                 f"{html.escape(step.paper)}</p>{missing}")

    # ---- compared runs -----------------------------------------------------------------------
    def _compared_figures(self) -> list:
        figs = [(self.plots.dx_linear, "t", "delta_x"), (self.plots.du, "delta_x", "delta_u")]
        if self.plots._built("dx_log"):
            figs.append((self.plots.dx_log, "t", "delta_x"))
        return figs

    def _held(self, fn):
        """An ``on_click`` callback that runs ``fn()`` in the document's hold
        (:func:`~app.explorer.connection.in_document`)."""
        return lambda event: in_document(self.doc, fn)

    def _doc_schedule(self):
        """Workers' deliveries (the page's run and the compared ones) on the document's thread,
        in the document's hold (:func:`~app.explorer.connection.in_document`)."""
        doc = self.doc
        return lambda fn: doc.add_next_tick_callback(lambda: in_document(doc, fn))

    def _compare(self, action) -> None:
        """A button of the comparison: its refusal in the page's alert, the rows redrawn."""
        try:
            action()
        except SceneError as exc:
            self._show_error(exc)
        else:
            self._hide_error()
        self.compare_rows.object = self.compare.rows()
        self.compare_strips.objects = [pn.pane.Bokeh(r.strip.figure) for r in self.compare.runs]

    def _compared_frame(self) -> None:
        """The rows follow the compared runs, at most twice a second."""
        now = time.monotonic()
        if now - self._rows_drawn >= 0.5:
            self._rows_drawn = now
            self.compare_rows.object = self.compare.rows()

    def _show_error(self, exc: Exception) -> None:
        reason = html.escape(str(exc), quote=False)
        self.alert.object = (
            "<div role='alert' style='background:#f8d7da;color:#58151c;border:1px solid "
            "#f1aeb5;border-radius:4px;padding:10px 14px'>"
            f"<b>Not applied — {reason}</b><br>The run keeps the last valid scene.</div>")
        self.alert.visible = True

    def _hide_error(self) -> None:
        self.alert.visible = False
        self.alert.object = ""

    def _describe(self, scene: Scene) -> None:
        W = "unbounded flow" if is_unbounded(scene.W) else f"W = {scene.W:g} R"
        ref = paper_reference(scene)
        self.scene_note.object = (
            f"<div style='color:#444'>{scene.n_particles} {scene.kind}(s), {W}, Ca = "
            f"{scene.Ca:g}, ΔX_init = {scene.dx0:g} R, ν = {scene.nu:g}, {scene.shape}; N = "
            f"{scene.N}, tol = {scene.tol:g}, scheme {scene.scheme}"
            + (f" &nbsp;·&nbsp; <span style='color:#2a7d2a'>{html.escape(ref.text)}</span>"
               if ref else "") + "</div>")

    # ---- frames (document thread) ------------------------------------------------------------
    def _on_frame(self, frame: Frame) -> None:
        """Draw ``frame`` (served: inside :meth:`_doc_schedule`'s hold, the tab connected)."""
        self.plots.apply(frame)
        self.phase.show_frame(frame)
        colour = _STATUS_COLOURS.get(frame.status, "#555555")
        msg = f": {html.escape(frame.message)}" if frame.message else ""
        if frame.status == RunStatus.ERROR:
            msg = ": " + html.escape(frame.message.split("\n\n")[0])
        s = self.plots.scales
        self.status.object = (
            f"<div style='font-size:15px'><b style='color:{colour}'>{frame.status}</b>{msg}"
            f" &nbsp;·&nbsp; t = {frame.t * s.T:.4g} {s.time}"
            f" &nbsp;·&nbsp; ΔX = {_fmt(frame.stats.get('delta_x', math.nan) * s.L, '.4g')} "
            f"{s.length}</div>")
        st = frame.stats
        if st:
            self.stats.object = (
                "<table style='font-size:12px'>"
                f"<tr><td>simulated time</td><td>{_fmt(frame.t * s.T, '.5g', s.time)}</td></tr>"
                f"<tr><td>steps</td><td>{st['steps']} (rejected {st['rejected']})</td></tr>"
                f"<tr><td>steps / s</td><td>{_fmt(st['steps_per_s'], '.3g')}</td></tr>"
                f"<tr><td>{s.time} / s (wall)</td>"
                f"<td>{_fmt(st['tau_per_s'] * s.T, '.3g')}</td></tr>"
                f"<tr><td>Δt</td><td>{_fmt(st['dt'] * s.T, '.3g', s.time)}</td></tr>"
                f"<tr><td>area error</td><td>{_fmt(st['area_err'], '.2e')}</td></tr>"
                f"<tr><td>perimeter error</td><td>{_fmt(st['perimeter_err'], '.2e')}</td></tr>"
                f"<tr><td>ν error</td><td>{_fmt(st['nu_err'], '.2e')}</td></tr>"
                f"<tr><td>U_pair</td><td>{_fmt(st['U_pair'] * s.L / s.T, '.4g', s.velocity)}"
                "</td></tr>"
                f"<tr><td>streamlines</td><td>{_fmt(st['field_seconds'] * 1e3, '.0f', 'ms')}; "
                f"net flux {_fmt(st['wall_flux'], '.1e')}</td></tr>"
                f"<tr><td>N, frames</td><td>{st['N']}, {frame.seq}</td></tr></table>")

    # ---- export / import ---------------------------------------------------------------------
    def _csv(self):
        return io.StringIO(self.worker.history_csv())

    def _json(self):
        return io.StringIO(self.worker.scene.to_json())

    def _npz(self):
        buf = io.BytesIO()
        arrays = self.worker.snapshot_arrays()
        arrays["scene_json"] = np.array(self.worker.scene.to_json())
        np.savez_compressed(buf, **arrays)
        buf.seek(0)
        return buf

    def load_scene_json(self, text: str) -> None:
        """Load an uploaded scene: its values into the controls, then a paused fresh run. Its
        size is checked against this server's limits before the Scene is built."""
        try:
            data = parse_json(text)
            if isinstance(data, dict):
                self.model.limits.check(data)
            scene = Scene.from_dict(data)
        except SceneError as exc:
            self._show_error(exc)
            return
        except Exception as exc:  # whatever a file holds, the page says so and goes on
            self._show_error(SceneError(f"the file could not be read as a scene "
                                        f"({type(exc).__name__}: {exc})"))
            return
        self.model.load(scene)  # fires _scene_edited with the batch
        try:
            now = self.model.scene()
        except SceneError as exc:
            self._show_error(exc)
            return
        if now.to_dict() != scene.to_dict():  # should not happen: say so rather than differ
            self._show_error(SceneError("the loaded scene could not be reproduced exactly by "
                                        "the controls; running it as loaded"))
        else:
            self._hide_error()
        self.worker.pause()
        self._apply_scene(scene)

    def _uploaded(self, event) -> None:
        up = self.upload
        if up.refused:
            self._show_error(SceneError(up.refused))
        else:
            self.load_scene_json(up.text)

    def __panel__(self):
        return self.layout

    def _repr_mimebundle_(self, include=None, exclude=None):
        """A notebook shows the page as its layout (``pairflow.explore``)."""
        return self.layout._repr_mimebundle_(include, exclude)


def _lazy_card(title: str, build) -> pn.Card:
    """A collapsed card whose content ``build()`` is put in on its first opening. Until then its
    figures are in no document: a new tab's page is smaller to build, send and render (with 30
    tabs opening on 2 cores, every one of them waited for the others' pages), and their updates
    cost nothing to send. The Python objects exist from the start and follow every frame."""
    card = pn.Card(pn.pane.HTML("<i>Open to show.</i>"), title=title, collapsed=True,
                   sizing_mode="stretch_width")

    mounted = False

    def opened(event) -> None:
        nonlocal mounted
        if not event.new and not mounted:
            mounted = True
            card.objects = [build()]

    card.param.watch(opened, ["collapsed"])
    return card


class _ServedPage:
    """A served session's :class:`ExplorerPage`, built in a thread of its own once the tab has
    loaded: a Bokeh server builds a session's document on its event loop, and the page's Python
    objects (controls, figures, the phase view) took 0.35-0.5 s there per new tab, during which
    ``/liveness`` and every other tab's frames waited (longer with the workers' threads holding
    the GIL: up to 2.1 s in benchmarks/load.py). A thread is preempted every few milliseconds;
    a loop callback is not. The document gets the page when it is built, in pieces
    (:meth:`ExplorerPage.start`)."""

    def __init__(self, shell: pn.Column, doc, build):
        self.shell, self.doc, self._build = shell, doc, build
        self.page: ExplorerPage | None = None
        self._lock = threading.Lock()
        self._gone = False

    def start(self) -> None:
        threading.Thread(target=self._run, name="pairflow-page-build", daemon=True).start()

    def _run(self) -> None:
        try:
            # the session's own document for Panel while it builds: in a thread, Panel's
            # ``state.curdoc`` otherwise falls back to Bokeh's process-wide one, which is
            # whatever document the loop is in at that moment (another tab's, or None: a build
            # then raised in Panel's theme lookup, once in 2 of 4 runs of benchmarks/load.py)
            with set_curdoc(self.doc):
                page = self._build()
        except Exception as exc:  # a bug: say so in the tab, not only in the log
            log.exception("pairflow: building a page failed")
            text = html.escape(f"The page could not be built: {type(exc).__name__}: {exc}")
            self.doc.add_next_tick_callback(lambda: in_document(
                self.doc, lambda: setattr(self.shell[0], "object", f"<b>{text}</b>")))
            return
        with self._lock:
            gone, self.page = self._gone, page
        if gone:  # the tab closed while its page was built
            page.stop()
            return
        doc = self.doc
        # onto the loop, then into the server's line of pieces: the page's frame is one too
        doc.add_next_tick_callback(lambda: pieces.submit(doc, lambda: self._attach(page)))

    def _attach(self, page: ExplorerPage) -> None:
        if self._gone or not session_connected(self.doc):  # stop() has the page (or will)
            return
        in_document(self.doc, lambda: setattr(self.shell, "objects", [page.layout]))
        page.start()

    def stop(self) -> None:
        with self._lock:
            self._gone, page = True, self.page
        if page is not None:
            page.stop()


def create_app(model: ExplorerModel | None = None, autorun: bool | None = None):
    """The explorer for one session (``pn.serve({"/": create_app})``). Served, the default scene
    starts running at once; without a server (tests) nothing runs until asked.

    Served, the session's document first holds only a note ("Building the explorer…"); the page
    is built in a thread when the tab has loaded (:class:`_ServedPage`)."""
    doc = pn.state.curdoc
    served = doc is not None and doc.session_context is not None
    if not served:
        return ExplorerPage(model, autorun=bool(autorun)).layout
    link = dict(pn.state.session_args)
    location = pn.state.location

    def build() -> ExplorerPage:
        return ExplorerPage(model, doc=doc, autorun=True if autorun is None else autorun,
                            link=link, location=location)

    shell = pn.Column(pn.pane.HTML("<i>Building the explorer…</i>"), sizing_mode="stretch_width")
    served_page = _ServedPage(shell, doc, build)
    watch_connection(doc)
    pn.state.onload(served_page.start)
    pn.state.on_session_destroyed(lambda ctx: served_page.stop())
    return shell
