"""What the worker hands to the page: a :class:`Frame` of plain arrays, built off the document's
thread from a :class:`~app.explorer.run.RunState` (Bokeh models are touched on the document's
thread only, by :mod:`app.explorer.plots`).

Building a frame also decides whether it carries new streamlines: paused, once on the fine
grid; running, on the coarse grid and at most :data:`FIELD_SHARE` of the worker's time. The
fine field takes a second or more on a loaded host: with ``defer_fine`` a frame that carries new
ΔX(t) points goes without it, and the fine streamlines follow in the next frame, so that Pause
shows the last points at once.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pairflow.solver.flowfield import box_half_height, pair_velocity
from pairflow.solver.greens import is_unbounded

from . import streamlines
from .run import RunState
from .status import RunStatus

FIELD_SHARE = 0.25
"""While running, streamlines take at most this share of the worker's time (the field costs
20-50 ms; computed every frame it would slow the run down by half)."""


@dataclass
class Frame:
    """What the page needs to draw one moment of a run (plain data, built off the doc thread).

    ``reset``: a new simulation began, clear the series first. ``points``: the ΔX(t) and
    diagnostics points decimated since the previous frame. ``contours`` and ``field`` are in the
    frame co-moving with the pair. ``status`` and ``message``: see :class:`RunStatus`.
    """

    seq: int
    reset: bool
    t: float
    contours: list[np.ndarray]
    points: dict[str, np.ndarray]
    status: RunStatus
    message: str
    stats: dict
    W: float | None
    window: tuple[float, float]
    half_height: float
    field: streamlines.Field | None = None


def fit_window(nodes: np.ndarray, W: float | None,
               old: tuple[float, float] | None) -> tuple[float, float]:
    """The x1 range shown (co-moving frame): the particles' ``nodes`` plus a margin of about W
    on each side; it only grows, so that the view holds still while the pair drifts apart."""
    margin = 4.0 if is_unbounded(W) else max(3.0, 0.75 * W)
    lo, hi = float(nodes[:, 0].min()) - margin, float(nodes[:, 0].max()) + margin
    if old is not None:
        if lo >= old[0] + 0.25 * margin and hi <= old[1] - 0.25 * margin:
            return old
        lo, hi = min(lo, old[0]), max(hi, old[1])
    half = max(-lo, hi)  # symmetric: the frame is centred on the pair
    return (-half, half)


def _streamlines(run: RunState, mode: str | None, running: bool) -> streamlines.Field | None:
    """New streamlines for this frame, or None (none asked for, or the last ones still do)."""
    sim = run.sim
    if mode is None or sim is None:
        run.field_dirty = False
        return None
    now = time.perf_counter()
    last = run.last_field
    if running:
        if last is not None and not run.field_dirty and (
                now - run.field_time < max(0.1, last.seconds / FIELD_SHARE)):
            return None
    elif not run.field_dirty:
        return None
    st = sim.state
    forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers, strict=True)]
    assert run.window is not None
    f = streamlines.compute(st.curves, forces, sim.greens, run.scene.Ca, mode, run.window,
                            fine=not running, U_pair=pair_velocity(sim.history))
    run.field_time = now
    run.field_dirty = running  # paused: once, fine; running: a fine one follows on pause
    run.last_field = f
    return f


def build_frame(run: RunState, seq: int, field_mode: str | None,
                defer_fine: bool = False) -> Frame:
    """The frame numbered ``seq``: it takes the points and the reset flag the run had pending
    (``defer_fine``: see the module's docstring; the run's ``field_dirty`` then stays set)."""
    running = run.status == RunStatus.RUNNING
    points = run.series.drain(last=not running)
    reset, run.reset_pending = run.reset_pending, False
    run.dirty = False
    sim = run.sim
    if sim is None:
        return Frame(seq, reset, 0.0, [], points, run.status, run.message, {}, run.scene.W,
                     (-1.0, 1.0), 1.0, None)
    st = sim.state
    nodes = np.concatenate([c.nodes for c in st.curves])
    run.window = fit_window(nodes, run.scene.W, run.window)
    if defer_fine and not running and run.field_dirty and len(points["t"]):
        field = None
    else:
        field = _streamlines(run, field_mode, running)
    row = sim.history.rows[-1]
    cols = dict(zip(type(sim.history).COLUMNS, row, strict=True))
    nan = float("nan")
    steps_s, tau_s = run.rates.rates() if running else (nan, nan)
    flow = field.flow if field is not None else None
    stats = dict(cols, steps=run.n_steps, steps_per_s=steps_s, tau_per_s=tau_s,
                 rejected=sim.rejected, offset=st.offset, N=run.scene.N,
                 field_seconds=flow.seconds if flow is not None else nan,
                 wall_flux=flow.wall_flux if flow is not None else nan,
                 U_pair=flow.U_pair if flow is not None else nan)
    return Frame(seq, reset, st.t, [c.nodes.copy() for c in st.curves], points, run.status,
                 run.message, stats, run.scene.W, run.window,
                 box_half_height(run.scene.W, nodes), field)
