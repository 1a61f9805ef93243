"""The precomputed phase diagrams and the data the "Phase diagram" view draws from them.

- The diagrams are precomputed (:class:`solver.phase_diagram.PhaseDiagram` as JSON,
  ``static/phase_diagram_<kind>_Ca<Ca:g>.json``): a full diagram costs tens of minutes of CPU,
  far too much to compute per session. The directory is :data:`STATIC_DIR` (the installed data
  package :mod:`pairflow.static`), or the environment variable ``PAIRFLOW_STATIC_DIR``
  (:data:`STATIC_ENV`) when set (tests, deployments that keep the data elsewhere). Of the
  diagrams there, the view shows the one of the scene's kind with the nearest Ca (nearest in
  log Ca: the diagrams span decades of Ca).
- The data for the view's Bokeh sources are built by pure functions (tested without figures):
  the branch points with their errors, one line per stability, the folds, a recomputed scan's
  zeros and samples.

Everything is in the solver's units (R): a diagram is a map of dimensionless parameters.
"""
from __future__ import annotations

import functools
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pairflow.solver.branches import WidthScan
from pairflow.solver.diagram_states import DiagramStates, states_path
from pairflow.solver.diagram_states import load as load_states
from pairflow.solver.greens import is_unbounded
from pairflow.solver.phase_diagram import PhaseDiagram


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
SCAN_COLOUR = "#1b9e77"


# ---- the precomputed diagrams ---------------------------------------------------------------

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


def states_of(f: DiagramFile) -> DiagramStates | None:
    """The stationary states stored beside a Newton diagram (``solver.diagram_states``), from
    which "Recompute this W" continues; None if the diagram has none or they cannot be read
    (the scan of the width then computes it instead)."""
    path = states_path(f.path)
    try:
        st = path.stat()
        return _read_states(str(path), st.st_mtime_ns, st.st_size)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None


@functools.lru_cache(maxsize=8)
def _read_states(path: str, mtime_ns: int, size: int) -> DiagramStates:
    return load_states(path)


def nearest(files: list[DiagramFile], kind: str, Ca: float) -> DiagramFile | None:
    """The diagram of ``kind`` whose Ca is nearest ``Ca`` in log scale (ties: the smaller Ca)."""
    same = [f for f in files if f.diagram.kind == kind]
    return min(same, key=lambda f: (abs(math.log(f.diagram.Ca / Ca)), f.diagram.Ca),
               default=None)


# ---- data for the sources (pure: tested without figures) ----------------------------------------

def _err_text(e: float) -> str:
    return f"{e:.2g}" if math.isfinite(e) else "? (not estimated)"


def _same(a: float, b: float) -> bool:
    """The same W or ΔX of one stationary point, written in two lists of a diagram file."""
    return abs(a - b) <= 1e-9 * max(1.0, abs(a))


def point_rates(d: PhaseDiagram, W: float, delta_x: float,
                stable: bool) -> tuple[float, list | None]:
    """The stability numbers of the diagram's stationary point (W, ΔX): its pair rate dΔU/dΔX
    (1/τc; the eigenvalue of the pair mode) and its leading resolved shape eigenvalue
    ``[re, im]`` (1/τc), each NaN / None where the diagram has none. The rate is the one of the
    point's entry in ``eigenvalues`` (diagrams solved by Newton), else the slope of ΔU at the
    scan's zero of that stability (held-relaxation diagrams measure it from their samples; at
    a double zero two zeros of opposite stability share one ΔX); shape eigenvalues come only
    from Newton diagrams computed with spectra."""
    rate, shape = math.nan, None
    here = [e for e in d.eigenvalues
            if _same(float(e.get("W", math.nan)), W)
            and _same(float(e.get("delta_x", math.nan)), delta_x)]
    # at a double zero two entries share (W, ΔX): the one of the point's stability
    here.sort(key=lambda e: e.get("stable", (e.get("pair_rate") or 0.0) < 0) != stable)
    if here:
        r = here[0].get("pair_rate")
        rate = float(r) if r is not None else math.nan
        modes = here[0].get("shape") or []
        shape = max(modes, key=lambda m: m[0]) if modes else None
    if math.isnan(rate):
        for scan in d.scans:
            if scan.W is not None and _same(scan.W, W):
                for z in scan.zeros:
                    if _same(z.delta_x, delta_x) and bool(z.stable) == bool(stable):
                        rate = z.slope
    return rate, shape


def rate_text(rate: float, stable: bool | None = None) -> str:
    """A pair rate for a tooltip, with the time a pair takes to relax back (stable) or away;
    a rate whose sign contradicts the point's stability (``stable``) says so."""
    if not math.isfinite(rate):
        return "not in this diagram"
    if rate == 0.0:
        return "0 /τc"
    text = (f"{rate:.2e} /τc ({'relaxes' if rate < 0 else 'departs'} in ~{1 / abs(rate):.3g} "
            "τc)")
    if stable is not None and (rate < 0) != bool(stable):
        text += (f"; its sign contradicts the stability found ({'stable' if stable else 'unstable'}"
                 ", from ΔU's sign change)")
    return text


def shape_text(mode: list | None) -> str:
    if mode is None:
        return "not computed for this diagram"
    re, im = float(mode[0]), float(mode[1])
    return (f"{re:.3g} {'±' if im else ''}{f'{abs(im):.3g}i ' if im else ''}/τc"
            f" ({'decays' if re < 0 else 'grows'})")


def branch_points(d: PhaseDiagram | None) -> dict:
    """One row per point of every W-branch; an error never estimated (inf) draws no whisker;
    each point's pair rate and leading shape eigenvalue (:func:`point_rates`) as text."""
    rows = [] if d is None else [(b, w, x, e) for b in d.branches if b.along == "W"
                                 for w, x, e in b.points]
    rates = [point_rates(d, w, x, b.stable) for b, w, x, _ in rows] if d is not None else []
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
        "rate": np.array([r for r, _ in rates], dtype=float),
        "rate_text": [rate_text(r, b.stable) for (r, _), (b, _, _, _) in zip(rates, rows,
                                                                            strict=True)],
        "shape_text": [shape_text(m) for _, m in rates],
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


def fold_line_points(d: PhaseDiagram | None) -> dict:
    """The diagram's fold followed in Ca (``PhaseDiagram.fold_line``), in increasing Ca."""
    rows = [] if d is None else sorted(d.fold_line, key=lambda r: r["Ca"])
    return {"Ca": np.array([r["Ca"] for r in rows], dtype=float),
            "W": np.array([r["W"] for r in rows], dtype=float),
            "delta_x": np.array([r["delta_x"] for r in rows], dtype=float)}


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
    placed = scan is not None and not is_unbounded(scan.W)
    zeros = scan.zeros if placed else []
    return {
        "W": np.full(len(zeros), scan.W if placed else np.nan),
        "delta_x": np.array([z.delta_x for z in zeros], dtype=float),
        "delta_u": np.zeros(len(zeros)),
        "error": np.array([z.error if math.isfinite(z.error) else np.nan for z in zeros],
                          dtype=float),
        "err_text": [_err_text(z.error) for z in zeros],
        "stable": [bool(z.stable) for z in zeros],
        "state": ["stable" if z.stable else "unstable" for z in zeros],
        "fill": [SCAN_COLOUR if z.stable else "white" for z in zeros],
        "rate_text": [rate_text(z.slope, z.stable) for z in zeros],
    }


def sample_points(scan: WidthScan | None) -> dict:
    samples = [] if scan is None else scan.samples
    return {"delta_x": np.array([s.delta_x for s in samples], dtype=float),
            "delta_u": np.array([s.delta_u for s in samples], dtype=float),
            "settled": ["yes" if s.settled else "no" for s in samples]}
