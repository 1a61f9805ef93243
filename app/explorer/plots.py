"""The explorer's Bokeh figures and how a :class:`~app.explorer.frames.Frame` updates them.

Per-frame updates go straight to Bokeh data sources (``stream`` for the series, ``.data`` for
shapes, ``ContourRenderer.set_data`` for the streamlines): through HoloViews streams the same
update costs ~200× more Python under the GIL (docs/explorer.md). The series are kept here in
dimensionless units as well, so that a change of units rescales the whole history at once.
"""
from __future__ import annotations

import math
from functools import cached_property

import numpy as np
from bokeh.models import (
    ColorBar,
    ColumnDataSource,
    DataRange1d,
    Label,
    LinearColorMapper,
    Range1d,
    Span,
)
from bokeh.palettes import interp_palette
from bokeh.plotting import figure
from bokeh.plotting.contour import contour_data

from pairflow.solver.greens import is_unbounded
from pairflow.solver.paper import Reference
from pairflow.solver.units import RBC, UNIT_SYSTEMS

from . import streamlines
from .frames import Frame
from .run import SERIES

FRAME_WIDTH = 900  # px; the channel's height follows from its aspect ratio (equal axes)
WALL_DRAWN = 0.06  # drawn wall thickness, in units of the channel's height
PARTICLE_COLOURS = ("#e8a33d", "#4a90c2", "#7bb661", "#c25b8a")
LINE_COLOUR = "#1b2a49"
SPEED_PALETTE = interp_palette(("#ffffff", "#fbe3c8", "#f4a582", "#d6604d"), 256)


class Scales:
    """Factors from the solver's units (R, τc) to the displayed ones."""

    def __init__(self, units: str):
        self.physical = units == UNIT_SYSTEMS[1]
        self.L = RBC.length_um if self.physical else 1.0
        self.T = RBC.tau_c_s if self.physical else 1.0
        self.length = "µm" if self.physical else "R"
        self.time = "s" if self.physical else "τc"
        self.velocity = "µm/s" if self.physical else "R/τc"

    def series(self, data: dict) -> dict:
        """Scaled copies (as lists: Bokeh's ``stream`` then extends instead of copying)."""
        f = {"t": self.T, "delta_x": self.L, "delta_u": self.L / self.T, "dt": self.T}
        return {k: (np.asarray(v, dtype=float) * f.get(k, 1.0)).tolist() for k, v in data.items()}


_PHASES = ("du_relax", "du_pair")  # ΔU before and after relaxation_time (NaN in the other)


def _empty_series() -> dict:
    return {k: [] for k in SERIES + _PHASES}


class ExplorerPlots:
    """The figures: channel (walls, particles, streamlines over |u|), ΔX(t) on a linear and a
    log time axis, ΔU against ΔX, errors and Δt against t.

    The figures a page does not show at first (the log-time ΔX(t), the diagnostics) are built
    on first use: building Bokeh models is most of the cost of a new tab on the server's event
    loop (benchmarks/load.py), and their data sources are shared, so they show the whole run
    whenever they appear."""

    def __init__(self, units: str = UNIT_SYSTEMS[0]):
        self.scales = Scales(units)
        self.series = ColumnDataSource(_empty_series())
        self.now = ColumnDataSource({"t": [], "delta_x": [], "delta_u": []})
        self.ref_point = ColumnDataSource({"t": [], "delta_x": []})
        self._chunks: list[dict] = []
        self._reference: Reference | None = None
        self._W: float | None = None
        self._window = (-1.0, 1.0)
        self._half = 1.0
        self._frame: Frame | None = None
        self._t_relax = 0.0
        self._pair_ranged = False  # the ΔU axis scaled to the pair's ΔU after the relaxation
        self._dx_figures: list = []  # (figure, reference span, label) of each ΔX(t) built
        self.channel = self._channel_figure()
        self.dx_linear = self._dx_figure("linear")
        self.du = self._du_figure()
        self._label_axes()

    @cached_property
    def dx_log(self):
        p = self._dx_figure("log")
        self._label_axes()
        self._draw_reference()
        return p

    @cached_property
    def _diagnostics(self):
        errors, steps = self._diagnostics_figures()
        self._label_diagnostics(errors, steps)
        return errors, steps

    @property
    def errors(self):
        return self._diagnostics[0]

    @property
    def steps(self):
        return self._diagnostics[1]

    def _built(self, name: str) -> bool:
        return name in self.__dict__

    # ---- figures -----------------------------------------------------------------------------
    def _channel_figure(self):
        p = figure(x_range=Range1d(-10, 10), y_range=Range1d(-2, 2), frame_width=FRAME_WIDTH,
                   frame_height=200, tools="pan,wheel_zoom,box_zoom,reset,save",
                   title="Channel, in the frame co-moving with the pair", output_backend="canvas")
        self.speed_map = LinearColorMapper(palette=SPEED_PALETTE, low=0.0, high=1.0)
        self.image = ColumnDataSource({"image": [], "x": [], "y": [], "dw": [], "dh": []})
        p.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.image,
                color_mapper=self.speed_map)
        self.colour_bar = ColorBar(color_mapper=self.speed_map, width=10, title="|u|")
        p.add_layout(self.colour_bar, "right")
        z = np.array([[0.0, 1.0], [1.0, 2.0]])
        self.contour = p.contour([0.0, 1.0], [0.0, 1.0], z, levels=[0.5, 1.5],
                                 line_color=LINE_COLOUR, line_width=1.0, line_alpha=0.85)
        self.contour.set_data(contour_data(x=[0.0, 1.0], y=[0.0, 1.0], z=z, levels=[0.5],
                                           want_fill=False))
        self.walls = _channel_base(p)
        self.particles = ColumnDataSource({"xs": [], "ys": [], "color": []})
        p.patches("xs", "ys", source=self.particles, fill_color="color", fill_alpha=0.3,
                  line_color="#3a2a00", line_width=2.0)
        return p

    def _dx_figure(self, axis: str):
        p = figure(height=300, width=440, x_axis_type=axis,
                   tools="pan,wheel_zoom,box_zoom,reset,save", title="Interdistance ΔX(t)")
        p.line("t", "delta_x", source=self.series, line_width=2, color="#1f4e8c")
        p.scatter("t", "delta_x", source=self.now, size=7, color="#d1495b")
        p.scatter("t", "delta_x", source=self.ref_point, size=10, marker="diamond",
                  color="#2a9d3a")
        span = Span(location=0.0, dimension="width", line_dash="dashed", line_color="#2a9d3a",
                    line_width=1.5, visible=False)
        label = Label(x=5, y=5, x_units="screen", y_units="screen", text="", text_font_size="9pt",
                      text_color="#2a7d2a", visible=False)
        p.add_layout(span)
        p.add_layout(label)
        self._dx_figures.append((p, span, label))
        return p

    def _du_figure(self):
        p = figure(height=300, width=440, tools="pan,wheel_zoom,box_zoom,reset,save",
                   title="Relative velocity ΔU against ΔX (> 0: repulsion)")
        p.add_layout(Span(location=0.0, dimension="width", line_color="#555555", line_width=1))
        relax = p.line("delta_x", "du_relax", source=self.series, line_width=1.0,
                       color="#7a3b8f", alpha=0.25, legend_label="initial shape relaxation")
        pair = p.line("delta_x", "du_pair", source=self.series, line_width=1.5, color="#7a3b8f",
                      legend_label="the pair")
        now = p.scatter("delta_x", "delta_u", source=self.now, size=7, color="#d1495b")
        self._du_renderers = (relax, pair, now)
        p.y_range = DataRange1d(renderers=[relax, pair, now])
        p.legend.location = "top_right"
        p.legend.background_fill_alpha = 0.6
        p.legend.label_text_font_size = "8pt"
        return p

    def set_relaxation(self, t: float) -> None:
        """The initial relaxation's duration (τc, ``relaxation_time``) of the scene to come."""
        self._t_relax = float(t)

    def _scaled(self, points: dict) -> dict:
        """``points`` in the displayed units, with ΔU split at the relaxation's end."""
        data = self.scales.series({k: points[k] for k in SERIES})
        early = np.asarray(points["t"], dtype=float) < self._t_relax
        du = np.asarray(data["delta_u"], dtype=float)
        data["du_relax"] = np.where(early, du, np.nan).tolist()
        data["du_pair"] = np.where(early, np.nan, du).tolist()
        return data

    def _range_on_the_pair(self, t) -> None:
        """Once the run is past the relaxation, the pair's ΔU alone sets the ΔU axis."""
        if not self._pair_ranged and len(t) and float(np.max(t)) >= self._t_relax:
            _, pair, now = self._du_renderers
            self.du.y_range.renderers = [pair, now]
            self._pair_ranged = True

    def _diagnostics_figures(self):
        err = figure(height=260, width=440, y_axis_type="log", tools="pan,wheel_zoom,reset,save",
                     title="Relative errors (vs. the initial shape)")
        for name, colour, legend in (("area_err", "#1f77b4", "area"),
                                     ("perimeter_err", "#ff7f0e", "perimeter"),
                                     ("nu_err", "#2ca02c", "ν")):
            err.line("t", name, source=self.series, color=colour, line_width=1.5,
                     legend_label=legend)
        err.legend.location = "bottom_right"
        err.legend.background_fill_alpha = 0.6
        dt = figure(height=260, width=440, y_axis_type="log", tools="pan,wheel_zoom,reset,save",
                    title="Time step Δt")
        dt.line("t", "dt", source=self.series, color="#444444", line_width=1.5)
        return err, dt

    def _label_axes(self) -> None:
        s = self.scales
        self.channel.xaxis.axis_label = f"x1 − x_pair ({s.length}, flow →)"
        self.channel.yaxis.axis_label = f"x2 ({s.length})"
        for p, _, _ in self._dx_figures:
            p.xaxis.axis_label = f"t ({s.time})"
            p.yaxis.axis_label = f"ΔX ({s.length})"
        self.du.xaxis.axis_label = f"ΔX ({s.length})"
        self.du.yaxis.axis_label = f"ΔU ({s.velocity})"
        if self._built("_diagnostics"):
            self._label_diagnostics(*self._diagnostics)
        self.colour_bar.title = f"|u| ({s.velocity})"

    def _label_diagnostics(self, errors, steps) -> None:
        s = self.scales
        for p in (errors, steps):
            p.xaxis.axis_label = f"t ({s.time})"
        steps.yaxis.axis_label = f"Δt ({s.time})"

    # ---- updates (document thread) -----------------------------------------------------------
    def set_reference(self, ref: Reference | None) -> None:
        self._reference = ref
        self._draw_reference()

    def _draw_reference(self) -> None:
        ref, s = self._reference, self.scales
        for _, span, label in self._dx_figures:
            span.visible = label.visible = ref is not None
            if ref is not None:
                span.location = ref.delta_x * s.L
                label.text = ref.text
        if ref is not None and ref.t is not None:
            self.ref_point.data = {"t": [ref.t * s.T], "delta_x": [ref.delta_x * s.L]}
        else:
            self.ref_point.data = {"t": [], "delta_x": []}

    def set_units(self, units: str) -> None:
        """Rescale everything already drawn."""
        self.scales = Scales(units)
        self._label_axes()
        chunks = self._chunks
        full = {k: np.concatenate([c[k] for c in chunks]) if chunks else [] for k in SERIES}
        self.series.data = self._scaled(full)
        self._range_on_the_pair(full["t"])
        self._draw_reference()
        if self._frame is not None:
            self._fit(self._frame)
            self._shapes(self._frame)
            if self._frame.field is not None:
                self._field(self._frame.field)

    def clear(self) -> None:
        self._chunks = []
        self.series.data = _empty_series()
        self.du.y_range.renderers = list(self._du_renderers)
        self._pair_ranged = False
        self.now.data = {"t": [], "delta_x": [], "delta_u": []}

    def apply(self, frame: Frame) -> None:
        """Draw ``frame``: new series points, shapes, and streamlines if it carries a field."""
        if frame.reset:
            self.clear()
        last_field = self._frame.field if self._frame is not None else None
        if frame.field is None and not frame.reset:
            frame.field = last_field  # kept for a rescale; not redrawn
        self._frame = frame
        if frame.points and len(frame.points["t"]):
            self._chunks.append(frame.points)
            self.series.stream(self._scaled(frame.points))
            self._range_on_the_pair(frame.points["t"])
        s = self.scales
        st = frame.stats
        if st and math.isfinite(st.get("delta_x", math.nan)):
            du = st.get("delta_u", math.nan)
            self.now.data = {"t": [frame.t * s.T], "delta_x": [st["delta_x"] * s.L],
                             "delta_u": [du * s.L / s.T if math.isfinite(du) else 0.0]}
        if frame.reset or frame.W != self._W or frame.window != self._window or (
                frame.half_height != self._half):
            self._fit(frame)
        self._shapes(frame)
        if frame.field is not None and frame.field is not last_field:
            self._field(frame.field)
        elif frame.reset:
            self.hide_field()

    def hide_field(self) -> None:
        self.image.data = {"image": [], "x": [], "y": [], "dw": [], "dh": []}
        z = np.array([[0.0, 1.0], [1.0, 2.0]])
        self.contour.set_data(contour_data(x=[0.0, 1.0], y=[0.0, 1.0], z=z, levels=[0.5],
                                           want_fill=False))

    def _fit(self, frame: Frame) -> None:
        self._W, self._window, self._half = frame.W, frame.window, frame.half_height
        fit_channel(self.channel, self.walls, frame, self.scales.L, FRAME_WIDTH, 80)

    def _shapes(self, frame: Frame) -> None:
        n = len(frame.contours)
        self.particles.data = dict(
            shapes_data(frame, self.scales.L),
            color=[PARTICLE_COLOURS[i % len(PARTICLE_COLOURS)] for i in range(n)])

    def _field(self, f: streamlines.Field) -> None:
        s = self.scales
        # ψ scales as length × velocity; levels scale with it, the lines do not move
        k = s.L * s.L / s.T
        flow = f.flow
        data = contour_data(x=flow.x1 * s.L, y=flow.x2 * s.L, z=flow.psi * k,
                            levels=f.levels * k, want_fill=False, want_line=True)
        self.contour.set_data(data)
        y, speed = streamlines.uniform_rows(flow)
        speed = speed * (s.L / s.T)
        self.speed_map.update(low=0.0, high=float(np.percentile(speed, 98)) or 1.0)
        x1 = flow.x1
        self.image.data = {"image": [speed], "x": [x1[0] * s.L], "y": [y[0] * s.L],
                           "dw": [(x1[-1] - x1[0]) * s.L], "dh": [(y[-1] - y[0]) * s.L]}


def fit_channel(p, walls: ColumnDataSource, frame: Frame, L: float, width: int,
                min_height: int) -> None:
    """``p``'s ranges on the frame's channel (lengths times ``L``), its walls, and a frame height
    that keeps the axes' scales equal at ``width`` pixels (at least ``min_height``)."""
    bounded = not is_unbounded(frame.W)
    h = frame.half_height
    t = WALL_DRAWN * 2 * h if bounded else 0.0
    x_lo, x_hi = frame.window[0] * L, frame.window[1] * L
    y_lo, y_hi = (-h - t) * L, (h + t) * L
    p.x_range.update(start=x_lo, end=x_hi)
    p.y_range.update(start=y_lo, end=y_hi)
    p.frame_height = max(int(round(width * (y_hi - y_lo) / (x_hi - x_lo))), min_height)
    if bounded:
        walls.data = {"left": [x_lo, x_lo], "right": [x_hi, x_hi],
                      "bottom": [y_lo, h * L], "top": [-h * L, y_hi]}
    else:
        walls.data = {"left": [], "right": [], "bottom": [], "top": []}


def shapes_data(frame: Frame, L: float) -> dict:
    """The particles' outlines of ``frame`` for a ``patches`` glyph (lengths times ``L``)."""
    return {"xs": [(c[:, 0] * L).tolist() for c in frame.contours],
            "ys": [(c[:, 1] * L).tolist() for c in frame.contours]}


def _channel_base(p) -> ColumnDataSource:
    """Hatched grey walls on ``p`` (filled by :func:`fit_channel`); -> their data source."""
    walls = ColumnDataSource({"left": [], "right": [], "bottom": [], "top": []})
    p.quad(source=walls, fill_color="#9a9a9a", hatch_pattern="/", hatch_color="#5a5a5a",
           line_color="#303030")
    p.grid.visible = False
    return walls


STRIP_WIDTH = 560
"""Pixels across a compared run's channel: small enough to stack three under the page's own."""


class ChannelStrip:
    """A compared run's channel, stacked under the page's: its walls and its particles in the
    run's colour, in the frame co-moving with its pair, without streamlines (a compared run
    computes none: its time goes to its steps)."""

    def __init__(self, title: str, colour: str):
        self.figure = figure(x_range=Range1d(-10, 10), y_range=Range1d(-2, 2),
                             frame_width=STRIP_WIDTH, frame_height=60, toolbar_location=None,
                             title=title, output_backend="canvas")
        self.walls = _channel_base(self.figure)
        self.particles = ColumnDataSource({"xs": [], "ys": []})
        self.figure.patches("xs", "ys", source=self.particles, fill_color=colour,
                            fill_alpha=0.35, line_color=colour, line_width=1.5)
        self._fitted: tuple | None = None

    def apply(self, frame: Frame, L: float) -> None:
        key = (frame.W, frame.window, frame.half_height, L)
        if key != self._fitted:
            self._fitted = key
            fit_channel(self.figure, self.walls, frame, L, STRIP_WIDTH, 30)
        self.particles.data = shapes_data(frame, L)
