"""Runs compared in one view (issue 16): up to ``MAX_COMPARED`` scenes beside the page's own run,
their ΔX(t) and ΔU(ΔX) drawn over its figures, their channels stacked under its channel
(:class:`~.plots.ChannelStrip`: walls and particles, no streamlines).

Each compared run has its own :class:`~.worker.Worker` without streamlines: its frames carry
only the decimated ΔX(t) points, which :class:`ComparedRun` streams to its own data source. The
workers and the page's own take turns on the tab's one run slot (:class:`~.slots.TabSlot`): a
tab comparing four runs loads one core, as a tab with one run does, and each run gets a time
slice in turn; when the host's cap is full the tab waits in its queue as a whole. The presets
are the paper's comparisons: bistability at W = 13 (ΔX_init = 7 and 10 end on different
branches; the paper's 7.75 opens here, see ``COMPARE_PRESETS``), the family of ΔX_init at
W = 20 (Fig. 3), and ellipses against parachutes at W = 15.25 and 3 (Figs. 15 (b), 8 (b)).
"""
from __future__ import annotations

import functools
import html
import json
from collections.abc import Callable

import numpy as np
from bokeh.models import ColumnDataSource

from pairflow.solver.scene import Scene, SceneError

from .diagrams import STATIC_DIR
from .frames import Frame
from .pacing import FramePacer
from .plots import ChannelStrip, Scales
from .slots import SLOTS, Slots
from .worker import Worker

__all__ = ["MAX_COMPARED", "COMPARE_PRESETS", "ComparedRun", "Comparison", "preset_scenes"]

MAX_COMPARED = 3
"""Compared runs besides the page's own: four scenes in one view, as the issue asks."""
COLOURS = ("#e07b00", "#2a9d3a", "#b03a2e")
_PAIR = dict(kind="vesicle", Ca=10.0, nu=0.65, N=64, tol=1e-3)


@functools.cache
def _parachutes() -> dict[float, list]:
    """The shipped lone-vesicle steady contours by W (``static/parachutes.json``, written by
    ``benchmarks/parachutes.py``: Ca = 10, ν = 0.65, N = 64)."""
    shapes = json.loads((STATIC_DIR / "parachutes.json").read_text())["shapes"]
    return {s["W"]: s["contour"] for s in shapes}


def _parachute(W: float) -> dict:
    """Scene fields that start a pair at ``W`` from the lone vesicle's steady shape."""
    return dict(shape="contour", contours=[_parachutes()[W]], label="parachutes")


COMPARE_PRESETS: dict[str, list[dict]] = {
    # Figs. 12, 13: the unstable stationary ΔX (8.03 in our diagram) separates the two. Not the
    # paper's 7.75: the ellipses' shape relaxation raises ΔX by ≈ 0.5 in the first 5 τc, and
    # from 7.75 the pair then opens (9.16 at t = 300 at draft accuracy and at N = 96, tol 1e-5
    # alike); from 7 it closes (3.19 at t = 300)
    "W = 13 from ΔX_init 7 and 10 (two branches)": [
        dict(_PAIR, W=13.0, dx0=7.0, t_end=2000.0), dict(_PAIR, W=13.0, dx0=10.0, t_end=2000.0)],
    # Fig. 3: every ΔX_init ends at the one stationary ΔX (≈ 2.5)
    "W = 20 from ΔX_init 4, 6 and 8": [dict(_PAIR, W=20.0, dx0=x, t_end=100.0)
                                       for x in (4.0, 6.0, 8.0)],
    # Figs. 15 (b), 8 (b): ellipses and parachutes end at the same ΔX (at W = 15.25, 2.770
    # and 2.749 at t = 120 after 9.88 and 9.56 at t = 20; at W = 3, 5.479 and 5.466 at t = 400)
    "W = 15.25 from ellipses and from parachutes": [
        dict(_PAIR, W=15.25, dx0=10.0, t_end=150.0, label="ellipses"),
        dict(_PAIR, W=15.25, dx0=10.0, t_end=150.0, **_parachute(15.25))],
    "W = 3 from ellipses and from parachutes": [
        dict(_PAIR, W=3.0, dx0=3.9, t_end=400.0, label="ellipses"),
        dict(_PAIR, W=3.0, dx0=3.9, t_end=400.0, **_parachute(3.0))],
}
"""The paper's comparisons, as scene fields (draft accuracy: N = 64, tol 1e-3) and, where the
scenes differ in more than W and ΔX_init, a ``label`` for their rows."""


def preset_scenes(name: str) -> list[tuple[Scene, str | None]]:
    """The scenes of ``COMPARE_PRESETS[name]``, each with its label (or None)."""
    out = []
    for fields in COMPARE_PRESETS[name]:
        fields = dict(fields)
        label = fields.pop("label", None)
        out.append((Scene(**fields), label))
    return out


class ComparedRun:
    """One compared scene: its worker, its ΔX(t) points (solver units) and its data source."""

    def __init__(self, scene: Scene, colour: str, scales: Callable[[], Scales],
                 schedule: Callable[[Callable[[], None]], None] | None, slots: Slots,
                 connected: Callable[[], bool] | None,
                 on_frame: Callable[[], None] | None = None, label: str | None = None,
                 pacer: FramePacer | None = None):
        self.scene = scene
        self.colour = colour
        self.label = (f"W = {scene.W:g}, ΔX_init = {scene.dx0:g}" if scene.W else
                      f"unbounded, ΔX_init = {scene.dx0:g}") + (f", {label}" if label else "")
        self.source = ColumnDataSource({"t": [], "delta_x": [], "delta_u": []})
        self.strip = ChannelStrip(self.label, colour)
        self._scales = scales
        self._chunks: list[dict] = []
        self.last: Frame | None = None
        self._after = on_frame
        self.worker = Worker(scene, self._on_frame, schedule=schedule, slots=slots,
                             field_mode=None, connected=connected, pacer=pacer)

    def _on_frame(self, frame: Frame) -> None:
        """Runs on the document's thread: stream the new points."""
        self.last = frame
        if frame.reset:
            self._chunks = []
            self.source.data = {"t": [], "delta_x": [], "delta_u": []}
        pts = frame.points
        if pts and len(pts["t"]):
            keep = {k: np.asarray(pts[k]) for k in ("t", "delta_x", "delta_u")}
            self._chunks.append(keep)
            self.source.stream(self._scales().series(keep))
        if frame.contours:
            self.strip.apply(frame, self._scales().L)
        if self._after is not None:
            self._after()

    def rescale(self) -> None:
        """Redraw every point and the channel in the current units."""
        if self._chunks:
            full = {k: np.concatenate([c[k] for c in self._chunks])
                    for k in ("t", "delta_x", "delta_u")}
            self.source.data = self._scales().series(full)
        if self.last is not None and self.last.contours:
            self.strip.apply(self.last, self._scales().L)

    def row(self) -> str:
        f = self.last
        where = "starting" if f is None else (
            f"t = {f.t:.4g} τc, ΔX = {f.stats.get('delta_x', float('nan')):.4g} R, {f.status}")
        return (f"<span style='color:{self.colour}'>■</span> {html.escape(self.label)} — "
                f"{html.escape(where)}")


class Comparison:
    """The compared runs of one page and their lines over the page's ΔX(t) and ΔU(ΔX) figures
    (``figures()`` gives the figures to draw on, built or not; the lazily built log-time ΔX(t)
    gets its lines when it appears, through ``attach``)."""

    def __init__(self, figures: Callable[[], list[tuple[object, str, str]]],
                 scales: Callable[[], Scales],
                 schedule: Callable[[Callable[[], None]], None] | None = None,
                 slots: Slots = SLOTS, connected: Callable[[], bool] | None = None,
                 on_frame: Callable[[], None] | None = None,
                 pacer: FramePacer | None = None):
        self._figures = figures
        self._pacer = pacer  # the page's: compared runs' frames are paced by the tab too
        self._scales = scales
        self._schedule = schedule  # None: synchronous workers (no thread), as the page's
        self._slots = slots
        self._connected = connected
        self._on_frame = on_frame
        self.runs: list[ComparedRun] = []
        self._renderers: list[tuple[object, object]] = []  # (figure, renderer)

    def add(self, scene: Scene, label: str | None = None) -> ComparedRun:
        """Start comparing ``scene`` (it runs at once; ``label`` is added to its row's name);
        :class:`SceneError` beyond ``MAX_COMPARED``."""
        if len(self.runs) >= MAX_COMPARED:
            raise SceneError(f"{MAX_COMPARED} runs are compared already (with the page's own, "
                             f"{MAX_COMPARED + 1} scenes in one view): Clear them to compare "
                             "others")
        colour = COLOURS[len(self.runs) % len(COLOURS)]
        run = ComparedRun(scene, colour, self._scales, self._schedule, self._slots,
                          self._connected, self._on_frame, label, self._pacer)
        self.runs.append(run)
        for fig, x, y in self._figures():
            self._draw(fig, x, y, run)
        if self._schedule is not None:
            run.worker.start()
        run.worker.run()
        return run

    def add_preset(self, name: str) -> list[ComparedRun]:
        """Replace the compared runs by one of ``COMPARE_PRESETS``."""
        self.clear()
        return [self.add(scene, label) for scene, label in preset_scenes(name)]

    def attach(self, fig, x: str, y: str) -> None:
        """Draw the compared runs on a figure built later."""
        for run in self.runs:
            self._draw(fig, x, y, run)

    def _draw(self, fig, x: str, y: str, run: ComparedRun) -> None:
        r = fig.line(x, y, source=run.source, color=run.colour,  # type: ignore[attr-defined]
                     line_width=1.5)
        self._renderers.append((fig, r))

    def clear(self) -> None:
        """Stop and forget every compared run, and take their lines off the figures."""
        for run in self.runs:
            # not joined: this runs on the event loop, and a worker ends its round on its own
            run.worker.stop(timeout=0.05)
        self.runs = []
        for fig, r in self._renderers:
            if r in fig.renderers:  # type: ignore[attr-defined]
                fig.renderers.remove(r)  # type: ignore[attr-defined]
        self._renderers = []

    def rescale(self) -> None:
        for run in self.runs:
            run.rescale()

    def rows(self) -> str:
        if not self.runs:
            return "<i>No run compared yet.</i>"
        return "<br>".join(run.row() for run in self.runs)
