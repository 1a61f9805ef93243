"""A preview of the kernels in the browser: one particle in the channel and its induced streamlines.

``pairflow serve`` shows the explorer (:mod:`app.explorer`); this static page remains as the
smallest check of the kernels and the stream function it shares with the explorer. The flow is computed with the
project's own layers: :class:`solver.curve.Curve` for the contour and its force density,
:func:`solver.potentials.induced_velocity` for the velocity it induces on a grid (with the channel
Green's function), and the stream function ψ (``u1 = ∂ψ/∂x2``) integrated across the channel, whose
iso-lines are exactly the streamlines.

The computation is in plain functions (:func:`membrane_force`, :func:`induced_stream_function`,
:func:`stream_levels`); :class:`PreviewModel` holds the parameters and :class:`PreviewView` only
moves fresh results into the Bokeh sources when they change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import panel as pn
import param
from bokeh.models import ColumnDataSource, Range1d
from bokeh.palettes import interp_palette
from bokeh.plotting import figure
from bokeh.plotting.contour import contour_data

from pairflow.app.explorer import streamlines
from pairflow.solver.curve import Curve

REDUCED_AREA = 0.65  # the paper's vesicles (physics.md)
GRID_X1 = 120  # samples along the channel
GRID_X2 = 81  # samples across it, walls included: ψ is integrated along these
N_LEVELS = 12  # streamlines per sign of ψ
FRAME_WIDTH = 900  # px; the height follows from the aspect ratio so that the axes are equal
WALL_DRAWN = 0.08  # drawn thickness of each wall, in units of W


@dataclass(frozen=True)
class InducedFlow:
    """The induced flow of one particle on a grid of the channel.

    ``psi[j, i]`` is the stream function at ``(x1[i], x2[j])``; ``wall_flux`` is ψ on the top
    wall relative to max |ψ|, which vanishes for an exact kernel (a force-free particle drives no
    net flux along the channel) and so measures the quadrature and integration error.
    """

    curve: Curve
    W: float
    x1: np.ndarray
    x2: np.ndarray
    psi: np.ndarray
    wall_flux: float
    seconds: float


def membrane_force(curve: Curve, particle: str) -> np.ndarray:
    """Force density (N, 2) on ``curve``: a drop's ``−c n``, or a vesicle's bending force.

    The vesicle's is ``(c_ss + c³/2) n`` with zero tension: the part of physics.md's vesicle force
    that the shape alone fixes (the tension comes from the inextensibility solve, not done here).
    """
    c = curve.curvature
    if particle == "drop":
        magnitude = -c
    elif particle == "vesicle":
        magnitude = curve.d_ds(curve.d_ds(c)) + 0.5 * c**3
    else:
        raise ValueError(f"particle must be 'drop' or 'vesicle', got {particle!r}")
    return magnitude[:, None] * curve.normal


def channel_half_length(curve: Curve, W: float) -> float:
    """Half the length of channel to show: 1.5 W (the induced flow decays over ≈ W), at least
    2.5 times the particle's half-length."""
    half_extent = float(np.max(np.abs(curve.nodes[:, 0] - curve.centroid[0])))
    return max(1.5 * W, 2.5 * half_extent)


def cross_channel_grid(curve: Curve, W: float, n: int = GRID_X2) -> np.ndarray:
    """``n`` x2 samples from wall to wall, dense across the particle
    (:func:`app.explorer.streamlines.cross_channel_grid`)."""
    return streamlines.cross_channel_grid(curve.nodes, -0.5 * W, 0.5 * W, n)


def induced_stream_function(
    curve: Curve, force: np.ndarray, W: float, nx1: int = GRID_X1, nx2: int = GRID_X2
) -> InducedFlow:
    """Stream function of the flow that ``force`` on ``curve`` induces between walls at ±W/2
    (the explorer's :func:`app.explorer.streamlines.flow_field`, induced mode)."""
    L = channel_half_length(curve, W)
    x0 = float(curve.centroid[0])
    f = streamlines.flow_field([curve], [force], W, 0.0, W, "induced", (x0 - L, x0 + L),
                               (nx1, nx2))
    return InducedFlow(curve, float(W), f.x1, f.x2, f.psi, f.wall_flux, f.seconds)


def stream_levels(psi: np.ndarray, n: int = N_LEVELS) -> np.ndarray:
    """``2n + 2`` increasing levels: the explorer's ``2n`` (equal flux, symmetric, none at 0)
    and two just beyond max |ψ|, so that the filled bands cover the whole field."""
    m = float(np.max(np.abs(psi))) or 1.0
    return np.concatenate(([-1.001 * m], streamlines.stream_levels(psi, n), [1.001 * m]))


class PreviewModel(param.Parameterized):
    """The scene of the preview: one particle centred in a channel."""

    W = param.Number(default=6.0, bounds=(2.0, 20.0), step=0.5, doc="channel width (units of R)")
    N = param.Integer(default=64, bounds=(16, 256), step=8, doc="nodes on the contour")
    particle = param.Selector(
        default="drop", objects=["drop", "vesicle"], doc="force density on the contour"
    )

    def curve(self) -> Curve:
        """The particle: the ellipse of reduced area 0.65 and area π, centred at the origin."""
        return Curve.ellipse_with_reduced_area(REDUCED_AREA, self.N)

    def flow(self) -> InducedFlow:
        """The induced flow of the current scene."""
        curve = self.curve()
        return induced_stream_function(curve, membrane_force(curve, self.particle), self.W)


def _wall_data(W: float, L: float, x0: float) -> dict:
    t = WALL_DRAWN * W
    return {
        "left": [x0 - L, x0 - L],
        "right": [x0 + L, x0 + L],
        "bottom": [-0.5 * W - t, 0.5 * W],
        "top": [-0.5 * W, 0.5 * W + t],
    }


def _particle_data(curve: Curve) -> dict:
    return {"x": curve.nodes[:, 0], "y": curve.nodes[:, 1]}


class PreviewView(pn.viewable.Viewer):
    """The figure (walls, particle, streamlines) and a note, redrawn when the model changes."""

    model = param.ClassSelector(class_=PreviewModel)

    def __init__(self, **params):
        super().__init__(**params)
        if self.model is None:
            self.model = PreviewModel()
        flow = self.model.flow()
        self.figure = self._make_figure(flow)
        self.note = pn.pane.Markdown(self._note(flow), sizing_mode="stretch_width")
        self.model.param.watch(self._redraw, ["W", "N", "particle"])

    def _make_figure(self, flow: InducedFlow):
        x_range, y_range = Range1d(), Range1d()
        p = figure(
            x_range=x_range,
            y_range=y_range,
            frame_width=FRAME_WIDTH,
            x_axis_label="x1 / R (flow direction)",
            y_axis_label="x2 / R",
            tools="pan,wheel_zoom,box_zoom,reset,save",
            title="Induced streamlines (iso-lines of ψ)",
        )
        levels = stream_levels(flow.psi)
        bands = len(levels) - 1
        self.contour = p.contour(
            flow.x1,
            flow.x2,
            flow.psi,
            levels=levels,
            fill_color=interp_palette(("#5b8cc8", "#ffffff", "#d0645a"), bands),
            fill_alpha=0.35,
            # one colour per level: the sense of rotation reads off the colour
            line_color=["#1f4e8c" if v < 0 else "#9c2f25" for v in levels],
            line_width=1.2,
        )
        self.walls = ColumnDataSource(_wall_data(flow.W, 1.0, 0.0))
        p.quad(
            source=self.walls,
            fill_color="#9a9a9a",
            hatch_pattern="/",
            hatch_color="#5a5a5a",
            line_color="#303030",
        )
        self.particle = ColumnDataSource(_particle_data(flow.curve))
        p.patch(
            "x", "y", source=self.particle, fill_color="#e8c35a", fill_alpha=0.3,
            line_color="#5a4300", line_width=2.5,
        )
        p.grid.visible = False
        self._fit(p, flow)
        return p

    def _fit(self, p, flow: InducedFlow) -> None:
        """Ranges on the channel, and a frame height that keeps the axes' scales equal."""
        x_lo, x_hi = float(flow.x1[0]), float(flow.x1[-1])
        t = WALL_DRAWN * flow.W
        y_lo, y_hi = -0.5 * flow.W - t, 0.5 * flow.W + t
        p.x_range.update(start=x_lo, end=x_hi)
        p.y_range.update(start=y_lo, end=y_hi)
        p.frame_height = int(round(FRAME_WIDTH * (y_hi - y_lo) / (x_hi - x_lo)))
        L = 0.5 * (x_hi - x_lo)
        self.walls.data = _wall_data(flow.W, L, 0.5 * (x_lo + x_hi))

    def _note(self, flow: InducedFlow) -> str:
        force = "f = −c n (line tension 1)" if self.model.particle == "drop" else (
            "f = (c_ss + c³/2) n (bending, zero tension)"
        )
        return (
            "**Preview of the kernels** — not yet the explorer. One "
            f"{self.model.particle} (ellipse of reduced area {REDUCED_AREA}, N = {flow.curve.N} "
            f"nodes) centred between walls at x2 = ±{0.5 * flow.W:g}, with {force}. Lines are "
            "iso-lines of the stream function ψ of the velocity it induces "
            "(`solver.potentials.induced_velocity`, channel Green's function), integrated across "
            "the channel from the bottom wall; equal flux between neighbouring lines, blue and red "
            "for opposite senses of rotation.\n\n"
            f"Grid {len(flow.x1)} × {len(flow.x2)}, computed in {flow.seconds:.2f} s; net flux "
            f"check |ψ(top wall)| / max|ψ| = {flow.wall_flux:.1e} (0 for an exact kernel)."
        )

    def _redraw(self, *events) -> None:
        flow = self.model.flow()
        levels = stream_levels(flow.psi)
        data = contour_data(x=flow.x1, y=flow.x2, z=flow.psi, levels=levels)
        # one websocket message for the whole redraw
        with pn.io.hold():
            self.contour.set_data(data)
            self.particle.data = _particle_data(flow.curve)
            self._fit(self.figure, flow)
            self.note.object = self._note(flow)

    def __panel__(self):
        return pn.pane.Bokeh(self.figure)


def create_app(model: PreviewModel | None = None) -> pn.viewable.Viewable:
    """The preview page: a note, the model's controls and the figure (what ``pairflow serve``
    shows)."""
    model = PreviewModel() if model is None else model
    view = PreviewView(model=model)
    controls = pn.Param(
        model,
        parameters=["W", "N", "particle"],
        widgets={
            # a compute takes about a second: recompute on release, not on every drag step
            "W": {"type": pn.widgets.FloatSlider, "throttled": True},
            "N": {"type": pn.widgets.IntSlider, "throttled": True},
            "particle": {"type": pn.widgets.RadioButtonGroup},
        },
        show_name=False,
        width=280,
    )
    return pn.Column(
        "# pairflow",
        view.note,
        pn.Row(controls, view),
        sizing_mode="stretch_width",
    )
