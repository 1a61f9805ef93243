"""The explorer's "Phase diagram" view: the stationary interdistances ΔX of a pair against the
channel width W (the paper's Figs. 9, 11, 14, 17), the running scene placed on it, and a scan of
the current W recomputed on demand.

- The diagram files and the data drawn from them: :mod:`.diagrams`. Of the precomputed diagrams
  the view shows the one of the scene's kind with the nearest Ca, and says so when Ca differs.
- Tapping a diagram point only sets the model's parameters (kind, Ca, W, ΔX_init): the page's
  usual path then validates the scene, shows a refusal as for typed input, and restarts the
  worker with it.
- "Recompute this W" runs a :class:`.scan.ScanJob` (a background thread when served) whose
  progress comes back through the document's next-tick callbacks.

The diagram is drawn in the solver's units (R) whatever the page's unit choice: it is a map of
dimensionless parameters, and its files are in R.
"""
from __future__ import annotations

import html
import math
from collections.abc import Callable
from functools import cached_property

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, HoverTool, Span, TapTool, Whisker
from bokeh.plotting import figure

from pairflow.solver.branches import WidthScan
from pairflow.solver.greens import is_unbounded

from .connection import in_document
from .diagrams import (
    PATTERN,
    SCAN_COLOUR,
    STABLE_COLOUR,
    UNSTABLE_COLOUR,
    DiagramFile,
    available,
    branch_lines,
    branch_points,
    fold_line_points,
    fold_points,
    nearest,
    sample_points,
    states_of,
    static_dir,
    zero_points,
)
from .scan import ScanJob, ScanUpdate
from .slots import SLOTS, RunSlots
from .status import ScanState

__all__ = ["PhaseView"]

FOLD_COLOUR = "#f2b705"
CURRENT_COLOUR = "#e7298a"
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"
RECOMPUTE_METHOD = "newton"
""""Recompute this W" solves the steady equations at the width (``scan.SCANS``): by
continuation from the shown diagram's stored states where they fit the scene (same kind, Ca, N,
ν; W within their widths), else by the held Newton scan of the width (10–15 s at Ca = 10,
N = 64, README), where relaxing held pairs takes ~40 s of one core per width."""


def _minutes(seconds: float) -> str:
    m = seconds / 60.0
    return f"{m:.1f} min" if m >= 0.05 else "< 0.1 min"


class PhaseView:
    """The diagram figure, the ΔU(ΔX) figure of a recomputed scan, their caption, status and
    buttons (``layout``). The page calls :meth:`set_scene` with each applied scene and
    :meth:`show_frame` with each frame; a tap sets ``model``'s parameters."""

    def __init__(self, model, doc=None, slots: RunSlots = SLOTS):
        self.model = model
        self.doc = doc
        self.scan_kw: dict = {}
        """Extra keywords for "Recompute this W"'s scan (tests: ``xs``, ``evaluator``)."""
        self.scan_method = RECOMPUTE_METHOD
        self.shapes: Callable[[], dict | None] | None = None
        """The running pair's shapes for "Go to the stationary state" (``stationary_from``'s
        keywords), set by the page; None or returning None: no run to start from."""
        # named: the browser tests find them in Bokeh's document by name
        self.points = ColumnDataSource(branch_points(None), name="phase_points")
        self.stable_line = ColumnDataSource(branch_lines(None, True), name="phase_stable_line")
        self.unstable_line = ColumnDataSource(branch_lines(None, False),
                                              name="phase_unstable_line")
        self.folds = ColumnDataSource(fold_points(None), name="phase_folds")
        self.current = ColumnDataSource({"W": [], "delta_x": []}, name="phase_current")
        self.scan_zeros = ColumnDataSource(zero_points(None), name="phase_scan_zeros")
        self.scan_samples = ColumnDataSource(sample_points(None), name="phase_scan_samples")
        self.fold_line = ColumnDataSource(fold_line_points(None), name="phase_fold_line")
        self.fold_scene = ColumnDataSource({"Ca": [], "W": []}, name="phase_fold_scene")
        self.caption = pn.pane.HTML("", sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", min_height=20)
        self.recompute_button = pn.widgets.Button(label="Recompute this W", color="primary",
                                                  width=150)
        self.cancel_button = pn.widgets.Button(label="Cancel", width=80, disabled=True)
        self.stationary_button = pn.widgets.Button(label="Go to the stationary state",
                                                   color="primary", width=190)
        # run in the document's hold: Panel runs on_click without the document lock (page.py)
        self.recompute_button.on_click(lambda e: self._in_document(self.recompute))
        self.stationary_button.on_click(lambda e: self._in_document(self.go_stationary))
        self.cancel_button.on_click(lambda e: self._in_document(self.job.cancel))
        self.job = ScanJob(self._scan_update, self._schedule, slots, threaded=doc is not None)
        self.shown: DiagramFile | None = None
        self.last_scan: WidthScan | None = None
        self._scene = None
        self._key = None
        self._files: list[DiagramFile] = []
        self._bad: list[str] = []
        self._diagram_note = ""
        self._run_note = ""
        self._point = None
        self.points.selected.on_change("indices", self._tapped)

    # The figures and the layout are built on first use (the page opens its "Phase diagram"
    # card): most tabs never open it, and building Bokeh models is most of what a new tab costs
    # the server's event loop. The sources above exist from the start and follow every frame.
    @cached_property
    def figure(self):
        return self._diagram_figure()

    @cached_property
    def scan_figure(self):
        return self._scan_figure()

    @cached_property
    def fold_line_figure(self):
        return self._fold_line_figure()

    @cached_property
    def layout(self):
        return pn.Column(
            self.caption,
            pn.Row(pn.pane.Bokeh(self.figure),
                   pn.Column(pn.Row(self.recompute_button, self.stationary_button,
                                    self.cancel_button), self.status,
                             pn.pane.Bokeh(self.scan_figure),
                             pn.pane.Bokeh(self.fold_line_figure))),
            sizing_mode="stretch_width")

    # ---- figures -----------------------------------------------------------------------------
    def _diagram_figure(self):
        p = figure(height=420, width=560, tools=TOOLS,
                   title="Stationary interdistances against the channel width",
                   x_axis_label="W, channel width (R)", y_axis_label="ΔX, stationary (R)")
        p.line("W", "delta_x", source=self.stable_line, line_width=2, color=STABLE_COLOUR,
               legend_label="stable")
        p.line("W", "delta_x", source=self.unstable_line, line_width=2, color=UNSTABLE_COLOUR,
               line_dash="dashed", legend_label="unstable")
        p.add_layout(Whisker(source=self.points, base="W", lower="lower", upper="upper",
                             line_color="#777777", line_width=1, dimension="height"))
        pts = p.scatter("W", "delta_x", source=self.points, size=8, color="color",
                        line_color="white", selection_line_color="black")
        p.add_layout(Whisker(source=self.folds, base="delta_x", lower="left", upper="right",
                             dimension="width", line_color="#8a6d00", line_width=1.5))
        folds = p.scatter("W", "delta_x", source=self.folds, marker="star", size=18,
                          fill_color=FOLD_COLOUR, line_color="#5a4700",
                          legend_label="fold (saddle-node)")
        zeros = p.scatter("W", "delta_x", source=self.scan_zeros, marker="square", size=11,
                          fill_color="fill", line_color=SCAN_COLOUR, line_width=2,
                          legend_label="recomputed at this W")
        now = p.scatter("W", "delta_x", source=self.current, size=14, fill_color=CURRENT_COLOUR,
                        line_color="black", line_width=1.5, legend_label="this run (now)")
        p.add_tools(
            TapTool(renderers=[pts]),
            HoverTool(renderers=[pts], tooltips=[
                ("W", "@W{0.00} R"), ("ΔX", "@delta_x{0.000} ± @err_text R"),
                ("", "@state"), ("branch", "@branch"), ("pair rate dΔU/dΔX", "@rate_text"),
                ("leading shape mode", "@shape_text"), ("", "click: run this scene")]),
            HoverTool(renderers=[folds], tooltips=[
                ("fold", "saddle-node"), ("W", "@W_text R"), ("ΔX", "@dx_text R"),
                ("branches", "@branches")]),
            HoverTool(renderers=[zeros], tooltips=[
                ("recomputed", "@state"), ("W", "@W{0.00} R"),
                ("ΔX", "@delta_x{0.000} ± @err_text R"), ("pair rate dΔU/dΔX", "@rate_text")]),
            HoverTool(renderers=[now], tooltips=[("this run", ""), ("W", "@W{0.00} R"),
                                                 ("ΔX", "@delta_x{0.000} R")]))
        p.legend.location = "top_left"
        p.legend.click_policy = "hide"
        p.legend.background_fill_alpha = 0.7
        return p

    def _scan_figure(self):
        p = figure(height=280, width=380, tools=TOOLS, title="ΔU(ΔX) of the recomputed scan",
                   x_axis_label="ΔX (R)", y_axis_label="ΔU (R/τc)")
        p.add_layout(Span(location=0.0, dimension="width", line_color="#555555", line_width=1))
        p.line("delta_x", "delta_u", source=self.scan_samples, color="#7a3b8f", line_width=1.5)
        s = p.scatter("delta_x", "delta_u", source=self.scan_samples, size=6, color="#7a3b8f")
        p.scatter("delta_x", "delta_u", source=self.scan_zeros, marker="square", size=10,
                  fill_color="fill", line_color=SCAN_COLOUR, line_width=2)
        p.add_tools(HoverTool(renderers=[s], tooltips=[
            ("ΔX", "@delta_x{0.000} R"), ("ΔU", "@delta_u{0.000e} R/τc"),
            ("settled", "@settled")]))
        return p

    def _fold_line_figure(self):
        p = figure(height=260, width=380, tools=TOOLS, x_axis_type="log",
                   title="The fold line W_c(Ca) (continuation)", x_axis_label="Ca",
                   y_axis_label="W_c (R)")
        r = p.line("Ca", "W", source=self.fold_line, color=FOLD_COLOUR, line_width=2)
        p.scatter("Ca", "W", source=self.fold_scene, marker="circle", size=11,
                  fill_color=CURRENT_COLOUR, line_color="white", legend_label="this scene")
        p.add_tools(HoverTool(renderers=[r], tooltips=[
            ("Ca", "@Ca{0.000}"), ("W_c", "@W{0.0000} R"),
            ("ΔX at the fold", "@delta_x{0.000} R")]))
        p.legend.location = "bottom_left"
        return p

    # ---- the scene and its diagram (document thread) ----------------------------------------
    def set_scene(self, scene) -> None:
        """Show the diagram of ``scene``'s (kind, Ca); say whether its W can be placed."""
        self._scene = scene
        key = (scene.kind, float(scene.Ca))
        if key != self._key:
            self._key = key
            self.refresh()
            if self.last_scan is not None and (self.last_scan.kind, self.last_scan.Ca) != key:
                self._show_scan(None)
        self._diagram_note = self._describe()
        unbounded = is_unbounded(scene.W)
        self._run_note = ("The current run is in unbounded flow (no walls, W = ∞): it is not "
                          "placed on the diagram." if unbounded else "")
        if unbounded:
            self._set_point(None, None)
        self.fold_scene.data = {"Ca": [float(scene.Ca)] if not unbounded else [],
                                "W": [float(scene.W)] if not unbounded else []}
        self._render_caption()

    def refresh(self) -> None:
        """Re-read the diagram directory and draw the diagram matching the scene."""
        kind, Ca = self._key
        self._files, self._bad = available()
        self.shown = nearest(self._files, kind, Ca)
        d = self.shown.diagram if self.shown is not None else None
        self.points.data = branch_points(d)
        self.stable_line.data = branch_lines(d, True)
        self.unstable_line.data = branch_lines(d, False)
        self.folds.data = fold_points(d)
        self.fold_line.data = fold_line_points(d)
        self._diagram_note = self._describe()
        self._render_caption()

    def _describe(self) -> str:
        kind, Ca = self._key
        f, files, bad = self.shown, self._files, self._bad
        where = html.escape(str(static_dir() / PATTERN))
        if f is None:
            text = (f"There is <b>no precomputed diagram for {html.escape(kind)}, Ca = {Ca:g}</b> "
                    f"(none of {len(files)} file(s) matching <code>{where}</code> is for a "
                    f"{html.escape(kind)}). “Recompute this W” computes the stationary points "
                    "at the scene's W.")
        else:
            d = f.diagram
            extra = []
            if "nu" in d.scene:
                extra.append(f"ν = {d.scene['nu']:g}")
            if "N" in d.scene:
                extra.append(f"N = {d.scene['N']}")
            if d.scans:
                extra.append(f"{len(d.scans)} widths")
            text = (f"Showing the precomputed diagram for <b>{html.escape(d.kind)}, Ca = "
                    f"{d.Ca:g}</b> ({', '.join(extra + [f'computed in {_minutes(d.wall_time_s)}'])}"
                    f"; <code>{html.escape(f.path.name)}</code>).")
            if not math.isclose(d.Ca, Ca, rel_tol=1e-9):
                text += (f" <span style='color:#b8860b'>The scene's Ca = {Ca:g} differs: there "
                         f"is no precomputed diagram for {html.escape(kind)}, Ca = {Ca:g}, and "
                         "this is the nearest Ca.</span>")
            nu = self._scene.nu if self._scene is not None else None
            if nu is not None and "nu" in d.scene and not math.isclose(nu, d.scene["nu"]):
                text += f" (The scene's ν = {nu:g} differs.)"
            text += (" Solid: stable, dashed: unstable, stars: folds; click a point to run that "
                     "scene from ΔX_init = its ΔX.")
            if d.fold_line:
                cas = [r["Ca"] for r in d.fold_line]
                text += (f" The fold line (below right) is the fold followed in Ca from "
                         f"{min(cas):.3g} to {max(cas):.3g}, the pink dot this scene: where the "
                         "diagram's folds open above their W (as here), the short stable pair "
                         "and its unstable partner exist only above the line.")
            else:
                text += " This diagram has no fold line."
        if bad:
            text += (" <span style='color:#b03a2e'>Unreadable: "
                     + html.escape("; ".join(bad)) + "</span>")
        return text

    def _render_caption(self) -> None:
        note = f"<br><i>{html.escape(self._run_note)}</i>" if self._run_note else ""
        self.caption.object = f"<div style='color:#333'>{self._diagram_note}{note}</div>"

    # ---- the moving point (document thread, every frame) ------------------------------------
    def show_frame(self, frame) -> None:
        """Place the run at (scene's W, current ΔX): one point, replaced each frame."""
        dx = frame.stats.get("delta_x", math.nan) if frame.stats else math.nan
        ok = not is_unbounded(frame.W) and math.isfinite(dx)
        self._set_point(frame.W if ok else None, dx if ok else None)

    def _set_point(self, W, dx) -> None:
        if (W, dx) == self._point:
            return  # paused frames repeat the point: send nothing
        self._point = (W, dx)
        self.current.data = {"W": [] if W is None else [float(W)],
                             "delta_x": [] if dx is None else [float(dx)]}

    # ---- tap: load a point's scene -----------------------------------------------------------
    def _tapped(self, attr, old, new) -> None:
        if not new or self.shown is None:
            return
        i = new[0]
        W, dx = float(self.points.data["W"][i]), float(self.points.data["delta_x"][i])
        # cleared so that tapping the same point again loads it again
        self.points.selected.indices = []
        # the load changes several widgets and restarts the run: one message, as a frame is
        self._in_document(lambda: self.load_point(W, dx))

    def load_point(self, W: float, delta_x: float) -> None:
        """Set the model to the shown diagram's pair at (W, ΔX_init = ``delta_x``), keeping the
        user's initial shape and accuracy: the page validates and restarts as for typed input
        (an ellipse too long for that ΔX is refused there, with the Scene's message)."""
        d = self.shown.diagram
        values = dict(kind=d.kind, Ca=float(d.Ca), unbounded=False, W=float(W),
                      dx0=float(delta_x), n_particles=2)
        if "nu" in d.scene:  # a stationary ΔX belongs to the reduced area it was computed for
            values["nu"] = float(d.scene["nu"])
        self.model.param.update(values)

    # ---- "Recompute this W" ------------------------------------------------------------------
    def _pair_scene(self):
        """The current scene if it is a pair in a channel and no job runs, else None (saying
        why in the status)."""
        scene = self._scene
        if scene is None or self.job.busy:
            return None
        if is_unbounded(scene.W):
            self.status.object = ("<span style='color:#b03a2e'>The scene is unbounded (no "
                                  "W): nothing to compute on this diagram.</span>")
            return None
        if scene.n_particles != 2:
            self.status.object = (f"<span style='color:#b03a2e'>The diagram is for pairs; the "
                                  f"scene has {scene.n_particles} particles.</span>")
            return None
        return scene

    def _start(self, scene, method: str, what: str, **kw) -> None:
        self.recompute_button.disabled = self.stationary_button.disabled = True
        self.cancel_button.disabled = False
        self.status.object = f"starting {what} at W = {scene.W:g} R …"
        if not self.job.start(scene, method, **kw):
            self.recompute_button.disabled = self.stationary_button.disabled = self.job.busy

    def recompute(self) -> None:
        """Start a scan of the current scene at its W (nothing if one runs already): by
        continuation from the shown diagram's states where they fit (``RECOMPUTE_METHOD``)."""
        scene = self._pair_scene()
        if scene is None:
            return
        states = (states_of(self.shown) if self.scan_method == "newton"
                  and self.shown is not None else None)
        if states is not None and states.mismatch(scene) is None:
            self._start(scene, "continuation", "continuation from the diagram's points",
                        states=states, diagram=self.shown.diagram)
        else:
            self._start(scene, self.scan_method, "the scan", **self.scan_kw)

    def go_stationary(self) -> None:
        """Start Newton from the running pair's current shapes: the stationary pair it leads
        to, shown as a recomputed point with its stability (nothing if a job runs)."""
        scene = self._pair_scene()
        if scene is None:
            return
        shapes = self.shapes() if self.shapes is not None else None
        if not shapes:
            self.status.object = ("<span style='color:#b03a2e'>No run to start from yet: press "
                                  "Run or Step first.</span>")
            return
        self._start(scene, "stationary", "Newton from the current shapes", **shapes)

    def stop(self, timeout: float = 0.5) -> None:
        """End a running scan (session destroyed). Called on the server's event loop: it waits
        briefly; the scan ends within a time step or a Newton iteration (``ScanJob.cancel``),
        delivering nothing, and frees its slot."""
        self.job.stop(timeout)

    def _scan_update(self, u: ScanUpdate) -> None:
        self.recompute_button.disabled = self.stationary_button.disabled = u.busy
        self.cancel_button.disabled = not u.busy
        W = f"W = {u.W:g} R"
        if u.state == ScanState.QUEUED:
            s = self.job.slots
            text = (f"{W}: waiting for a run slot ({s.running} of {s.limit} simulations allowed "
                    "on this host are running)")
        elif u.state == ScanState.COMPUTING:
            done = (f"{u.samples} branch point(s)" if u.method == "continuation"
                    else f"{u.samples} samples")
            text = (f"computing {W} ({done}, {u.elapsed:.0f} s) … "
                    "Cancel ends it after the current solve")
        elif u.state == ScanState.ERROR:
            text = f"<span style='color:#b03a2e'>{W}: {html.escape(u.message)}</span>"
        else:
            zeros = len(u.scan.zeros) if u.scan is not None else 0
            head = u.state.value  # done or cancelled
            how = ("by continuation from the diagram's neighbouring points"
                   if u.method == "continuation" else f"from {u.samples} samples")
            text = f"{head}, {W}: {zeros} stationary point(s) {how} in {u.elapsed:.1f} s"
            if u.scan is not None and u.scan.zeros:
                text += ": " + ", ".join(
                    f"ΔX = {z.delta_x:.4g} R ({'stable' if z.stable else 'unstable'}, "
                    f"dΔU/dΔX = {z.slope:.2e} /τc)" for z in u.scan.zeros)
            if u.message and u.message != "interrupted":
                text += f" (the scan ended early {html.escape(u.message)})"
        self.status.object = text
        if u.scan is not None:
            self._show_scan(u.scan)

    def _show_scan(self, scan: WidthScan | None) -> None:
        """Overlay ``scan`` (replacing the previous one: one scan's worth of points at most)."""
        self.last_scan = scan
        self.scan_samples.data = sample_points(scan)
        zeros = zero_points(scan)
        if scan is not None and self._key is not None and (scan.kind, scan.Ca) != self._key:
            zeros["W"] = np.full(len(zeros["W"]), np.nan)  # another diagram's: ΔU figure only
        self.scan_zeros.data = zeros
        self.scan_figure.title.text = (
            "ΔU(ΔX) of the recomputed scan" if scan is None else
            f"ΔU(ΔX): {scan.kind}, Ca = {scan.Ca:g}, W = {scan.W:g} R"
            + (f", N = {scan.scene['N']}" if "N" in scan.scene else ""))

    # ---- scheduling --------------------------------------------------------------------------
    def _in_document(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` now in the session's context, held (:func:`.connection.in_document`)."""
        in_document(self.doc, fn)

    def _schedule(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the document's thread (now, without a document)."""
        if self.doc is None:
            fn()
            return
        self.doc.add_next_tick_callback(lambda: self._in_document(fn))
