"""The paper's figures that our solver computes, regenerated as PNGs in ``docs/figures/`` with a
caption file that compares each with the paper's numbers (issue 16).

    python benchmarks/figures.py [--quick] [--out docs/figures]

Each figure is a Bokeh figure rendered by Debian's chromium through Playwright (the browser
tests' setup; no other plotting library is installed), from runs made here or from the shipped
phase diagrams (``static/``):

- ``phase_diagram_vesicles_Ca10.png`` (paper Figs. 14, 16 (c)): the stationary ΔX against W,
  stable solid, unstable dashed, the fold, and the paper's numbers as diamonds;
- ``phase_diagram_drops_Ca0.3.png`` (Fig. 19): the same for drops;
- ``dx_t_W20.png`` (Fig. 6): ΔX(t) at W = 20 from ΔX_init = 4, 6 and 8 (100 τc each);
- ``dx_t_W15.25_W6.png`` (Fig. 15 (a, c)): ΔX(t) at W = 15.25 (120 τc) and W = 6 (7000 τc, log
  t) from ΔX_init = 10; ``--quick`` stops W = 6 at 700 τc;
- ``explorer.png``: the explorer's page after 25 s of its default scene.

Draft accuracy (N = 64, tol 1e-3) throughout, as the explorer's default; ~4 min here. The
figures (not the screenshot) are copied to ``static/figures/``, which the explorer's tour shows.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from bokeh.embed import file_html
from bokeh.models import Span
from bokeh.plotting import figure
from bokeh.resources import INLINE

from pairflow.solver import paper
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
DRAFT = dict(N=64, tol=1e-3)
COLOURS = ("#1f4e8c", "#e07b00", "#2a9d3a", "#b03a2e")


def run(scene: Scene, T: float) -> tuple[list[float], list[float], float]:
    """t and ΔX of a run of ``scene`` to ``T``, and its wall time."""
    sim = Simulation(scene)
    w = time.perf_counter()
    assert sim.advance(T), sim.stopped
    h = sim.history
    return list(h.column("t")), list(h.column("delta_x")), time.perf_counter() - w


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


def render(figs: dict[str, object], out: Path) -> None:
    """Each Bokeh figure to ``out/<name>``, rendered by chromium."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 820, "height": 500}, device_scale_factor=2)
        for name, fig in figs.items():
            html = Path(tmp) / f"{name}.html"
            html.write_text(file_html(fig, INLINE, name))
            page.goto(html.as_uri())
            page.wait_for_selector(".bk-Figure, .bk-Canvas, canvas", timeout=30_000)
            page.wait_for_timeout(500)
            page.locator("canvas").first.screenshot(path=str(out / name))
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="W = 6 to 700 τc only (~1 min)")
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

    runs20 = []
    for x in (4.0, 6.0, 8.0):
        t, dx, wall = run(Scene(kind="vesicle", W=20.0, Ca=10.0, dx0=x, **DRAFT), 100.0)
        runs20.append((f"ΔX_init = {x:g}: ΔX(100) = {dx[-1]:.3f}", t, dx))
    figs["dx_t_W20.png"] = dx_figure("W = 20, Ca = 10: ΔX(t) from three starts (paper Fig. 6)",
                                     runs20, lines=((R["W=20"].value, "paper: ≈ 2.53"),))
    captions.append("**dx_t_W20.png** (paper Fig. 6). From ΔX_init = 4, 6 and 8 the pair ends at "
                    + ", ".join(f"{r[2][-1]:.3f}" for r in runs20)
                    + " by 100 τc; the paper: ≈ 2.53 from any start.")

    T6 = 700.0 if args.quick else R["W=6"].t
    t15, dx15, _ = run(Scene.from_dict({**paper.presets()["W=15.25"].to_dict(), **DRAFT}),
                       120.0)
    t6, dx6, wall6 = run(Scene.from_dict({**paper.presets()["W=6"].to_dict(), **DRAFT}), T6)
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
