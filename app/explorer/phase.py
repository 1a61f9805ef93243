"""The explorer's "Phase diagram" view: the stationary interdistances ΔX of a pair against the
channel width W (the paper's Figs. 9, 11, 14, 17), the running scene placed on it, and a scan of
the current W recomputed on demand.

- The diagrams are precomputed (:class:`solver.branches.PhaseDiagram` as JSON,
  ``static/phase_diagram_<kind>_Ca<Ca:g>.json``): a full diagram costs tens of minutes of CPU,
  far too much to compute per session. The directory is :data:`STATIC_DIR` (the installed
  package ``pairflow_static`` outside the source tree), or the environment
  variable ``PAIRFLOW_STATIC_DIR`` (:data:`STATIC_ENV`) when set (tests, deployments that keep
  the data elsewhere). Of the diagrams there, the view shows the one of the scene's kind with the
  nearest Ca (nearest in log Ca: the diagrams span decades of Ca) and says so when Ca differs.
- Tapping a diagram point only sets the model's parameters (kind, Ca, W, ΔX_init): the page's
  usual path then validates the scene, shows a refusal as for typed input, and restarts the
  worker with it.
- "Recompute this W" runs :func:`solver.branches.scan_width` in a background thread
  (:class:`ScanJob`, one per session, holding a run slot like a simulation) and hands its
  progress to the document through ``doc.add_next_tick_callback``, as the worker does with
  frames; without a document (unit tests) it runs synchronously on the caller's thread.

The diagram is drawn in the solver's units (R) whatever the page's unit choice: it is a map of
dimensionless parameters, and its files are in R.
"""
from __future__ import annotations

import functools
import html
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, HoverTool, Span, TapTool, Whisker
from bokeh.plotting import figure

from pairflow.solver import branches
from pairflow.solver.branches import PhaseDiagram, WidthScan

from .slots import SLOTS, RunSlots


def _default_static_dir() -> Path:
    """The data package :mod:`pairflow.static` (the repository's ``static/``, installed)."""
    import pairflow.static

    return Path(pairflow.static.__file__).parent


STATIC_DIR = _default_static_dir()
"""Where the precomputed diagrams are looked for (see :func:`_default_static_dir`)."""
STATIC_ENV = "PAIRFLOW_STATIC_DIR"
"""Environment variable that, when set, replaces :data:`STATIC_DIR`."""
PATTERN = "phase_diagram_*.json"

STABLE_COLOUR = "#1f4e8c"
UNSTABLE_COLOUR = "#c0504d"
FOLD_COLOUR = "#f2b705"
CURRENT_COLOUR = "#e7298a"
SCAN_COLOUR = "#1b9e77"
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


# ---- the precomputed diagrams -------------------------------------------------------------------

@dataclass(frozen=True)
class DiagramFile:
    """A diagram and the file it came from."""

    path: Path
    diagram: PhaseDiagram


def static_dir() -> Path:
    """The directory of the precomputed diagrams (read on each call: tests and deployments
    may point :data:`STATIC_ENV` elsewhere after import)."""
    env = os.environ.get(STATIC_ENV)
    return Path(env) if env else Path(STATIC_DIR)


def available(directory: Path | None = None) -> tuple[list[DiagramFile], list[str]]:
    """Every readable diagram in ``directory`` (default :func:`static_dir`), and one message per
    file that could not be read: a broken file must not hide the others."""
    folder = static_dir() if directory is None else Path(directory)
    found, bad = [], []
    for path in sorted(folder.glob(PATTERN)):
        try:
            st = path.stat()
            d = _read(str(path), st.st_mtime_ns, st.st_size)
            if not d.Ca > 0:
                raise ValueError(f"Ca={d.Ca!r} is not > 0")
            found.append(DiagramFile(path, d))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            bad.append(f"{path.name}: {type(exc).__name__}: {exc}")
    return found, bad


@functools.lru_cache(maxsize=32)
def _read(path: str, mtime_ns: int, size: int) -> PhaseDiagram:
    """Parse once per process and file version (the key holds the mtime): every session and
    every change of Ca would otherwise re-read megabytes of JSON. Never mutated after."""
    return PhaseDiagram.from_json(Path(path).read_text(encoding="utf-8"))


def nearest(files: list[DiagramFile], kind: str, Ca: float) -> DiagramFile | None:
    """The diagram of ``kind`` whose Ca is nearest ``Ca`` in log scale (ties: the smaller Ca)."""
    same = [f for f in files if f.diagram.kind == kind]
    return min(same, key=lambda f: (abs(math.log(f.diagram.Ca / Ca)), f.diagram.Ca),
               default=None)


# ---- data for the sources (pure: tested without figures) ----------------------------------------

def _err_text(e: float) -> str:
    return f"{e:.2g}" if math.isfinite(e) else "? (not estimated)"


def branch_points(d: PhaseDiagram | None) -> dict:
    """One row per point of every W-branch; an error never estimated (inf) draws no whisker."""
    rows = [] if d is None else [(b, w, x, e) for b in d.branches if b.along == "W"
                                 for w, x, e in b.points]
    err = np.array([e for _, _, _, e in rows], dtype=float)
    dx = np.array([x for _, _, x, _ in rows], dtype=float)
    finite = np.isfinite(err)
    return {
        "W": np.array([w for _, w, _, _ in rows], dtype=float),
        "delta_x": dx,
        "error": np.where(finite, err, np.nan),
        "lower": np.where(finite, dx - np.where(finite, err, 0.0), np.nan),
        "upper": np.where(finite, dx + np.where(finite, err, 0.0), np.nan),
        "err_text": [_err_text(e) for e in err],
        "stable": [bool(b.stable) for b, _, _, _ in rows],
        "state": ["stable" if b.stable else "unstable" for b, _, _, _ in rows],
        "branch": [int(b.id) for b, _, _, _ in rows],
        "color": [STABLE_COLOUR if b.stable else UNSTABLE_COLOUR for b, _, _, _ in rows],
    }


def branch_lines(d: PhaseDiagram | None, stable: bool) -> dict:
    """All branches of one stability as one line with NaN separators (Bokeh breaks a line at
    NaN): one glyph per stability, however many branches a diagram has."""
    xs, ys = [], []
    for b in ([] if d is None else d.branches):
        if b.along != "W" or b.stable != stable:
            continue
        if xs:
            xs.append(math.nan)
            ys.append(math.nan)
        xs += [w for w, _, _ in b.points]
        ys += [x for _, x, _ in b.points]
    return {"W": np.array(xs, dtype=float), "delta_x": np.array(ys, dtype=float)}


def fold_points(d: PhaseDiagram | None) -> dict:
    folds = [] if d is None else d.folds
    W = np.array([f.W for f in folds], dtype=float)
    We = np.array([f.W_error for f in folds], dtype=float)
    return {
        "W": W, "delta_x": np.array([f.delta_x for f in folds], dtype=float),
        "W_error": We, "delta_x_error": np.array([f.delta_x_error for f in folds], dtype=float),
        "left": W - We, "right": W + We,
        "W_text": [f"{f.W:.4g} ± {f.W_error:.2g}" for f in folds],
        "dx_text": [f"{f.delta_x:.4g} ± {f.delta_x_error:.2g}" for f in folds],
        "branches": [f"{f.stable_branch} (stable) and {f.unstable_branch} (unstable), pair "
                     f"exists {f.side} this W" for f in folds],
    }


def zero_points(scan: WidthScan | None) -> dict:
    """The scan's zeros at its W, stable filled and unstable open (white fill)."""
    zeros = [] if scan is None or scan.W is None else scan.zeros
    return {
        "W": np.full(len(zeros), np.nan if scan is None or scan.W is None else scan.W),
        "delta_x": np.array([z.delta_x for z in zeros], dtype=float),
        "delta_u": np.zeros(len(zeros)),
        "error": np.array([z.error if math.isfinite(z.error) else np.nan for z in zeros],
                          dtype=float),
        "err_text": [_err_text(z.error) for z in zeros],
        "stable": [bool(z.stable) for z in zeros],
        "state": ["stable" if z.stable else "unstable" for z in zeros],
        "fill": [SCAN_COLOUR if z.stable else "white" for z in zeros],
    }


def sample_points(scan: WidthScan | None) -> dict:
    samples = [] if scan is None else scan.samples
    return {"delta_x": np.array([s.delta_x for s in samples], dtype=float),
            "delta_u": np.array([s.delta_u for s in samples], dtype=float),
            "settled": ["yes" if s.settled else "no" for s in samples]}


def _minutes(seconds: float) -> str:
    m = seconds / 60.0
    return f"{m:.1f} min" if m >= 0.05 else "< 0.1 min"


# ---- the background scan ------------------------------------------------------------------------

@dataclass
class ScanUpdate:
    """What the page shows of a scan: ``state`` one of "queued", "computing", "done",
    "cancelled", "error"; ``samples`` held-pair runs so far; ``scan`` once it has ended."""

    state: str
    W: float
    samples: int
    elapsed: float
    scan: WidthScan | None = None
    message: str = ""

    @property
    def busy(self) -> bool:
        return self.state in ("queued", "computing")


class ScanJob:
    """At most one :func:`~solver.branches.scan_width` at a time, in a thread (``threaded``) or
    on the caller's. ``deliver(update)`` runs through ``schedule`` (the document's thread when
    served); updates are coalesced, at most one in flight, so a slow browser only skips
    intermediate progress, never the final result. The scan holds a run slot of ``slots`` while
    it computes: it loads a core as a simulation does."""

    def __init__(self, deliver: Callable[[ScanUpdate], None],
                 schedule: Callable[[Callable[[], None]], None] | None = None,
                 slots: RunSlots = SLOTS, threaded: bool = False):
        self._deliver = deliver
        self._schedule = schedule or (lambda fn: fn())
        self.slots = slots
        self.threaded = threaded
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None
        self._busy = False
        self._closed = False
        self._latest: ScanUpdate | None = None
        self._queued = False

    @property
    def busy(self) -> bool:
        return self._busy

    def start(self, scene, **scan_kw) -> bool:
        """Scan ``scene`` at its W (``scan_kw`` go to ``scan_width``); False, doing nothing, if
        a scan is already running or the job is stopped."""
        with self._lock:
            if self._busy or self._closed:
                return False
            self._busy = True
            self._cancel.clear()
        if not self.threaded:
            self._run(scene, scan_kw)
            return True
        self._thread = threading.Thread(target=self._run, args=(scene, scan_kw),
                                        name="pairflow-scan", daemon=True)
        self._thread.start()
        return True

    def cancel(self) -> None:
        """Ask the scan to end after its current held-pair run (scan_width's ``should_stop``)."""
        self._cancel.set()

    def stop(self, timeout: float = 10.0) -> None:
        """Cancel, wait up to ``timeout`` s for the thread, and deliver nothing more (the
        session is gone). A thread still in its last held-pair run ends after it, giving its
        slot back then."""
        with self._lock:
            self._closed = True
        self._cancel.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
        if not self.alive:
            self.slots.release(self)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self, scene, scan_kw: dict) -> None:
        t0 = time.perf_counter()
        W = scene.W
        update = ScanUpdate("error", W, 0, 0.0, message="the scan ended without a result")
        try:
            if not self._acquire(W, t0):
                update = ScanUpdate("cancelled", W, 0, time.perf_counter() - t0,
                                    message="cancelled while waiting for a run slot")
            else:
                self._post(ScanUpdate("computing", W, 0, time.perf_counter() - t0))
                scan = branches.scan_width(
                    scene, should_stop=self._cancel.is_set, **scan_kw,
                    on_sample=lambda n: self._post(
                        ScanUpdate("computing", W, n, time.perf_counter() - t0)))
                state = "cancelled" if self._cancel.is_set() else "done"
                update = ScanUpdate(state, W, len(scan.samples), time.perf_counter() - t0, scan,
                                    scan.stopped or "")
        except Exception as exc:  # shown in the page; the session stays usable
            update = ScanUpdate("error", W, 0, time.perf_counter() - t0,
                                message=f"{type(exc).__name__}: {exc}")
        finally:
            self.slots.release(self)
            with self._lock:
                self._busy = False  # before the last update: its delivery re-enables the button
        self._post(update)

    def _acquire(self, W, t0: float) -> bool:
        if self.slots.acquire(self, timeout=0):
            return True
        if not self.threaded:  # nobody could free a slot while the caller's thread waits
            raise RuntimeError(f"no free run slot ({self.slots.running} of {self.slots.limit} "
                               "running): pause the simulation and try again")
        self._post(ScanUpdate("queued", W, 0, time.perf_counter() - t0))
        while not self._cancel.is_set():
            if self.slots.acquire(self, timeout=0.25):
                return True
        return False

    def _post(self, update: ScanUpdate) -> None:
        with self._lock:
            if self._closed:
                return
            self._latest = update
            if self._queued:
                return
            self._queued = True
        try:
            self._schedule(self._deliver_latest)
        except Exception:  # the session's document is gone; stop() follows
            with self._lock:
                self._queued = False

    def _deliver_latest(self) -> None:
        with self._lock:
            update, self._latest = self._latest, None
            self._queued = False
            closed = self._closed
        if update is not None and not closed:
            self._deliver(update)


# ---- the view -----------------------------------------------------------------------------------

class PhaseView:
    """The diagram figure, the ΔU(ΔX) figure of a recomputed scan, their caption, status and
    buttons (``layout``). The page calls :meth:`set_scene` with each applied scene and
    :meth:`show_frame` with each frame; a tap sets ``model``'s parameters."""

    def __init__(self, model, doc=None, slots: RunSlots = SLOTS):
        self.model = model
        self.doc = doc
        self.scan_kw: dict = {}
        """Extra ``scan_width`` keywords for "Recompute this W" (tests: ``xs``, ``evaluator``)."""
        # named: the browser tests find them in Bokeh's document by name
        self.points = ColumnDataSource(branch_points(None), name="phase_points")
        self.stable_line = ColumnDataSource(branch_lines(None, True), name="phase_stable_line")
        self.unstable_line = ColumnDataSource(branch_lines(None, False), name="phase_unstable_line")
        self.folds = ColumnDataSource(fold_points(None), name="phase_folds")
        self.current = ColumnDataSource({"W": [], "delta_x": []}, name="phase_current")
        self.scan_zeros = ColumnDataSource(zero_points(None), name="phase_scan_zeros")
        self.scan_samples = ColumnDataSource(sample_points(None), name="phase_scan_samples")
        self.figure = self._diagram_figure()
        self.scan_figure = self._scan_figure()
        self.caption = pn.pane.HTML("", sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", min_height=20)
        self.recompute_button = pn.widgets.Button(label="Recompute this W", color="primary",
                                                  width=150)
        self.cancel_button = pn.widgets.Button(label="Cancel", width=80, disabled=True)
        self.recompute_button.on_click(lambda e: self.recompute())
        self.cancel_button.on_click(lambda e: self.job.cancel())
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
        self.layout = pn.Column(
            self.caption,
            pn.Row(pn.pane.Bokeh(self.figure),
                   pn.Column(pn.Row(self.recompute_button, self.cancel_button), self.status,
                             pn.pane.Bokeh(self.scan_figure))),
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
                ("", "@state"), ("branch", "@branch"), ("", "click: run this scene")]),
            HoverTool(renderers=[folds], tooltips=[
                ("fold", "saddle-node"), ("W", "@W_text R"), ("ΔX", "@dx_text R"),
                ("branches", "@branches")]),
            HoverTool(renderers=[zeros], tooltips=[
                ("recomputed", "@state"), ("W", "@W{0.00} R"),
                ("ΔX", "@delta_x{0.000} ± @err_text R")]),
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
        self._run_note = ("" if scene.W is not None else
                          "The current run is in unbounded flow (no walls, W = ∞): it is not "
                          "placed on the diagram.")
        if scene.W is None:
            self._set_point(None, None)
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
        ok = frame.W is not None and math.isfinite(frame.W) and math.isfinite(dx)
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
    def recompute(self) -> None:
        """Start a scan of the current scene at its W (nothing if one runs already)."""
        scene = self._scene
        if scene is None or self.job.busy:
            return
        if scene.W is None:
            self.status.object = ("<span style='color:#b03a2e'>The scene is unbounded (no "
                                  "W): nothing to recompute on this diagram.</span>")
            return
        if scene.n_particles != 2:
            self.status.object = (f"<span style='color:#b03a2e'>The diagram is for pairs; the "
                                  f"scene has {scene.n_particles} particles.</span>")
            return
        self.recompute_button.disabled = True
        self.cancel_button.disabled = False
        self.status.object = f"starting the scan at W = {scene.W:g} R …"
        if not self.job.start(scene, **self.scan_kw):
            self.recompute_button.disabled = self.job.busy

    def stop(self, timeout: float = 0.5) -> None:
        """End a running scan (session destroyed). Called on the server's event loop: it waits
        briefly, not for the current held-pair run (seconds at N = 64), which the thread
        finishes on its own, delivering nothing."""
        self.job.stop(timeout)

    def _scan_update(self, u: ScanUpdate) -> None:
        self.recompute_button.disabled = u.busy
        self.cancel_button.disabled = not u.busy
        W = f"W = {u.W:g} R"
        if u.state == "queued":
            s = self.job.slots
            text = (f"{W}: waiting for a run slot ({s.running} of {s.limit} simulations allowed "
                    "on this host are running)")
        elif u.state == "computing":
            text = (f"computing {W} ({u.samples} samples, {u.elapsed:.0f} s) … "
                    "Cancel ends it after the current sample")
        elif u.state == "error":
            text = f"<span style='color:#b03a2e'>{W}: {html.escape(u.message)}</span>"
        else:
            zeros = len(u.scan.zeros) if u.scan is not None else 0
            head = "cancelled" if u.state == "cancelled" else "done"
            text = (f"{head}, {W}: {zeros} stationary point(s) from {u.samples} samples in "
                    f"{u.elapsed:.0f} s")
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
        """Run ``fn`` now in the session's context (Panel's current document, changes batched
        into one message), as the page draws frames."""
        doc = self.doc
        if doc is None:
            fn()
            return
        from panel.io.state import set_curdoc
        with set_curdoc(doc), pn.io.hold(doc):
            fn()

    def _schedule(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the document's thread (now, without a document)."""
        if self.doc is None:
            fn()
            return
        self.doc.add_next_tick_callback(lambda: self._in_document(fn))
