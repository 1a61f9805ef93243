"""Work against precision on the error of the pair's motion: our schemes against the paper's
explicit one (issue 13, item 1).

    python benchmarks/work_precision.py [--quick] [--parts vesicles drops held]
                                        [--out benchmarks/results/work_precision.json]
    python benchmarks/work_precision.py --merge A.json B.json [--out ...]
    python benchmarks/work_precision.py --add-paper CASE TAU_TENS N [--out ...]

Cases (each one process's runs, one after the other, BLAS on one thread):

- ``vesicles``: two ν = 0.65 vesicles at W = 6, Ca = 10 from ΔX = 4 (ellipses) to T = 5 τc; the
  pair moves by 2.46 R (its approach while the shapes relax, then the start of its cruise). The
  error is that of the displacement ΔX(T) − ΔX(0), in R.
- ``drops``: two drops at W = 10, Ca = 0.3 from ΔX = 4 to T = 5 τc; they move by 0.34 R.
- ``held``: the W = 6, Ca = 10 vesicle pair held at ΔX = 4.5 (``analysis.hold_pair``, its default
  settling): the error of its settled ΔU relative to ΔU.

Ours: step doubling (``implicit``) and BDF2 (``bdf2``), lines of constant N over the adaptive
``tol``. The paper's scheme (``solver.paper_scheme``) with the same engineering ours has (the
cheaper kernel path, the mirror half's rows, bookkeeping every ``PAPER_SUBSTEPS`` steps): for
vesicles at both ends of the paper's range τ_tens = 1e-4 and 1e-3 τc, each N at its largest
stable Δt (``PAPER_MARGINS`` × ``paper_scheme.stable_dt``: the largest fraction that runs to T
without blowing up; runs that blew up are listed), stopped only past a 10 % area or perimeter
error (``PAPER_MEASURE_TOL``); for drops, which have no springs and whose
explicit bound (4.53 ds) is far above any accurate step, over Δt down to the paper's 1e-4. Its
area and perimeter errors are listed beside the displacement error.

The reference is our scheme at the finest N and tol; its uncertainty is the largest change of
the measured quantity when either is coarsened a notch or the other scheme is used, and errors
below it are not claimed. Headline (``speedup_vs_paper``, per case): for each target error, the
paper's cheapest run that reaches it (over both τ_tens settings: the faster one) against our
cheapest (over both schemes); ``null`` where the paper's scheme never reaches the target, with its
best error in ``speedup_detail``. A paper run counts there only if it kept its area (and a
vesicle its perimeter) within the Simulation's 1 % (``conserving``): a low-N, soft-spring run can
land near the reference by a cancellation of errors that grows away as N rises.
``speedup_vs_paper_any_run`` counts every finished run. ``PAPER_PRECISION`` marks the accuracy the
paper states.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import time
from pathlib import Path

from pairflow.solver import paper_scheme, simulation
from pairflow.solver.analysis import hold_pair
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
AREA_TOL, PERIMETER_TOL = simulation.AREA_TOL, simulation.PERIMETER_TOL

PAPER_PRECISION = 5e-3
"""The paper's accuracy on ΔX, in R: its Table I gives ΔX_f = 5.83 at N_mem = 120, 180 and 240,
i.e. the same value to ±0.005 at three resolutions."""
PAPER_MEASURE_TOL = 0.1
"""The area and perimeter errors at which a paper-scheme run stops, instead of the Simulation's
1 %: its springs let a vesicle stretch by ζ·τ_tens (over 1 % in the held W = 6 pair at
τ_tens = 1e-3), and its finite differences lose 1 % of a vesicle's area in the first 1.4–1.7 τc
of the W = 6 pair at N = 40–48, whatever Δt. The comparison runs the scheme as the paper did and
lists the area and perimeter errors it makes."""
PAPER_MARGINS = (0.95, 0.8, 0.7)
"""Fractions of the paper scheme's linear stability bound tried in turn, largest first."""
TAU_TENS = (1e-4, 1e-3)
"""The paper's range of spring times, τc: "τ_tens = 10⁻⁴–10⁻³ τc has proven to be largely
sufficient"."""

CASES = {
    "vesicles": dict(
        scene=dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.0), T=5.0,
        ours=dict(N=(40, 48, 64), tol=(1e-3, 1e-4, 1e-5, 1e-6)),
        paper={1e-4: (40, 48, 64, 96, 120), 1e-3: (40, 48, 64, 96, 120)},
        reference=dict(N=96, tol=1e-7, scheme="bdf2"),
        checks=(dict(N=64, tol=1e-7, scheme="bdf2"), dict(N=96, tol=1e-6, scheme="bdf2"),
                dict(N=96, tol=1e-6, scheme="implicit")),
        targets=(3e-2, 1e-2, 5e-3, 1e-3, 3e-4)),
    "drops": dict(
        scene=dict(kind="drop", W=10.0, Ca=0.3, dx0=4.0), T=5.0,
        ours=dict(N=(40, 48, 64), tol=(1e-3, 1e-4, 1e-5, 1e-6)),
        paper_dt={40: (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4),
                  48: (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4),
                  64: (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4)},
        reference=dict(N=96, tol=1e-7, scheme="bdf2"),
        checks=(dict(N=64, tol=1e-7, scheme="bdf2"), dict(N=96, tol=1e-6, scheme="bdf2"),
                dict(N=96, tol=1e-6, scheme="implicit")),
        targets=(1e-2, 5e-3, 1e-3, 3e-4, 1e-4)),
    "held": dict(
        scene=dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.5),
        ours=dict(N=(40, 48, 64), tol=(1e-3, 1e-4, 1e-5)),
        paper={1e-4: (48, 96), 1e-3: (40, 48, 64, 96)},
        # step doubling: a held pair's ΔU under BDF2 moves by ~1 % from tol 1e-5 to 1e-6
        reference=dict(N=96, tol=1e-6, scheme="implicit"),
        checks=(dict(N=64, tol=1e-6, scheme="implicit"), dict(N=96, tol=1e-5, scheme="implicit"),
                dict(N=96, tol=1e-7, scheme="bdf2")),
        targets=(3e-2, 1e-2, 3e-3, 1e-3)),
}
QUICK = {
    "vesicles": dict(T=0.5, ours=dict(N=(40,), tol=(1e-3, 1e-4)), paper={1e-3: (40,)},
                     reference=dict(N=48, tol=1e-6, scheme="bdf2"),
                     checks=(dict(N=48, tol=1e-5, scheme="bdf2"),)),
    "drops": dict(T=0.5, ours=dict(N=(40,), tol=(1e-3, 1e-4)), paper_dt={40: (1e-2, 3e-3)},
                  reference=dict(N=48, tol=1e-6, scheme="bdf2"),
                  checks=(dict(N=48, tol=1e-5, scheme="bdf2"),)),
    "held": dict(ours=dict(N=(40,), tol=(1e-3,)), paper={1e-3: (40,)},
                 reference=dict(N=40, tol=1e-5, scheme="bdf2"),
                 checks=(dict(N=40, tol=1e-4, scheme="bdf2"),)),
}


def measure(scene: dict, T: float | None) -> dict:
    """One run of ``scene`` (a full Scene's keywords): the displacement to ``T`` with the area
    and perimeter errors at ``T``, or (``T`` None) the held pair's settled ΔU. Wall time, explicit
    or accepted steps, and why it stopped, if it did."""
    w0 = time.perf_counter()
    out = {k: scene[k] for k in ("scheme", "N", "tol", "dt", "tau_tens") if k in scene}
    paper = scene["scheme"] == "paper"
    simulation.AREA_TOL = PAPER_MEASURE_TOL if paper else AREA_TOL
    simulation.PERIMETER_TOL = PAPER_MEASURE_TOL if paper else PERIMETER_TOL
    try:
        if T is None:
            h = hold_pair(Scene(**scene))
            sim = h.simulation
            out.update(value=h.delta_u, settling_error=h.error, settled=h.settled, t=h.t)
        else:
            sim = Simulation(Scene(**scene, t_end=T))
            dx0 = sim.delta_x()
            if not sim.advance(T):
                raise sim.stopped  # type: ignore[misc]
            out.update(value=sim.delta_x() - dx0, t=sim.state.t)
        out["ok"] = True
    except Exception as exc:  # a blown-up explicit run, a stopped one: listed, not fatal
        out.update(ok=False, stopped=f"{type(exc).__name__}: {exc}")
        return {**out, "wall_s": time.perf_counter() - w0}
    h = sim.history
    out.update(wall_s=time.perf_counter() - w0,
               area_err=float(h.column("area_err")[-1]),
               perimeter_err=float(h.column("perimeter_err")[-1]),
               steps=round(sim.state.t / sim.dt) if paper else len(h) - 1)
    return out


def compared(scene: dict, T: float | None, ref: dict) -> dict:
    """``measure``, with the error against ``ref`` (relative for a held pair's ΔU), printed."""
    r = measure(scene, T)
    if r["ok"]:
        scale = abs(ref["value"]) if T is None else 1.0
        r["error"] = abs(r["value"] - ref["value"]) / scale
    log(r)
    return r


def paper_dt(scene: dict, N: int, tau_tens: float) -> float:
    """The paper scheme's linear stability bound for this scene's initial shapes."""
    sim = Simulation(Scene(**scene, N=N, scheme="paper", tau_tens=tau_tens))
    return paper_scheme.stable_dt(sim.state.curves, sim.kind, 1.0 / tau_tens)


def log(r: dict) -> None:
    label = " ".join(f"{k}={r[k]:g}" if isinstance(r[k], float) else f"{k}={r[k]}"
                     for k in ("scheme", "N", "tol", "tau_tens", "dt") if k in r)
    if not r["ok"]:
        print(f"  {label}: stopped ({r['stopped'][:120]}), {r['wall_s']:.1f} s", flush=True)
        return
    print(f"  {label}: value {r['value']:.9f}, error {r['error']:.2e}, area "
          f"{r['area_err']:.1e}, perimeter {r['perimeter_err']:.1e}, {r['steps']} steps, "
          f"{r['wall_s']:.1f} s", flush=True)


def spring_runs(base: dict, T: float | None, tau: float, N: int, ref: dict) -> list:
    """The paper's scheme on vesicles at spring time ``tau`` and ``N`` nodes, at the largest of
    ``PAPER_MARGINS`` × its stability bound that does not blow up (every try listed)."""
    bound = paper_dt(base, N, tau)
    runs = []
    for m in PAPER_MARGINS:
        r = compared({**base, "scheme": "paper", "N": N, "tau_tens": tau, "dt": m * bound}, T,
                     ref)
        r.update(margin=m, stable_dt=bound)
        runs.append(r)
        # a smaller step helps a blow-up, not the scheme's own area loss or stretch
        if r["ok"] or " error at t = " in r["stopped"]:
            break
    return runs


def add_paper_run(out: Path, name: str, tau: float, N: int) -> None:
    """One more paper-scheme setting for case ``name`` of ``out`` (``tau``: the spring time, or
    for drops the step), its headline recomputed."""
    d = json.loads(out.read_text())
    c = d["cases"][name]
    # compile and load the kernels and the table outside the timed run, as the reference's run
    # does for a full invocation
    Simulation(Scene(**c["scene"], N=N, scheme="paper", dt=1e-6)).step()
    t0 = time.perf_counter()
    if c["scene"]["kind"] == "drop":  # no springs: the value is the step
        c["paper"].append(compared({**c["scene"], "scheme": "paper", "N": N, "dt": tau}, c["T"],
                                   c["reference"]))
    else:
        c["paper"] += spring_runs(c["scene"], c["T"], tau, N, c["reference"])
    c.update(headline(c))
    report(c)
    what = "dt" if c["scene"]["kind"] == "drop" else "tau_tens"
    inv = {f"{name}: paper {what}={tau:g} N={N}": {
        "wall_time_s": time.perf_counter() - t0,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}
    c["invocation"] = c.get("invocation", []) + list(inv)
    write(out, d["cases"], {**d["invocations"], **inv})


def run_case(name: str, case: dict) -> dict:
    T = case.get("T")
    relative = T is None  # the held pair: ΔU's error relative to ΔU
    base = case["scene"]
    print(f"{name}: {base}" + ("" if T is None else f", T = {T:g} τc"), flush=True)
    ref = measure({**base, **case["reference"]}, T)
    if not ref["ok"]:
        raise RuntimeError(f"{name}: the reference stopped: {ref['stopped']}")
    checks = [measure({**base, **c}, T) for c in case["checks"]]
    unc = max((abs(c["value"] - ref["value"]) for c in checks if c["ok"]), default=math.nan)
    scale = abs(ref["value"]) if relative else 1.0
    ref.update(uncertainty=unc / scale, checks=checks)
    print(f"  reference {case['reference']}: {ref['value']:.10f}, uncertainty "
          f"{ref['uncertainty']:.1e} ({ref['wall_s']:.1f} s)", flush=True)
    ours = [compared({**base, "scheme": scheme, "N": N, "tol": tol}, T, ref)
            for scheme in ("implicit", "bdf2") for N in case["ours"]["N"]
            for tol in case["ours"]["tol"]]
    paper = []
    for tau, Ns in case.get("paper", {}).items():
        for N in Ns:
            paper += spring_runs(base, T, tau, N, ref)
    for N, dts in case.get("paper_dt", {}).items():
        paper += [compared({**base, "scheme": "paper", "N": N, "dt": dt}, T, ref) for dt in dts]
    out = {"scene": base, "T": T, "error": ("relative ΔU" if relative else
                                            "displacement ΔX(T) − ΔX(0), R"),
           "targets": list(case["targets"]), "reference": ref, "ours": ours, "paper": paper}
    out.update(headline(out))
    report(out)
    return out


def report(case: dict) -> None:
    for k, v in case["speedup_vs_paper"].items():
        v_any = case["speedup_vs_paper_any_run"][k]
        print(f"  at error {k}: {'—' if v is None else f'{v:.1f}×'} (any run: "
              f"{'—' if v_any is None else f'{v_any:.1f}×'})  {case['speedup_detail'][k]}",
              flush=True)


def conserving(r: dict, kind: str) -> bool:
    """Whether a run kept its area (and a vesicle its perimeter) within the Simulation's own
    limits (``simulation.AREA_TOL``, ``PERIMETER_TOL``: 1 %), the limits our runs are held to."""
    return r["ok"] and r["area_err"] <= AREA_TOL and (kind == "drop"
                                                      or r["perimeter_err"] <= PERIMETER_TOL)


def _cheapest(runs, goal):
    ok = [r for r in runs if r["ok"] and r["error"] <= goal]
    return min(ok, key=lambda r: r["wall_s"]) if ok else None


def speedups(ours, paper, targets, floor):
    """Per target: the paper's cheapest run reaching it (the faster τ_tens setting) over our
    cheapest, with the runs that ``paper`` holds."""
    out, detail = {}, {}
    keys = ("scheme", "N", "tol", "tau_tens", "dt", "wall_s", "error", "area_err",
            "perimeter_err")
    for target in targets:
        key = f"{target:g}"
        if target < floor:
            out[key], detail[key] = None, f"below the reference's uncertainty {floor:.1e}"
            continue
        o = _cheapest(ours, target)
        taus = sorted({r.get("tau_tens") for r in paper}, key=lambda v: (v is None, v))
        per_tau = {("none" if t is None else f"{t:g}"): _cheapest(
            [r for r in paper if r.get("tau_tens") == t], target) for t in taus}
        reached = [p for p in per_tau.values() if p is not None]
        if o is None or not reached:
            best = min((r["error"] for r in paper if r["ok"]), default=None)
            out[key] = None
            detail[key] = ("our runs do not reach it" if o is None else
                           "no run of the paper's scheme qualifies" if best is None else
                           f"the paper's scheme does not reach it (its best error {best:.2e})")
            continue
        p = min(reached, key=lambda r: r["wall_s"])
        out[key] = p["wall_s"] / o["wall_s"]
        detail[key] = {"ours": {k: o[k] for k in keys if k in o},
                       "paper": {k: p[k] for k in keys if k in p},
                       "paper_per_tau_tens": {t: None if r is None else r["wall_s"]
                                              for t, r in per_tau.items()}}
    return out, detail


def headline(case: dict) -> dict:
    """``speedup_vs_paper`` (the paper's runs that kept area and perimeter within 1 %) and
    ``speedup_vs_paper_any_run`` (every finished run, also those whose displacement is right by
    a cancellation of a large area loss against a large stretch: the W = 6 pair at N = 40,
    τ_tens = 1e-3 lands 2.4e-3 from the reference with 9 % area and 3 % perimeter errors, and
    its error grows to 0.11 as N rises to 120)."""
    kind, floor = case["scene"]["kind"], case["reference"]["uncertainty"]
    fair = [r for r in case["paper"] if r["ok"] and conserving(r, kind)]
    s, d = speedups(case["ours"], fair, case["targets"], floor)
    s_any, d_any = speedups(case["ours"], case["paper"], case["targets"], floor)
    return {"speedup_vs_paper": s, "speedup_detail": d, "speedup_vs_paper_any_run": s_any,
            "speedup_detail_any_run": d_any}


def plot(results: dict, html: Path, png: Path) -> None:
    from bokeh.layouts import row
    from bokeh.palettes import Category10
    from bokeh.plotting import figure

    figs = []
    for name, res in results.items():
        p = figure(title=f"{name}: {res['error']}", x_axis_type="log", y_axis_type="log",
                   width=560, height=720, x_axis_label="wall time (s)",
                   y_axis_label="error")
        colours = iter(Category10[10] * 3)
        lines = []
        for scheme in ("implicit", "bdf2"):
            for N in sorted({r["N"] for r in res["ours"]}):
                pts = [r for r in res["ours"] if r["ok"] and r["scheme"] == scheme
                       and r["N"] == N and r["error"] > 0]
                lines.append((f"{scheme}, N = {N} (over tol)", pts, "solid", "circle"))
        taus = sorted({r["tau_tens"] for r in res["paper"] if "tau_tens" in r})
        for tau in taus:  # vesicles: a line of constant τ_tens over N
            pts = [r for r in res["paper"] if r["ok"] and r.get("tau_tens") == tau]
            lines.append((f"paper, τ_tens = {tau:g} (over N)", pts, "dashed", "square"))
        for N in sorted({r["N"] for r in res["paper"] if "tau_tens" not in r}):  # drops
            pts = [r for r in res["paper"] if r["ok"] and "tau_tens" not in r and r["N"] == N]
            lines.append((f"paper, N = {N} (over Δt)", pts, "dashed", "square"))
        for label, pts, dash, marker in lines:
            pts = sorted((r for r in pts if r["error"] > 0), key=lambda r: r["wall_s"])
            if not pts:
                continue
            c = next(colours)
            xs, ys = [r["wall_s"] for r in pts], [r["error"] for r in pts]
            p.line(xs, ys, color=c, line_dash=dash, legend_label=label)
            p.scatter(xs, ys, color=c, marker=marker, size=7, legend_label=label)
            if "τ_tens" in label:  # which N each point of a constant-τ_tens line is
                p.text(xs, ys, text=[f"{r['N']}" for r in pts], text_font_size="7pt",
                       text_color=c, x_offset=4, y_offset=-2)
        if res["T"] is not None:
            p.line([1e-1, 1e4], [PAPER_PRECISION] * 2, color="black", line_width=2,
                   legend_label="paper's stated precision (5e-3 R)")
        p.line([1e-1, 1e4], [res["reference"]["uncertainty"]] * 2, color="grey",
               line_dash="dotted", legend_label="reference uncertainty")
        p.legend.label_text_font_size = "8pt"
        p.legend.spacing = 0
        p.add_layout(p.legend[0], "below")  # outside the data
        figs.append(p)
    save_page(row(*figs), "pairflow work-precision", html, png, 580 * len(figs) + 40, 760)


def save_page(layout, title: str, html: Path, png: Path, width: int, height: int) -> None:
    """Bokeh ``layout`` to a self-contained ``html`` and, through Debian's chromium, a ``png``
    screenshot of it (also used by ``steady.py``)."""
    from bokeh.io import output_file, save

    output_file(html, title=title)
    save(layout, filename=html, resources="inline")
    try:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                   args=["--headless", "--no-sandbox", "--disable-gpu"])
            page = b.new_page(viewport={"width": width, "height": height})
            page.goto(html.resolve().as_uri())
            page.wait_for_timeout(1500)
            page.screenshot(path=str(png))
            b.close()
    except Exception as e:  # the HTML is the result; the PNG is a convenience
        print(f"PNG not written ({type(e).__name__}: {e})")


def write(out: Path, cases: dict, invocation: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "error_metric": "displacement",
        "paper_tau_tens": list(TAU_TENS),
        "paper_precision": PAPER_PRECISION,
        "speedup_vs_paper": {k: c["speedup_vs_paper"] for k, c in cases.items()},
        "cases": cases,
        "invocations": invocation,
        "machine_note": "one process per invocation on a 2-core machine, runs one after the "
                        "other, BLAS on one thread; ratios are within one case (one process); "
                        "absolute rates differ between machines by x3-4",
    }, indent=1, default=lambda v: None if isinstance(v, float) and math.isnan(v) else v))
    plot(cases, out.with_suffix(".html"), out.with_suffix(".png"))
    print(f"wrote {out}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a minute: tiny horizons, few runs")
    ap.add_argument("--parts", nargs="+", choices=list(CASES), default=list(CASES))
    ap.add_argument("--merge", nargs="+", type=Path, metavar="JSON",
                    help="write --out from the cases of these files, a later file's case "
                         "replacing an earlier one's (runs nothing)")
    ap.add_argument("--add-paper", nargs=3, metavar=("CASE", "TAU_TENS", "N"),
                    help="run the paper's scheme at one more (tau_tens, N) for CASE of --out (for "
                         "drops: (dt, N)) and add it there, the headline recomputed")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "work_precision.json"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.add_paper:
        add_paper_run(out, args.add_paper[0], float(args.add_paper[1]), int(args.add_paper[2]))
        return
    if args.merge:
        cases, inv = {}, {}
        for f in args.merge:  # a later file's case replaces an earlier one's
            d = json.loads(f.read_text())
            for k, c in d["cases"].items():
                # the headline again, from the stored runs, with this file's targets
                c = {**c, "targets": list(CASES[k]["targets"]),
                     "invocation": list(d["invocations"])}
                c.update(headline(c))
                print(k)
                report(c)
                cases[k] = c
            inv.update(d["invocations"])
        write(out, {k: cases[k] for k in CASES if k in cases}, inv)
        return
    t0 = time.perf_counter()
    cases = {}
    for name in args.parts:
        cases[name] = run_case(name, {**CASES[name], **(QUICK[name] if args.quick else {})})
    inv = {"+".join(args.parts): {
        "quick": args.quick, "wall_time_s": time.perf_counter() - t0,
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}
    write(out, cases, inv)


if __name__ == "__main__":
    main()
