"""The paper's figures that our solver computes, regenerated as PNGs in ``docs/figures/`` with a
caption file that compares each with the paper's numbers (issue 16).

    python benchmarks/figures.py [--quick] [--out docs/figures]

Each figure is a Bokeh figure rendered by Debian's chromium through Playwright (the browser
tests' setup; no other plotting library is installed), from runs made here or from the shipped
phase diagrams (``static/``):

- ``phase_diagram_vesicles_Ca10.png`` (paper Figs. 14, 16 (c)): the stationary ΔX against W,
  stable solid, unstable dashed, the fold, and the paper's numbers as diamonds;
- ``phase_diagram_vesicles_Ca10_Ca100.png`` (Fig. 16 (a, b)): the Ca = 10 and Ca = 100
  diagrams together;
- ``phase_diagram_drops_Ca0.3.png`` (Fig. 19): the same for drops;
- ``dx_t_W20.png`` (Fig. 3): ΔX(t) at W = 20 from ΔX_init = 4, 6 and 8 (100 τc each);
- ``dx_t_W3.png`` (Fig. 8): ΔX(t) at W = 3 (1000 τc, log t) of parachutes from ΔX_init = 3.9
  and 6 (a) and of ellipses and parachutes from 3.9 (b); ``--quick``: 400 τc;
- ``dx_t_W13.png`` (Fig. 12): ΔX(t) at W = 13 from ΔX_init = 10 to 25 000 τc (left; ~9 min;
  ``--quick``: 2500 τc) and from 2.2, 7, 7.5 and 7.75 to 300 τc (right; 7.5 and 7.75 open
  here, where the paper's close);
- ``dx_t_W15.25_W6.png`` (Fig. 15 (a, b, c)): ΔX(t) at W = 15.25 (150 τc) and W = 6 (7000 τc,
  log t) from ΔX_init = 10, and at W = 15.25 from ellipses and from parachutes; ``--quick``
  stops W = 6 at 700 τc;
- ``du_dx_W18_W3.png`` (Figs. 5, 6 and 10): ΔU(ΔX) of held pairs at W = 18 and W = 3, each
  whole and zoomed, stable zeros filled, unstable open, the paper's ΔX as diamonds;
- ``du_dx_W13.png`` (Fig. 13 (a)-(c)): ΔU/max|ΔU| at W = 13 in three successive zooms, so that
  its three zeros show; both ΔU figures plot the shipped diagram's held samples (no run);
- ``flow_W6_W3.png`` (Fig. 9): the co-moving and induced fields (streamlines over |u|) of a
  pair run 30 τc from our stationary ΔX at W = 6 and W = 3 (``--quick``: 10 τc);
- ``flow_W20_W13.png`` (Fig. 4): the induced and co-moving fields of the W = 20 pair (the
  ΔX_init = 4 run above) and the co-moving flow between the cells at W = 20 (no bolus) and at
  W = 13 on the short branch (a bolus; the ΔX_init = 2.2 run of ``dx_t_W13.png``);
- ``flow_drops_vesicles_W20_W13.png`` (Fig. 18): the co-moving fields of those vesicle pairs
  and of drop pairs (Ca = 0.3, 100 τc from ΔX_init = 4; ``--quick``: 30 τc) at W = 20 and 13,
  the particles see-through (the drops' inner vortices);
- ``explorer.png``: the explorer's page after 25 s of its default scene.

Figures are numbered as the paper prints them (``solver/paper.py``). Draft accuracy (N = 64,
tol 1e-3) throughout, as the explorer's default; ~20 min here (``--quick``: ~6 min). The
figures (not the screenshot) are copied to ``static/figures/``, which the explorer's tour
shows.
"""
from __future__ import annotations

import argparse
import functools
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from bokeh.embed import file_html
from bokeh.layouts import gridplot
from bokeh.models import BasicTickFormatter, BoxAnnotation, LinearColorMapper, Range1d, Span
from bokeh.palettes import interp_palette
from bokeh.plotting import figure
from bokeh.resources import INLINE

from pairflow.app.explorer import streamlines
from pairflow.app.explorer.compare import preset_scenes
from pairflow.app.explorer.frames import fit_window
from pairflow.solver import paper
from pairflow.solver.branches import WidthScan
from pairflow.solver.flowfield import pair_velocity
from pairflow.solver.phase_diagram import PhaseDiagram
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
DRAFT = dict(N=64, tol=1e-3)
COLOURS = ("#1f4e8c", "#e07b00", "#2a9d3a", "#b03a2e")
PAPER_GREEN = "#2a9d3a"
STATIC_DIAGRAM = ROOT / "static" / "phase_diagram_vesicle_Ca10.json"
NEWTON = ROOT / "benchmarks" / "results" / "steady.json"
SPEED = interp_palette(("#ffffff", "#fbe3c8", "#f4a582", "#d6604d"), 256)  # the explorer's
PARTICLE = "#4a90c2"


def run(scene: Scene, T: float) -> tuple[list[float], list[float], float, Simulation]:
    """t and ΔX of a run of ``scene`` to ``T``, its wall time, and the run (its last state)."""
    sim = Simulation(scene)
    w = time.perf_counter()
    assert sim.advance(T), sim.stopped
    h = sim.history
    return list(h.column("t")), list(h.column("delta_x")), time.perf_counter() - w, sim


def diagram_figure(path: Path, title: str, marks: list[tuple[float, float, str]]):
    d = json.loads(path.read_text())
    p = figure(width=760, height=440, title=title, x_axis_label="W (R)",
               y_axis_label="stationary ΔX (R)", toolbar_location=None)
    diagram_lines(p, d)
    if marks:
        p.scatter([m[0] for m in marks], [m[1] for m in marks], marker="diamond", size=12,
                  color="#2a9d3a", legend_label="the paper's numbers")
    p.legend.location = "top_left"
    return p, d


def diagram_lines(p, d: dict, colours: tuple[str, str] = ("#1f4e8c", "#b03a2e"),
                  tag: str = "ours") -> None:
    """The branches of the diagram ``d`` (a shipped ``static/phase_diagram_*.json``) on ``p``:
    stable ones solid in ``colours[0]``, unstable dashed in ``colours[1]``, folds as stars;
    ``tag`` names the diagram in the legend."""
    for b in d["branches"]:
        pts = sorted(b["points"], key=lambda q: q["W"])
        p.line([q["W"] for q in pts], [q["delta_x"] for q in pts], line_width=2,
               color=colours[0] if b["stable"] else colours[1],
               line_dash="solid" if b["stable"] else "dashed",
               legend_label=f"stable ({tag})" if b["stable"] else f"unstable ({tag})")
    for f in d["folds"]:
        p.scatter([f["W"]], [f["delta_x"]], marker="star", size=16, color=colours[0],
                  line_color="#222222", legend_label=f"fold W = {f['W']:.2f} ({tag})")


def diagram_ca(paths: dict[float, Path]):
    """Paper Fig. 16 (a, b): the stationary ΔX against W of the Ca = 10 and Ca = 100 vesicle
    diagrams together (both shipped; no run)."""
    p = figure(width=760, height=460, x_axis_label="W (R)", y_axis_label="stationary ΔX (R)",
               title="Vesicles, Ca = 10 and Ca = 100: stationary interdistances (paper Fig. 16 "
                     "a, b)", toolbar_location=None)
    shades = ((COLOURS[0], COLOURS[3]), (COLOURS[1], "#7a3fa0"))
    ds = {}
    for (ca, path), colours in zip(paths.items(), shades, strict=True):
        ds[ca] = json.loads(path.read_text())
        diagram_lines(p, ds[ca], colours, f"Ca = {ca:g}")
    p.legend.location = "top_left"
    p.legend.label_text_font_size = "9pt"
    return p, ds


def dx_figure(title: str, runs: list[tuple[str, list[float], list[float]]], log: bool = False,
              lines: tuple[tuple, ...] = (), width: int = 760, legend: str = "center_left"):
    """ΔX(t) of ``runs`` (label, t, ΔX), log t if ``log``; ``lines``: (ΔX, label) dashed green
    (the paper's), or (ΔX, label, colour)."""
    p = figure(width=width, height=400, title=title, x_axis_label="t (τc)",
               y_axis_label="ΔX (R)", x_axis_type="log" if log else "linear",
               toolbar_location=None)
    span = [np.inf, -np.inf]
    for i, (label, t, dx) in enumerate(runs):
        if log:
            t, dx = zip(*[(a, b) for a, b in zip(t, dx, strict=True) if a > 0], strict=True)
        p.line(list(t), list(dx), line_width=2, color=COLOURS[i % 4], legend_label=label)
        span = [min(span[0], t[0]), max(span[1], t[-1])]
    for y, label, *colour in lines:  # over the runs' times: in the legend and the y range
        p.line(span, [y, y], line_dash="dashed", line_width=1.5,
               line_color=colour[0] if colour else PAPER_GREEN, legend_label=label)
    p.legend.location = legend
    p.legend.label_text_font_size = "9pt"
    return p


def at(t: list[float], dx: list[float], when: float) -> float:
    """ΔX at ``when`` (τc), interpolated in a run's history."""
    return float(np.interp(when, t, dx))


def run_all(scenes: dict[str, Scene], T: float) -> dict[str, tuple[list, list, float, Simulation]]:
    """:func:`run` of each scene to ``T``, by label."""
    return {label: run(sc, T) for label, sc in scenes.items()}


def shapes_preset(name: str) -> tuple[Scene, Scene]:
    """The (ellipses, parachutes) scenes of the explorer's comparison ``name``
    (``compare.COMPARE_PRESETS``: the parachutes are ``static/parachutes.json``'s)."""
    (ell, _), (par, _) = preset_scenes(name)
    return ell, par


ZERO_GREY = "#666666"


def zero_lines(W: float) -> tuple[tuple[float, str, str], ...]:
    """Our held-pair scan's stationary ΔX at ``W`` as reference lines (grey)."""
    return tuple((z.delta_x, f"ours, {'stable' if z.stable else 'unstable'}: "
                  f"{z.delta_x:.2f}", ZERO_GREY) for z in held_scans()[W].zeros)


def dx_w3(T: float):
    """Paper Fig. 8: ΔX(t) at W = 3 of parachutes from ΔX_init = 3.9 and 6 (a: the paper's
    "pair of parachute-like vesicles"), and of ellipses and parachutes from 3.9 (b)."""
    ell, par = shapes_preset("W = 3 from ellipses and from parachutes")
    res = run_all({"parachutes, ΔX_init = 3.9": par,
                   "parachutes, ΔX_init = 6": par.replace(dx0=6.0),
                   "ellipses, ΔX_init = 3.9": ell}, T)
    R = paper.REPORTED
    lines = ((R["W=3"].value, "paper: ≈ 5"),) + zero_lines(3.0)[:1]

    def series(label):
        t, dx = res[label][:2]
        return (f"{label}: ΔX({T:g}) = {dx[-1]:.3f}", t, dx)
    pa = dx_figure("(a) W = 3, Ca = 10: parachutes from two starts (paper Fig. 8 a)",
                   [series(k) for k in list(res)[:2]], log=True, lines=lines, width=640,
                   legend="center_left")
    pb = dx_figure("(b) W = 3: ellipses and parachutes from 3.9 (paper Fig. 8 b)",
                   [series(k) for k in (list(res)[2], list(res)[0])], log=True, lines=lines,
                   width=640, legend="center_left")
    return gridplot([[pa, pb]], toolbar_location=None), res


def dx_w13(T_long: float, T_short: float):
    """Paper Fig. 12: ΔX(t) at W = 13 from ΔX_init = 10 to ``T_long`` (left: the long branch)
    and from 2.2 (the paper's, contours across the flow), 7.0, 7.5 and 7.75 (ellipses) to
    ``T_short`` (right), over our zeros (grey) and the paper's numbers (green)."""
    presets = paper.presets()
    long = Scene.from_dict({**presets["W=13 long branch"].to_dict(), **DRAFT, "output_dt": 5.0})
    short = Scene.from_dict({**presets["W=13 short branch"].to_dict(), **DRAFT})
    R = paper.REPORTED
    zeros = zero_lines(13.0)
    res_long = run(long, T_long)
    res = run_all({"ΔX_init = 2.2 (across)": short} | {
        f"ΔX_init = {x:g}": Scene(kind="vesicle", W=13.0, Ca=10.0, dx0=x, **DRAFT)
        for x in (7.0, 7.5, 7.75)}, T_short)
    t, dx = res_long[:2]
    pl = dx_figure("(left) W = 13, Ca = 10, ΔX_init = 10 (paper Fig. 12 left)",
                   [(f"ΔX({T_long:g}) = {dx[-1]:.2f}", t, dx)], log=True, width=640,
                   legend="top_left",
                   lines=((R["W=13 long branch"].value, "paper: ≈ 23"), zeros[-1]))
    pr = dx_figure("(right) W = 13: ΔX_init = 2.2, 7, 7.5, 7.75 (paper Fig. 12 right)",
                   [(f"{k}: ΔX({T_short:g}) = {v[1][-1]:.2f}", v[0], v[1])
                    for k, v in res.items()], log=True, width=640, legend="center",
                   lines=((R["W=13 short branch"].value, "paper: ≈ 3.4"),) + zeros[:2])
    return gridplot([[pl, pr]], toolbar_location=None), res_long, res


# --- ΔU(ΔX) of held pairs (paper Figs. 5, 10, 13) ----------------------------------------------


@functools.cache
def held_scans() -> dict[float, WidthScan]:
    """The held-relaxation ΔU(ΔX) scans of the shipped Ca = 10 vesicle diagram, by W: the samples
    the diagram's zeros were found from, so the figure and the diagram cannot disagree."""
    d = PhaseDiagram.from_json(STATIC_DIAGRAM.read_text())
    return {float(s.W): s for s in d.scans if s.W is not None}


def newton_zeros(W: float) -> list[tuple[float, bool]]:
    """(ΔX, stable) of the held Newton solves' stationary pairs at ``W`` (``steady.json``), the
    independent check of the relaxation scan's zeros; empty where continuation has no point."""
    pts = json.loads(NEWTON.read_text())["points"]
    return sorted((p["delta_x"], bool(p["stable"])) for p in pts if p["W"] == W)


def du_panel(scan: WidthScan, title: str, scale: float = 1.0, x_range=None, y_range=None,
             paper_dx: tuple[float, ...] = (), bracket: tuple[float, float] | None = None,
             legend: str | None = None):
    """One panel of ΔU(ΔX)/``scale``: the held samples (open squares: not settled within the
    scan's relaxation time, with their drift bound as a bar), the zeros on ΔU = 0 (stable
    filled, unstable open, with their error bars) and the paper's stationary ΔX (green diamonds;
    ``bracket``: a range the paper gives instead of a number); ``legend``: where, if any."""
    ranges = {k: Range1d(*v) for k, v in (("x_range", x_range), ("y_range", y_range)) if v}
    p = figure(width=560, height=300, title=title, x_axis_label="ΔX (R)", toolbar_location=None,
               y_axis_label="ΔU (R/τc)" if scale == 1.0 else "ΔU / max |ΔU|", **ranges)
    p.add_layout(Span(location=0.0, dimension="width", line_color="#888888", line_width=1))
    if bracket is not None:
        p.add_layout(BoxAnnotation(left=bracket[0], right=bracket[1], fill_color=PAPER_GREEN,
                                   fill_alpha=0.15, line_color=None))
    xs = np.array([s.delta_x for s in scan.samples])
    us = np.array([s.delta_u for s in scan.samples]) / scale
    err = np.array([s.error if np.isfinite(s.error) else 0.0 for s in scan.samples]) / scale
    done = np.array([s.settled for s in scan.samples])

    def lab(text: str) -> dict:
        return {"legend_label": text} if legend else {}
    p.line(xs, us, color=COLOURS[0], line_width=2)
    p.segment(xs, us - err, xs, us + err, color=COLOURS[0], line_width=1)
    p.scatter(xs[done], us[done], size=5, color=COLOURS[0],
              **lab("held sample"))
    if not done.all():
        p.scatter(xs[~done], us[~done], marker="square", size=6, fill_color="white",
                  line_color=COLOURS[0], **lab("not settled"))
    if paper_dx:  # under the zeros: ours and the paper's often coincide
        p.scatter(list(paper_dx), [0.0] * len(paper_dx), marker="diamond", size=13,
                  fill_color=PAPER_GREEN, fill_alpha=0.6, line_color=PAPER_GREEN,
                  **lab("the paper"))
    for stable in (True, False):
        zs = [z for z in scan.zeros if z.stable == stable]
        p.segment([z.delta_x - z.error for z in zs], 0.0, [z.delta_x + z.error for z in zs], 0.0,
                  color="#111111", line_width=3)
        p.scatter([z.delta_x for z in zs], [0.0] * len(zs), size=11, line_color="#111111",
                  line_width=2, fill_color="#111111" if stable else "white",
                  **lab("stable zero" if stable else "unstable zero"))
    if y_range and max(map(abs, y_range)) < 1e-3:  # the default prints 2.000e−4
        p.yaxis.formatter = BasicTickFormatter(precision=1)
    if legend:
        p.legend.location = legend
        p.legend.label_text_font_size = "9pt"
    return p


def zeros_text(scan: WidthScan) -> str:
    """The scan's zeros as caption text: ΔX ± bar, stability and pair rate."""
    return "; ".join(f"{z.delta_x:.3f} ± {z.error:.3f} ({'stable' if z.stable else 'unstable'}, "
                     f"dΔU/dΔX = {z.slope:.1e}/τc)" for z in scan.zeros)


def newton_text(W: float) -> str:
    return ", ".join(f"{x:.3f} ({'s' if s else 'u'})" for x, s in newton_zeros(W)) or "none"


def du_weak_strong(scans: dict[float, WidthScan]):
    """ΔU(ΔX) at W = 18 (paper Figs. 5, 6) and W = 3 (Fig. 10), each whole and zoomed on its
    small-|ΔU| part: the far zeros at W = 18, the attraction at W = 3 (a thousand times weaker
    than at W = 18: the walls' screening)."""
    s18, s3 = scans[18.0], scans[3.0]
    r = paper.REPORTED
    panels = [
        du_panel(s18, "W = 18, Ca = 10 (paper Figs. 5, 6)", legend="bottom_right"),
        du_panel(s18, "W = 18, zoom: the far zeros", x_range=(12.0, 44.0),
                 y_range=(-3e-4, 3e-4)),
        du_panel(s3, "W = 3, Ca = 10 (paper Fig. 10)", paper_dx=(r["W=3"].value,),
                 legend="top_right"),
        du_panel(s3, "W = 3, zoom: the attraction", paper_dx=(r["W=3"].value,),
                 x_range=(4.5, 10.2), y_range=(-1.5e-4, 2.5e-4)),
    ]
    return gridplot([panels[:2], panels[2:]], toolbar_location=None)


def du_w13(scans: dict[float, WidthScan]):
    """ΔU(ΔX)/max|ΔU| at W = 13 in three successive zooms (paper Fig. 13 a–c): point 1 (short
    branch), 2 (unstable) and 3 (long branch, where |ΔU| is ~1e-5 of its maximum)."""
    s = scans[13.0]
    r = paper.REPORTED
    marks = dict(paper_dx=(r["W=13 short branch"].value, r["W=13 long branch"].value),
                 bracket=r["W=13 unstable"].bracket)
    scale = max(abs(q.delta_u) for q in s.samples)
    panels = [
        du_panel(s, "W = 13, Ca = 10 (paper Fig. 13 a)", scale, legend="top_right", **marks),
        du_panel(s, "(b) zoom: points 1 and 2", scale, y_range=(-0.06, 0.06), **marks),
        du_panel(s, "(c) zoom: point 3", scale, x_range=(17.0, 32.0), y_range=(-1.2e-5, 2e-5),
                 **marks),
    ]
    return gridplot([[q] for q in panels], toolbar_location=None), scale


# --- flow fields of settled pairs (paper Figs. 4, 9) -------------------------------------------


def settle(W: float, dx0: float, T: float) -> Simulation:
    """A Ca = 10 vesicle pair at ``W`` run from ``dx0`` (near its stationary ΔX) for ``T`` τc:
    long enough for the shapes to settle (parachutes form in a few τc)."""
    _, _, _, sim = run(Scene(kind="vesicle", W=W, Ca=10.0, dx0=dx0, **DRAFT), T)
    return sim


def field_panel(sim: Simulation, mode: str, title: str, x_range=None, y_half: float | None = None,
                frame_width: int = 520, inside: bool = False):
    """The ``mode`` field (``solver.flowfield``: "induced" or "co-moving") of ``sim``'s last
    state: |u| as an image, ψ's iso-lines (the streamlines, with the explorer's levels), the
    particles and the walls, in the co-moving frame, at equal aspect. ``x_range`` and
    ``y_half`` zoom (the field is then computed on the zoomed window, not resampled);
    ``inside``: the particles drawn see-through, with iso-lines spanning ψ over each particle
    (a drop's inner vortices)."""
    st, W = sim.state, float(sim.scene.W)
    nodes = np.concatenate([c.nodes for c in st.curves])
    window = x_range or fit_window(nodes, W, None)
    forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers, strict=True)]
    f = streamlines.compute(st.curves, forces, sim.greens, sim.scene.Ca, mode, window, fine=True,
                            U_pair=pair_velocity(sim.history))
    flow = f.flow
    levels = f.levels if x_range is None else np.union1d(f.levels, gap_levels(flow, st.curves))
    if inside:
        levels = np.union1d(levels, np.concatenate([
            box_levels(flow, c.nodes[:, 0].min(), c.nodes[:, 0].max(),
                       float(np.abs(c.nodes[:, 1]).max())) for c in st.curves]))
    h = y_half or 0.5 * W
    p = figure(title=title, frame_width=frame_width,
               frame_height=int(frame_width * 2 * h / (window[1] - window[0])),
               x_range=Range1d(*window), y_range=Range1d(-h, h), toolbar_location=None,
               x_axis_label="x1 − x_pair (R)", y_axis_label="x2 (R)")
    y, speed = streamlines.uniform_rows(flow)
    p.image(image=[speed], x=window[0], y=y[0], dw=window[1] - window[0], dh=y[-1] - y[0],
            color_mapper=LinearColorMapper(palette=SPEED, low=0.0,
                                           high=float(np.percentile(speed, 98)) or 1.0))
    p.contour(x=flow.x1, y=flow.x2, z=flow.psi, levels=levels, line_color="#1b2a49",
              line_width=1)
    p.patches([c.nodes[:, 0] for c in st.curves], [c.nodes[:, 1] for c in st.curves],
              fill_color=PARTICLE, fill_alpha=0.2 if inside else 0.85, line_color="#1b2a49",
              line_width=1.5)
    for side in (-0.5 * W, 0.5 * W):
        p.line(list(window), [side, side], line_color="#111111", line_width=4)
    return p, flow


def gap_levels(flow, curves, n: int = 8) -> np.ndarray:
    """``n`` levels of ψ spanning its range in the gap between the two particles: the
    explorer's levels span the whole band, whose flux dwarfs a bolus's, so a zoom on the gap
    needs its own to show whether the flow there closes on itself."""
    (rear, front) = sorted(curves, key=lambda c: float(c.nodes[:, 0].mean()))
    lo, hi = float(rear.nodes[:, 0].max()), float(front.nodes[:, 0].min())
    half = float(max(np.abs(c.nodes[:, 1]).max() for c in curves))
    return box_levels(flow, lo, hi, half, n)


def box_levels(flow, lo: float, hi: float, half: float, n: int = 8) -> np.ndarray:
    """``n`` levels of ψ spanning its range over ``lo < x1 < hi``, ``|x2| <= half``."""
    inside = flow.psi[np.abs(flow.x2) <= half][:, (flow.x1 > lo) & (flow.x1 < hi)]
    if inside.size == 0:
        return np.array([])
    return np.linspace(inside.min(), inside.max(), n + 2)[1:-1]


def pair_text(sim: Simulation) -> str:
    h = sim.history
    return (f"ΔX = {h.column('delta_x')[-1]:.3f}, ΔU = {h.column('delta_u')[-1]:.1e} R/τc at "
            f"t = {h.column('t')[-1]:g} τc")


def flow_w6_w3(T: float):
    """The co-moving (a, c) and induced (b, d) fields of a settled pair at W = 6 and W = 3
    (paper Fig. 9), from our stationary ΔX (8.63 and 5.83) after ``T`` τc."""
    rows, notes = [], []
    for label, W, dx0 in (("a, b", 6.0, 8.63), ("c, d", 3.0, 5.83)):
        sim = settle(W, dx0, T)
        (ka, kb) = label.split(", ")
        pa, fa = field_panel(sim, "co-moving", f"({ka}) W = {W:g}: co-moving frame")
        pb, fb = field_panel(sim, "induced", f"({kb}) W = {W:g}: induced flow")
        rows.append([pa, pb])
        notes.append(f"W = {W:g}: {pair_text(sim)}, U_pair = {fa.U_pair:.2f} R/τc, induced "
                     f"wall flux {fb.wall_flux:.1e} of max |ψ|")
    return gridplot(rows, toolbar_location=None), notes


def flow_w20_w13(sim20: Simulation, sim13: Simulation):
    """Paper Fig. 4: the induced (a) and co-moving (b) fields of the settled W = 20 pair, the
    co-moving flow between its cells (c: no bolus), and the same at W = 13 on the short branch
    (d: the bolus), ``sim13`` the run from the paper's start there (``paper.presets``:
    ΔX_init = 2.2, contours across the flow; Fig. 12's run). Ellipses along the flow started
    near the short branch's 3.2 do not reach it: they repel while they deform, to ΔX ≈ 8
    within 3 τc."""
    pa, fa = field_panel(sim20, "induced", "(a) W = 20: induced flow", frame_width=440)
    pb, _ = field_panel(sim20, "co-moving", "(b) W = 20: co-moving frame", frame_width=440)
    pc, _ = field_panel(sim20, "co-moving", "(c) W = 20, between the cells",
                        x_range=(-3.5, 3.5), y_half=2.0, frame_width=440)
    pd, _ = field_panel(sim13, "co-moving", "(d) W = 13, between the cells",
                        x_range=(-3.5, 3.5), y_half=2.0, frame_width=440)
    notes = [f"W = 20: {pair_text(sim20)}, induced wall flux {fa.wall_flux:.1e}",
             f"W = 13: {pair_text(sim13)}"]
    return gridplot([[pa, pb], [pc, pd]], toolbar_location=None), notes


def flow_drops_vesicles(vesicles: dict[float, Simulation], T: float):
    """Paper Fig. 18: the co-moving field of the vesicle pairs ``vesicles`` (by W: 20 and 13,
    a and b) and of drop pairs (Ca = 0.3, c and d) run ``T`` τc from ΔX_init = 4 at the same
    widths, the particles see-through so that the flow inside them shows."""
    drops = {W: run(Scene(kind="drop", W=W, Ca=paper.DROP_CA, dx0=4.0, **DRAFT), T)[3]
             for W in vesicles}
    panels, notes = [], []
    for who, sims, keys in (("vesicles, Ca = 10", vesicles, "ab"),
                            (f"drops, Ca = {paper.DROP_CA:g}", drops, "cd")):
        for k, (W, sim) in zip(keys, sims.items(), strict=True):
            p, f = field_panel(sim, "co-moving", f"({k}) {who}, W = {W:g}: co-moving frame",
                               frame_width=440, inside=True)
            panels.append(p)
            notes.append(f"{who}, W = {W:g}: {pair_text(sim)}, U_pair = {f.U_pair:.2f} R/τc")
    return gridplot([panels[:2], panels[2:]], toolbar_location=None), notes


def render(figs: dict[str, object], out: Path) -> None:
    """Each Bokeh figure or layout of figures to ``out/<name>``, rendered by chromium: the box
    around all its canvases (one per panel), so that the page's margins are left out."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 1000}, device_scale_factor=2)
        for name, fig in figs.items():
            html = Path(tmp) / f"{name}.html"
            html.write_text(file_html(fig, INLINE, name))
            page.goto(html.as_uri())
            page.wait_for_selector(".bk-Figure, .bk-Canvas, canvas", timeout=30_000)
            page.wait_for_timeout(1000)
            boxes = [b for c in page.locator("canvas").all() if (b := c.bounding_box())]
            x0, y0 = min(b["x"] for b in boxes), min(b["y"] for b in boxes)
            clip = {"x": x0, "y": y0,
                    "width": max(b["x"] + b["width"] for b in boxes) - x0,
                    "height": max(b["y"] + b["height"] for b in boxes) - y0}
            page.screenshot(path=str(out / name), clip=clip, full_page=True)
        browser.close()


def screenshot_explorer(out: Path, seconds: float) -> None:
    """The explorer, served as ``pairflow serve`` serves it, after ``seconds`` of its default
    scene."""
    import sys

    sys.path.insert(0, str(ROOT / "tests"))
    from explorer_browser import serve_explorer, wait_state
    from playwright.sync_api import sync_playwright

    with serve_explorer() as (base, _), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(f"{base}/")
        wait_state(page, "s.series > 3", timeout=120_000)
        page.wait_for_timeout(int(seconds * 1000))
        page.screenshot(path=str(out / "explorer.png"), full_page=False)
        browser.close()


def add_held_pair_figures(figs: dict[str, object], captions: list[str]) -> None:
    """The ΔU(ΔX) figures, from the shipped diagram's scans (no run: they are its samples)."""
    scans = held_scans()
    R = paper.REPORTED
    figs["du_dx_W18_W3.png"] = du_weak_strong(scans)
    s18, s3 = scans[18.0], scans[3.0]
    pull18 = -min(q.delta_u for q in s18.samples)
    pull3 = -min(q.delta_u for q in s3.samples)
    captions.append(
        "**du_dx_W18_W3.png** (paper Figs. 5, 6 at W = 18 and Fig. 10 at W = 3). ΔU(ΔX) of "
        "held pairs (Ca = 10, ν = 0.65, N = 64): the held-relaxation samples of the shipped "
        "diagram (static/phase_diagram_vesicle_Ca10.json, tol 1e-4), solid dots stable zeros, "
        "open circles unstable ones, bars the zeros' and samples' error bars (open squares: "
        f"samples not settled within 40 τc). W = 18: zeros {zeros_text(s18)}. The paper shows "
        "one, stable, zero (its point 1, no number; \"close to 3\" in weak confinement, 2.53 at "
        "W = 20); our far pair (unstable, stable) lies beyond ΔX = 19 where |ΔU| < 2e-4 R/τc. "
        f"W = 3: zeros {zeros_text(s3)}; the paper: ≈ {R['W=3'].value:g} (diamond). The held "
        f"Newton solves (benchmarks/results/steady.json) give at W = 18: {newton_text(18.0)}; "
        f"at W = 3: {newton_text(3.0)} (a second stable branch at 5.30 that the scan, marching "
        "in from far, does not meet; README, \"Stationary pairs solved directly\"); the far W = 3 "
        "zero has |ΔU| at the scan's resolution (~1e-9 R/τc). Strongest attraction "
        f"{pull18:.3f} R/τc at W = 18 against {pull3:.1e} at W = 3, {pull18 / pull3:.0f}× "
        "weaker: the paper's \"significantly smaller\" amplitude in strong confinement.")
    fig13, scale = du_w13(scans)
    figs["du_dx_W13.png"] = fig13
    captions.append(
        "**du_dx_W13.png** (paper Fig. 13 (a)–(c)). ΔU/max|ΔU| at W = 13 (max |ΔU| = "
        f"{scale:.3f} R/τc, at ΔX = 2.4) in successive zooms, as above. Zeros "
        f"{zeros_text(scans[13.0])}; held Newton: {newton_text(13.0)}. The paper: point 1 ≈ "
        f"{R['W=13 short branch'].value:g}, point 2 unstable between 7.75 and 10 (green band: "
        f"the paper's starts that end on either branch bracket it), point 3 ≈ "
        f"{R['W=13 long branch'].value:g} (diamonds). Our zero 8.03 is that of relaxed "
        "shapes; started as ellipses, the pair moves ≈ 0.5 apart while it relaxes, so the "
        "paper's start 7.75 opens here and 7 closes (the explorer's W = 13 comparison; "
        "tests/test_explorer.py).")


def add_flow_figures(figs: dict[str, object], captions: list[str], sim20: Simulation,
                     sim13: Simulation, quick: bool) -> None:
    """The flow-field figures: pairs run near their stationary ΔX, then their fields;
    ``sim20``, ``sim13``: the vesicle pairs of dx_t_W20.png (from 4) and dx_t_W13.png (from
    the paper's 2.2)."""
    T = 10.0 if quick else 30.0
    T_drops = 30.0 if quick else 100.0
    w = time.perf_counter()
    figs["flow_W6_W3.png"], notes = flow_w6_w3(T)
    figs["flow_W20_W13.png"], notes20 = flow_w20_w13(sim20, sim13)
    wall = time.perf_counter() - w
    w = time.perf_counter()
    figs["flow_drops_vesicles_W20_W13.png"], notes18 = flow_drops_vesicles(
        {20.0: sim20, 13.0: sim13}, T_drops)
    wall18 = time.perf_counter() - w
    drops = json.loads((ROOT / "static" / "phase_diagram_drop_Ca0.3.json").read_text())
    t13 = sim13.history.column("t")[-1]
    captions.append(
        "**flow_W6_W3.png** (paper Fig. 9). Streamlines (iso-lines of ψ, the explorer's levels) "
        "over |u| (white: slow) of a pair started at our stationary ΔX (8.63 at W = 6, 5.83 at "
        f"W = 3) and run {T:g} τc: {'; '.join(notes)}. As in the paper the walls cut the "
        "induced flow's lines off: they close within about W of the pair.")
    captions.append(
        "**flow_W20_W13.png** (paper Fig. 4). (a) induced, (b) co-moving field of the W = 20 "
        "pair from ΔX_init = 4 after 100 τc (the run of dx_t_W20.png); (c), (d) the co-moving "
        "flow between the cells at W = 20 and at W = 13 (from the paper's ΔX_init = 2.2, "
        f"{t13:g} τc, the run of dx_t_W13.png): "
        f"{'; '.join(notes20)}. In (c), (d) eight more iso-lines span ψ's range in the gap. "
        "Ours as the paper's: no bolus between the cells at W = 20 (its ΔX ≈ 2.4), closed "
        "streamlines (a bolus) at W = 13 (its ΔX ≈ 3.4, \"quasi-circular\"). Both flow figures: "
        f"{wall:.0f} s here.")
    captions.append(
        "**flow_drops_vesicles_W20_W13.png** (paper Fig. 18). The co-moving field of the "
        "vesicle pairs (a, b: Ca = 10, the runs of flow_W20_W13.png) and of drop pairs (c, d: "
        f"Ca = {paper.DROP_CA:g}, from ΔX_init = 4, {T_drops:g} τc), the particles see-through, "
        "with eight more iso-lines spanning ψ over each particle: "
        f"{'; '.join(notes18)}. The drops close slowly: the held-pair diagram "
        "(static/phase_diagram_drop_Ca0.3.json) has them stationary at "
        f"{stable_at(drops, 20.0)[-1]:.3f} (W = 20) and {stable_at(drops, 13.0)[-1]:.3f} "
        "(W = 13, short branch), so these are still approaching. The paper: inside the drops "
        "\"two counter-rotating vortices\", none inside the vesicles (tank-treading membranes); "
        f"no number. {wall18:.0f} s here (the drop runs and four fields).")


def stable_at(d: dict, W: float) -> list[float]:
    """The stable stationary ΔX of the shipped diagram ``d`` at ``W``, decreasing (the last:
    the short branch's)."""
    return sorted((q["delta_x"] for b in d["branches"] if b["stable"] for q in b["points"]
                   if q["W"] == W), reverse=True)


def add_time_figures(figs: dict[str, object], captions: list[str], quick: bool) -> Simulation:
    """ΔX(t) at W = 3 (Fig. 8), W = 13 (Fig. 12) and W = 15.25 and 6 (Fig. 15); returns the
    W = 13 short-branch run (from 2.2), whose flow flow_W20_W13.png shows."""
    R = paper.REPORTED
    T3 = 400.0 if quick else 1000.0
    w = time.perf_counter()
    figs["dx_t_W3.png"], res3 = dx_w3(T3)
    wall3 = time.perf_counter() - w
    (p39, p6, e39) = (res3[k][1] for k in res3)
    captions.append(
        "**dx_t_W3.png** (paper Fig. 8). W = 3, Ca = 10, log t. (a) parachutes (the lone "
        "vesicle's steady shape, static/parachutes.json) from ΔX_init = 3.9 and 6: ΔX("
        f"{T3:g}) = {p39[-1]:.3f} and {p6[-1]:.3f}; (b) ellipses and parachutes from 3.9: "
        f"{e39[-1]:.3f} and {p39[-1]:.3f} (at 400 τc {at(res3[list(res3)[2]][0], e39, 400.0):.3f} "
        f"and {at(res3[list(res3)[0]][0], p39, 400.0):.3f}). The paper: about 5 from both starts "
        "and both shapes (green); our held-pair scan's stable zero "
        f"{zero_lines(3.0)[0][0]:.3f} (grey), still being approached. {wall3:.0f} s here.")

    T_long = 2500.0 if quick else R["W=13 long branch"].t
    T_short = 300.0
    w = time.perf_counter()
    figs["dx_t_W13.png"], (tl, dxl, wall_long, _), res13 = dx_w13(T_long, T_short)
    wall13 = time.perf_counter() - w
    z = held_scans()[13.0].zeros
    opened = {k: v for k, v in res13.items() if k != "ΔX_init = 2.2 (across)"}
    moves = ", ".join(f"{k.split(' = ')[1]} → {at(v[0], v[1], 5.0):.2f}"
                      for k, v in opened.items())
    ends = ", ".join(f"{k.split(' = ')[1]}: {v[1][-1]:.3f}" for k, v in res13.items())
    captions.append(
        "**dx_t_W13.png** (paper Fig. 12). W = 13, Ca = 10, log t. Left: from ΔX_init = 10 "
        f"the pair opens to {dxl[-1]:.2f} at t = {tl[-1]:g} τc ({at(tl, dxl, 2500.0):.2f} at "
        f"2500 τc, {wall_long:.0f} s here, output every 5 τc); the paper: \"still evolving "
        "after 25 000 τc\", converging to about 23; our long-branch zero "
        f"{z[-1].delta_x:.2f} (grey). Right, ΔX at {T_short:g} τc from {ends}. The paper: "
        f"2.2, 7.5 and 7.75 all end at ≈ {R['W=13 short branch'].value:g}. Ours: 2.2 (the "
        f"paper's contour across the flow) ends at {z[0].delta_x:.2f}, our short-branch zero, "
        "and so does 7 (ellipses); **7.5 and 7.75 open** instead, to the long branch: the "
        "ellipses' shape relaxation moves the pair apart in the first 5 τc (ΔX(5): "
        f"{moves}), past our unstable zero {z[1].delta_x:.2f} ± {z[1].error:.2f} (a zero of "
        "relaxed shapes; the same at N = 96, tol 1e-5). The paper's unstable stationary ΔX "
        "lies between 7.75 and 10, and so does ours; but started as ellipses, the pairs that "
        "close start below 7.0–7.5 in ΔX_init here, not above 7.75. "
        f"{wall13:.0f} s here in all.")

    T6 = 700.0 if quick else R["W=6"].t
    ell, par = shapes_preset("W = 15.25 from ellipses and from parachutes")
    res15 = run_all({"ellipses": ell, "parachutes": par}, 150.0)
    (te, dxe, _, _), (tp, dxp, wall_p, _) = res15.values()
    t6, dx6, wall6, _ = run(Scene.from_dict({**paper.presets()["W=6"].to_dict(), **DRAFT}), T6)
    shrink15 = dxe[0] - at(te, dxe, 120.0)
    pa = dx_figure(
        "(a, c) ΔX(t) from ΔX_init = 10 at W = 15.25 and W = 6 (paper Fig. 15 a, c)",
        [(f"W = 15.25: shrinks by {shrink15:.2f} in 120 τc", te, dxe),
         (f"W = 6: shrinks by {dx6[0] - dx6[-1]:.2f} in {T6:g} τc", t6, dx6)], log=True,
        lines=((10.0 - R["W=15.25"].value, "paper, W = 15.25: 10 − 7.2"),
               (10.0 - R["W=6"].value, "paper, W = 6: 10 − 1.4")))
    pb = dx_figure("(b) W = 15.25: ellipses and parachutes (paper Fig. 15 b)",
                   [(f"{k}: ΔX(150) = {v[1][-1]:.3f}", v[0], v[1]) for k, v in res15.items()],
                   log=True, width=560, legend="bottom_left")
    figs["dx_t_W15.25_W6.png"] = gridplot([[pa, pb]], toolbar_location=None)
    captions.append(
        f"**dx_t_W15.25_W6.png** (paper Fig. 15 (a, b, c)). (a, c): at W = 15.25 the pair "
        f"closes by {shrink15:.2f} in 120 τc (the paper: ≈ 7.2); at W = 6 by "
        f"{dx6[0] - dx6[-1]:.2f} in {T6:g} τc (the paper: ≈ 1.4 in 7000 τc; {wall6:.0f} s "
        "here). The paper gives no ΔX_init for W = 6: we start both from 10 (see "
        "solver/paper.py). (b): at W = 15.25 from 10, ellipses and parachutes "
        f"(static/parachutes.json): ΔX(20) = {at(te, dxe, 20.0):.2f} and "
        f"{at(tp, dxp, 20.0):.2f}, ΔX(120) = {at(te, dxe, 120.0):.3f} and "
        f"{at(tp, dxp, 120.0):.3f}, ΔX(150) = {dxe[-1]:.3f} and {dxp[-1]:.3f}; the paper: "
        "the initial shape does not change the final state (no number). Fig. 15 (d), the "
        "same at W = 6 over 7000 τc, is not run here.")
    return res13["ΔX_init = 2.2 (across)"][3]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="shorter runs: W = 6 to 700 τc, W = 13 from 10 to 2500 τc, W = 3 to "
                         "400 τc, flow fields after 10 (drops 30) τc (~6 min)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    R = paper.REPORTED
    captions: list[str] = []
    figs: dict[str, object] = {}

    marks = [(20.0, R["W=20"].value, "W=20"), (13.0, R["W=13 short branch"].value, "W=13"),
             (13.0, R["W=13 long branch"].value, "W=13 long"), (3.0, R["W=3"].value, "W=3"),
             (2.0, R["accuracy W=2"].value, "W=2")]
    p, d = diagram_figure(ROOT / "static" / "phase_diagram_vesicle_Ca10.json",
                          "Vesicles, Ca = 10: stationary interdistances (paper Figs. 14, 16 c)",
                          [(w, v, k) for w, v, k in marks if v is not None])
    p.add_layout(Span(location=12.0, dimension="height", line_dash="dotted", line_color="#888"))
    p.add_layout(Span(location=14.0, dimension="height", line_dash="dotted", line_color="#888"))
    figs["phase_diagram_vesicles_Ca10.png"] = p
    fold = d["folds"][0]
    captions.append(
        f"**phase_diagram_vesicles_Ca10.png** (paper Figs. 14, 16 (c)). Our fold (saddle-node) "
        f"at W = {fold['W']:.3f} ± {fold['W_error']:.3f}, ΔX = {fold['delta_x']:.2f}; the paper "
        "puts it at W ≈ 12–14 (dotted lines). The paper's numbers (diamonds): W = 20, 2.53; "
        "W = 13, 3.4 and 23; W = 3, ≈ 5; W = 2, 5.83. Ours at those widths: README, "
        "\"The diagrams\" (e.g. 2.50 at W = 20, 3.19 and 23.2 at W = 13, 5.04 at W = 2 where "
        "the paper's 5.83 is not reproduced).")
    p, _ = diagram_figure(ROOT / "static" / "phase_diagram_drop_Ca0.3.json",
                          "Drops, Ca = 0.3: stationary interdistances (paper Fig. 19)", [])
    figs["phase_diagram_drops_Ca0.3.png"] = p
    captions.append("**phase_diagram_drops_Ca0.3.png** (paper Fig. 19). The paper gives no "
                    "number, only that the drops' diagram is \"qualitatively and almost "
                    "quantitatively\" the vesicles'.")
    p, ds = diagram_ca({ca: ROOT / "static" / f"phase_diagram_vesicle_Ca{ca:g}.json"
                        for ca in (10.0, 100.0)})
    figs["phase_diagram_vesicles_Ca10_Ca100.png"] = p
    folds = {ca: ", ".join(f"W = {f['W']:.2f} ± {f['W_error']:.2f} (ΔX = {f['delta_x']:.2f})"
                           for f in d["folds"]) for ca, d in ds.items()}
    vals = "; ".join(f"W = {W:g}: " + " and ".join(
        "/".join(f"{x:.2f}" for x in stable_at(d, W)) for d in ds.values())
        for W in (3.0, 6.0, 13.0, 20.0))
    captions.append(
        "**phase_diagram_vesicles_Ca10_Ca100.png** (paper Fig. 16 (a, b)). The shipped Ca = 10 "
        "and Ca = 100 vesicle diagrams together (no run; Ca = 100 at N = 96). Folds: Ca = 10 "
        f"{folds[10.0]}; Ca = 100 {folds[100.0]}. Stable ΔX, Ca = 10 and Ca = 100 (long/short "
        f"branch): {vals}. Ca = 100's fold near W = 2.6 is only bracketed (W = 2 to 3, "
        "between branches of one or two points each) and has no counterpart at Ca = 10. The "
        "paper: \"the capillary number seems to not significantly "
        "affect the behavior of the pair\" (no number; its Ca = 5 and 25 are not shipped).")

    runs20, sims20 = [], {}
    for x in (4.0, 6.0, 8.0):
        t, dx, wall, sims20[x] = run(Scene(kind="vesicle", W=20.0, Ca=10.0, dx0=x, **DRAFT),
                                     100.0)
        runs20.append((f"ΔX_init = {x:g}: ΔX(100) = {dx[-1]:.3f}", t, dx))
    figs["dx_t_W20.png"] = dx_figure("W = 20, Ca = 10: ΔX(t) from three starts (paper Fig. 3)",
                                     runs20, lines=((R["W=20"].value, "paper: ≈ 2.53"),))
    captions.append("**dx_t_W20.png** (paper Fig. 3). From ΔX_init = 4, 6 and 8 the pair ends at "
                    + ", ".join(f"{r[2][-1]:.3f}" for r in runs20)
                    + " by 100 τc; the paper: ≈ 2.53 from any start.")

    sim13 = add_time_figures(figs, captions, args.quick)
    add_held_pair_figures(figs, captions)
    add_flow_figures(figs, captions, sims20[4.0], sim13, args.quick)

    render(figs, out)
    shipped = ROOT / "static" / "figures"  # the explorer's tour shows them (package data)
    shipped.mkdir(exist_ok=True)
    for name in figs:
        shutil.copy(out / name, shipped / name)
    screenshot_explorer(out, 25.0)
    captions.append("**explorer.png**: the explorer's page 25 s after it opened on its default "
                    "scene (W = 15.25, Ca = 10, ΔX_init = 10, draft accuracy).")
    wall = time.perf_counter() - t0
    (out / "README.md").write_text(
        "# Figures\n\nWritten by `python benchmarks/figures.py` "
        f"({'--quick, ' if args.quick else ''}{wall:.0f} s on the last run; draft accuracy, "
        "N = 64, tol 1e-3). Each caption compares with the paper's numbers "
        "(solver/paper.py, docs/physics.md).\n\n" + "\n\n".join(captions) + "\n")
    print(f"wrote {len(figs) + 1} figures and README.md to {out} in {wall:.0f} s")


if __name__ == "__main__":
    main()
