"""The state of one run as the explorer shows it: the simulation of one scene, its status, the
ΔX(t) points not yet sent, the step rates, the playback pace and the last streamlines.

A :class:`RunState` is built for each scene the worker starts and touched by the worker's thread
only (commands from other threads reach it through :class:`~app.explorer.worker.Worker`); it
knows nothing of threads, slots or documents. The solver keeps to one BLAS thread inside
``Simulation.step``, whatever thread calls it.
"""
from __future__ import annotations

import io
import math
import time
import traceback
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from pairflow.solver.analysis import Approach, distance_to_stationary, relaxation_time
from pairflow.solver.simulation import History, Simulation, SimulationStopped

from .status import RunStatus
from .streamlines import Field

DECIMATE_LOG10 = 1e-3
"""A ΔX(t) point is sent when log10 t has advanced by this since the last one (≤ 1000 points a
decade: a log-time axis keeps the early transient, and 10⁵ steps stay a few thousand points)."""
SERIES = ("t", "delta_x", "delta_u", "area_err", "perimeter_err", "nu_err", "dt")
"""The columns of the ΔX(t) and diagnostics series sent to the page (solver History names)."""


class SeriesBuffer:
    """The History rows decimated in log t (:data:`DECIMATE_LOG10`) since the last frame, and
    the newest row when the run holds still (``drain(last=True)``): a paused run's series ends
    where its shapes are (the default run's t_end = 120 τc came 6.5e-4 decades after the last
    point kept, and its series ended at 119.82)."""

    def __init__(self) -> None:
        self._columns = [(n, History.COLUMNS.index(n)) for n in SERIES]
        self.pending: dict[str, list[float]] = {n: [] for n in SERIES}
        self._last_t: float | None = None
        self._skipped: tuple | None = None  # the newest row not kept

    def record(self, row: tuple) -> None:
        """Keep ``row`` (a History row) if log10 t has advanced enough since the last kept one."""
        t = row[0]
        if not t > 0:
            return
        if self._last_t is not None and (
                math.log10(t) - math.log10(self._last_t) < DECIMATE_LOG10):
            self._skipped = row
            return
        self._keep(row)

    def _keep(self, row: tuple) -> None:
        self._last_t, self._skipped = row[0], None
        for name, i in self._columns:
            self.pending[name].append(row[i])

    def drain(self, last: bool = False) -> dict[str, np.ndarray]:
        """The points kept since the last drain, as arrays (``last``: the newest row recorded
        too, once: a run that holds still adds one point per pause); the buffer starts empty."""
        if last and self._skipped is not None:
            self._keep(self._skipped)
        points = {k: np.asarray(v, dtype=float) for k, v in self.pending.items()}
        self.pending = {n: [] for n in SERIES}
        return points


@dataclass
class Rates:
    """Steps and τc per wall second over the last few seconds of running."""

    samples: deque = field(default_factory=lambda: deque(maxlen=64))

    def add(self, steps: int, t: float) -> None:
        self.samples.append((time.perf_counter(), steps, t))

    def clear(self) -> None:
        self.samples.clear()

    def rates(self) -> tuple[float, float]:
        now = time.perf_counter()
        recent = [s for s in self.samples if now - s[0] <= 3.0]
        if len(recent) < 2 or recent[-1][0] - recent[0][0] < 0.2:
            return float("nan"), float("nan")
        (w0, n0, t0), (w1, n1, t1) = recent[0], recent[-1]
        return (n1 - n0) / (w1 - w0), (t1 - t0) / (w1 - w0)


STEADY_TOL = 0.01
"""R: "Run to the steady state" stops within this of the stable stationary ΔX it approaches
(the shipped Ca = 10 diagram's error bars: 0.005 R at W = 20 to 0.095 R at W = 3)."""
STEADY_MAX_T = 30_000.0
"""τc: where it gives up (the paper's longest transient, W = 13's long branch, is 25 000 τc)."""


class RunState:
    """A fresh simulation of ``scene``; a scene the solver refuses leaves ``sim`` None and the
    status :attr:`RunStatus.ERROR` with the solver's message.

    ``dirty``: something a frame shows changed since the last frame; ``reset_pending``: the next
    frame starts the page's series afresh; ``field_dirty``: the streamlines are out of date.
    """

    def __init__(self, scene, want_run: bool = False):
        self.scene = scene
        self.series = SeriesBuffer()
        self.rates = Rates()
        self.pace: tuple[float, float, float] | None = None  # (speed, wall time, t) anchor
        self.n_steps = 0
        self.reached_end = False
        self.end_note = ""
        self.window: tuple[float, float] | None = None
        self.reset_pending = True
        self.dirty = True
        self.field_dirty = True
        self.last_field: Field | None = None
        self.field_time = 0.0
        self.sim: Simulation | None = None
        try:
            self.sim = Simulation(scene)
        except (ValueError, NotImplementedError, SimulationStopped) as exc:
            self.status, self.message = RunStatus.ERROR, f"{type(exc).__name__}: {exc}"
            return
        self.status = RunStatus.STARTING if want_run else RunStatus.PAUSED
        self.message = ""
        self.series.record(self.sim.history.rows[-1])

    # ---- status ------------------------------------------------------------------------------
    def set_status(self, status: RunStatus, message: str = "") -> None:
        if (status, message) != (self.status, self.message):
            self.status, self.message = status, message
            self.dirty = True

    def fail(self, exc: Exception) -> None:
        """Show ``exc`` (a bug or a kernel failure) as the run's error, with its traceback."""
        self.status = RunStatus.ERROR
        self.message = (f"{type(exc).__name__}: {exc}".strip() + "\n\n"
                        + traceback.format_exc(limit=3))
        self.dirty = True
        self.field_dirty = False  # the field may be what failed: do not retry it every round

    def begin_running(self) -> None:
        """Entering RUNNING: the rates and the pace start again, the t_end note goes."""
        if self.status != RunStatus.RUNNING:
            self.rates.clear()
            self.pace = None
            self.end_note = ""
        self.set_status(RunStatus.RUNNING)

    def wants_frame(self, field_mode: str | None) -> bool:
        return (self.dirty or self.reset_pending
                or (self.field_dirty and field_mode is not None))

    # ---- stepping ----------------------------------------------------------------------------
    def step_once(self) -> bool:
        """One solver step (landing on t_end the first time); False if the solver refused."""
        sim = self.sim
        assert sim is not None
        max_dt = None if self.reached_end else max(self.scene.t_end - sim.state.t, 1e-12)
        ok = sim.step(max_dt=max_dt)
        if ok:
            self.n_steps += 1
            self.series.record(sim.history.rows[-1])
            self.dirty = True
        return ok

    def check_t_end(self) -> bool:
        """True once, when the run first reaches the scene's t_end (the run then pauses)."""
        if self.reached_end or self.sim is None:
            return False
        if self.sim.state.t < self.scene.t_end - 1e-12:
            return False
        self.reached_end = True
        self.end_note = f"reached t_end = {self.scene.t_end:g} τc; Run continues past it"
        return True

    def approach(self) -> Approach:
        """Where the pair is heading (:func:`~solver.analysis.distance_to_stationary`, fitted
        after the initial shape relaxation)."""
        assert self.sim is not None
        cols = History.COLUMNS
        # one conversion of up to HISTORY_CAP rows, not one per column: this runs every frame
        rows = np.array(self.sim.history.rows, dtype=float)
        return distance_to_stationary(*(rows[:, cols.index(k)] for k in ("t", "delta_x",
                                                                         "delta_u")),
                                      relaxation_time(self.scene.Ca))

    def steady_check(self) -> tuple[bool, str]:
        """Whether a run to the steady state is over (within ``STEADY_TOL`` of a stable
        stationary ΔX, or at ``STEADY_MAX_T``), and what to say of where it is."""
        assert self.sim is not None
        a = self.approach()
        x, t = self.sim.delta_x(), self.sim.state.t
        if a.settled(STEADY_TOL):
            return True, (f"steady at t = {t:.5g} τc: ΔX = {x:.5g} R, {abs(a.remaining):.1g} R "
                          f"from its stationary value {x + a.remaining:.5g} (approached at "
                          f"{-a.rate:.2g}/τc)")
        if t >= STEADY_MAX_T:
            return True, (f"not steady by t = {STEADY_MAX_T:g} τc (ΔX = {x:.5g} R): no stable "
                          "stationary ΔX within reach; Run continues")
        if a.credible:
            return False, (f"heading for ΔX ≈ {x + a.remaining:.4g} R, {abs(a.remaining):.2g} R "
                           "to go")
        u = self.sim.history.rows[-1][2]
        return False, (f"no stationary ΔX in sight yet (ΔX = {x:.4g} R, ΔU = {u:.2g} R/τc)")

    def pace_wait(self, speed: float) -> float:
        """Seconds to wait so that the run keeps to ``speed`` τc per wall second (0: step now;
        ``inf``: never wait). A new speed re-anchors the pace."""
        if not math.isfinite(speed) or self.sim is None:
            return 0.0
        now, t = time.perf_counter(), self.sim.state.t
        if self.pace is None or self.pace[0] != speed:
            self.pace = (speed, now, t)
        _, w0, t0 = self.pace
        ahead = (t - t0) - speed * (now - w0)
        return ahead / speed if ahead > 0 else 0.0

    # ---- exports (any thread: they copy what they read) --------------------------------------
    def history_csv(self) -> str:
        """The run's full history (every step the solver kept) as CSV, in R and τc."""
        if self.sim is None:
            return ""
        buf = io.StringIO()
        self.sim.history.to_csv(buf)  # the same file as a headless run's history.csv
        return buf.getvalue()

    def snapshot_arrays(self) -> dict[str, np.ndarray]:
        """The current shapes (co-moving and lab frame) and the last streamlines' field."""
        out: dict[str, np.ndarray] = {}
        if self.sim is None:
            return out
        st = self.sim.state
        out["t"] = np.array(st.t)
        out["offset"] = np.array(st.offset)
        for i, c in enumerate(st.curves):
            out[f"contour_{i}"] = c.nodes.copy()
            out[f"contour_{i}_lab"] = c.nodes + [st.offset, 0.0]
            out[f"tension_{i}"] = np.asarray(st.multipliers[i]).copy()
        f = self.last_field
        if f is not None:
            flow = f.flow
            out.update(field_mode=np.array(flow.mode), field_x1=flow.x1, field_x2=flow.x2,
                       psi=flow.psi, speed=flow.speed, levels=f.levels,
                       U_pair=np.array(flow.U_pair))
        return out
