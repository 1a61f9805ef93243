"""The paper's figures that our solver computes, regenerated as PNGs in ``docs/figures/`` with a
caption file that compares each with the paper's numbers (issue 16).

    python benchmarks/figures.py [--quick] [--out docs/figures]

Each figure is a Bokeh figure rendered by Debian's chromium through Playwright (the browser
tests' setup; no other plotting library is installed), from runs made here or from the shipped
phase diagrams (``static/``):

- ``phase_diagram_vesicles_Ca10.png`` (paper Figs. 14, 16 (c)): the stationary ΔX against W,
  stable solid, unstable dashed, the fold, and the paper's numbers as diamonds;
- ``phase_diagram_drops_Ca0.3.png`` (Fig. 19): the same for drops;
- ``dx_t_W20.png`` (Fig. 3): ΔX(t) at W = 20 from ΔX_init = 4, 6 and 8 (100 τc each);
- ``dx_t_W15.25_W6.png`` (Fig. 15 (a, c)): ΔX(t) at W = 15.25 (120 τc) and W = 6 (7000 τc, log
  t) from ΔX_init = 10; ``--quick`` stops W = 6 at 700 τc;
- ``du_dx_W18_W3.png`` (Figs. 5, 6 and 10): ΔU(ΔX) of held pairs at W = 18 and W = 3, each
  whole and zoomed, stable zeros filled, unstable open, the paper's ΔX as diamonds;
- ``du_dx_W13.png`` (Fig. 13 (a)-(c)): ΔU/max|ΔU| at W = 13 in three successive zooms, so that
  its three zeros show; both ΔU figures plot the shipped diagram's held samples (no run);
- ``flow_W6_W3.png`` (Fig. 9): the co-moving and induced fields (streamlines over |u|) of a
  pair run 30 τc from our stationary ΔX at W = 6 and W = 3 (``--quick``: 10 τc);
- ``flow_W20_W13.png`` (Fig. 4): the induced and co-moving fields of the W = 20 pair (the
  ΔX_init = 4 run above) and the co-moving flow between the cells at W = 20 (no bolus) and at
  W = 13 on the short branch (a bolus);
- ``explorer.png``: the explorer's page after 25 s of its default scene.

Figures are numbered as the paper prints them (``solver/paper.py``). Draft accuracy (N = 64,
tol 1e-3) throughout, as the explorer's default; ~4 min here. The figures (not the screenshot)
are copied to ``static/figures/``, which the explorer's tour shows.
"""
from __future__ import annotations

import argparse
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
    for b in d["branches"]:
        pts = sorted(b["points"], key=lambda q: q["W"])
        p.line([q["W"] for q in pts], [q["delta_x"] for q in pts], line_width=2,
               color="#1f4e8c" if b["stable"] else "#b03a2e",
               line_dash="solid" if b["stable"] else "dashed",
               legend_label="stable (ours)" if b["stable"] else "unstable (ours)")
    for f in d["folds"]:
        p.scatter([f["W"]], [f["delta_x"]], marker="star", size=16, color="#222222",
                  legend_label=f"fold W = {f['W']:.2f} (ours)")
    if marks:
        p.scatter([m[0] for m in marks], [m[1] for m in marks], marker="diamond", size=12,
                  color="#2a9d3a", legend_label="the paper's numbers")
    p.legend.location = "top_left"
    return p, d


def dx_figure(title: str, runs: list[tuple[str, list[float], list[float]]], log: bool = False,
              lines: tuple[tuple[float, str], ...] = ()):
    p = figure(width=760, height=400, title=title, x_axis_label="t (τc)",
               y_axis_label="ΔX (R)", x_axis_type="log" if log else "linear",
               toolbar_location=None)
    for i, (label, t, dx) in enumerate(runs):
        if log:
            t, dx = zip(*[(a, b) for a, b in zip(t, dx, strict=True) if a > 0], strict=True)
        p.line(list(t), list(dx), line_width=2, color=COLOURS[i % 4], legend_label=label)
    for y, label in lines:
        p.add_layout(Span(location=y, dimension="width", line_dash="dashed",
                          line_color="#2a9d3a", line_width=1.5))
        p.scatter([], [], color="#2a9d3a", legend_label=label)
    p.legend.location = "center_left"
    return p


# --- ΔU(ΔX) of held pairs (paper Figs. 5, 10, 13) ----------------------------------------------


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
                frame_width: int = 520):
    """The ``mode`` field (``solver.flowfield``: "induced" or "co-moving") of ``sim``'s last
    state: |u| as an image, ψ's iso-lines (the streamlines, with the explorer's levels), the
    particles and the walls, in the co-moving frame, at equal aspect. ``x_range`` and
    ``y_half`` zoom (the field is then computed on the zoomed window, not resampled)."""
    st, W = sim.state, float(sim.scene.W)
    nodes = np.concatenate([c.nodes for c in st.curves])
    window = x_range or fit_window(nodes, W, None)
    forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers, strict=True)]
    f = streamlines.compute(st.curves, forces, sim.greens, sim.scene.Ca, mode, window, fine=True,
                            U_pair=pair_velocity(sim.history))
    flow = f.flow
    levels = f.levels if x_range is None else np.union1d(f.levels, gap_levels(flow, st.curves))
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
              fill_color=PARTICLE, fill_alpha=0.85, line_color="#1b2a49", line_width=1.5)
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


def flow_w20_w13(sim20: Simulation, T13: float):
    """Paper Fig. 4: the induced (a) and co-moving (b) fields of the settled W = 20 pair, the
    co-moving flow between its cells (c: no bolus), and the same at W = 13 on the short branch
    (d: the bolus), from the paper's start there (``paper.presets``: ΔX_init = 2.2, contours
    across the flow) run ``T13`` τc. Ellipses along the flow started near the short branch's
    3.2 do not reach it: they repel while they deform, to ΔX ≈ 8 within 3 τc."""
    short = paper.presets()["W=13 short branch"]
    _, _, _, sim13 = run(Scene.from_dict({**short.to_dict(), **DRAFT}), T13)
    pa, fa = field_panel(sim20, "induced", "(a) W = 20: induced flow", frame_width=440)
    pb, _ = field_panel(sim20, "co-moving", "(b) W = 20: co-moving frame", frame_width=440)
    pc, _ = field_panel(sim20, "co-moving", "(c) W = 20, between the cells",
                        x_range=(-3.5, 3.5), y_half=2.0, frame_width=440)
    pd, _ = field_panel(sim13, "co-moving", "(d) W = 13, between the cells",
                        x_range=(-3.5, 3.5), y_half=2.0, frame_width=440)
    notes = [f"W = 20: {pair_text(sim20)}, induced wall flux {fa.wall_flux:.1e}",
             f"W = 13: {pair_text(sim13)}"]
    return gridplot([[pa, pb], [pc, pd]], toolbar_location=None), notes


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
                     quick: bool) -> None:
    """The flow-field figures: pairs run near their stationary ΔX, then their fields."""
    T = 10.0 if quick else 30.0
    T13 = 60.0  # the short branch's start at 2.2 reaches 3.19 by ~40 τc
    w = time.perf_counter()
    figs["flow_W6_W3.png"], notes = flow_w6_w3(T)
    figs["flow_W20_W13.png"], notes20 = flow_w20_w13(sim20, T13)
    wall = time.perf_counter() - w
    captions.append(
        "**flow_W6_W3.png** (paper Fig. 9). Streamlines (iso-lines of ψ, the explorer's levels) "
        "over |u| (white: slow) of a pair started at our stationary ΔX (8.63 at W = 6, 5.83 at "
        f"W = 3) and run {T:g} τc: {'; '.join(notes)}. As in the paper the walls cut the "
        "induced flow's lines off: they close within about W of the pair.")
    captions.append(
        "**flow_W20_W13.png** (paper Fig. 4). (a) induced, (b) co-moving field of the W = 20 "
        "pair from ΔX_init = 4 after 100 τc (the run of dx_t_W20.png); (c), (d) the co-moving "
        "flow between the cells at W = 20 and at W = 13 (from the paper's ΔX_init = 2.2, "
        f"{T13:g} τc): "
        f"{'; '.join(notes20)}. In (c), (d) eight more iso-lines span ψ's range in the gap. "
        "Ours as the paper's: no bolus between the cells at W = 20 (its ΔX ≈ 2.4), closed "
        "streamlines (a bolus) at W = 13 (its ΔX ≈ 3.4, \"quasi-circular\"). Both flow figures: "
        f"{wall:.0f} s here.")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="W = 6 to 700 τc, flow fields after 10 τc (~1 min)")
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

    T6 = 700.0 if args.quick else R["W=6"].t
    t15, dx15, _, _ = run(Scene.from_dict({**paper.presets()["W=15.25"].to_dict(), **DRAFT}),
                       120.0)
    t6, dx6, wall6, _ = run(Scene.from_dict({**paper.presets()["W=6"].to_dict(), **DRAFT}), T6)
    figs["dx_t_W15.25_W6.png"] = dx_figure(
        "ΔX(t) from ΔX_init = 10 at W = 15.25 and W = 6 (paper Fig. 15 a, c)",
        [(f"W = 15.25: shrinks by {dx15[0] - dx15[-1]:.2f} in 120 τc", t15, dx15),
         (f"W = 6: shrinks by {dx6[0] - dx6[-1]:.2f} in {T6:g} τc", t6, dx6)], log=True,
        lines=((10.0 - R["W=15.25"].value, "paper, W = 15.25: 10 − 7.2"),
               (10.0 - R["W=6"].value, "paper, W = 6: 10 − 1.4")))
    captions.append(
        f"**dx_t_W15.25_W6.png** (paper Fig. 15 (a, c)). At W = 15.25 the pair closes by "
        f"{dx15[0] - dx15[-1]:.2f} in 120 τc (the paper: ≈ 7.2); at W = 6 by "
        f"{dx6[0] - dx6[-1]:.2f} in {T6:g} τc (the paper: ≈ 1.4 in 7000 τc; {wall6:.0f} s "
        "here). The paper gives no ΔX_init for W = 6: we start both from 10 (see "
        "solver/paper.py).")

    add_held_pair_figures(figs, captions)
    add_flow_figures(figs, captions, sims20[4.0], args.quick)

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
