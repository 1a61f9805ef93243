"""One session's simulation worker: a thread that steps a :class:`solver.simulation.Simulation`
and hands frames to the session's document.

Bokeh models may only be touched on their session's thread, so the worker never does: it builds
a :class:`Frame` (plain arrays) and asks ``schedule`` to run :meth:`Worker._deliver_latest` on
the document's thread (in a session, ``doc.add_next_tick_callback`` on a ``doc`` captured in
session code). At most one frame is in flight: while the document has not taken the last one the
worker keeps stepping and the new ΔX(t) points pile up for the next frame, so nothing is lost and
a slow browser only lowers the frame rate. ``schedule=None`` delivers at once on the calling
thread: unit tests drive :meth:`Worker.process` synchronously, without a thread or a document.

The solver's compiled kernels release the GIL (``nogil=True``), so stepping in a thread leaves
the server's event loop free. Running workers hold a slot of :data:`app.explorer.slots.SLOTS`
(the host-wide cap); a paused one gives its slot back.
"""
from __future__ import annotations

import math
import threading
import time
import traceback
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pairflow.solver.simulation import Simulation, SimulationStopped

from . import streamlines
from .slots import SLOTS, RunSlots

FRAME_INTERVAL = 0.05
"""Seconds between frames while running (≤ 20 frames/s: smooth, and cheap for the browser)."""
DECIMATE_LOG10 = 1e-3
"""A ΔX(t) point is sent when log10 t has advanced by this since the last one (≤ 1000 points a
decade: a log-time axis keeps the early transient, and 10⁵ steps stay a few thousand points)."""
FIELD_SHARE = 0.25
"""While running, streamlines take at most this share of the worker's time (the field costs
20-50 ms; computed every frame it would slow the run down by half)."""
SERIES = ("t", "delta_x", "delta_u", "area_err", "perimeter_err", "nu_err", "dt")
"""The columns of the ΔX(t) and diagnostics series sent to the page (solver History names)."""

_REGISTRY: weakref.WeakSet[Worker] = weakref.WeakSet()
_REGISTRY_LOCK = threading.Lock()


def live_workers() -> list[Worker]:
    """The workers whose thread has started and not yet been stopped (all sessions)."""
    with _REGISTRY_LOCK:
        return list(_REGISTRY)


@dataclass
class Frame:
    """What the page needs to draw one moment of a run (plain data, built off the doc thread).

    ``reset``: a new simulation began, clear the series first. ``points``: the ΔX(t) and
    diagnostics points decimated since the previous frame. ``contours`` and ``field`` are in the
    frame co-moving with the pair. ``status`` is one of "starting", "queued", "running", "paused",
    "stopped" (the solver stopped the run: ``message`` has its reason and hint), "error".
    """

    seq: int
    reset: bool
    t: float
    contours: list[np.ndarray]
    points: dict[str, np.ndarray]
    status: str
    message: str
    stats: dict
    W: float | None
    window: tuple[float, float]
    half_height: float
    field: streamlines.Field | None = None


@dataclass
class _Rates:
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


class Worker:
    """Steps one scene; commands (:meth:`run`, :meth:`pause`, :meth:`step`, :meth:`reset`,
    :meth:`set_field`, :meth:`set_speed`, :meth:`stop`) may come from any thread.

    ``deliver(frame)`` draws a frame (on the document's thread); ``schedule(fn)`` runs ``fn``
    there (``None``: now, on the calling thread).
    """

    def __init__(self, scene, deliver: Callable[[Frame], None],
                 schedule: Callable[[Callable[[], None]], None] | None = None,
                 slots: RunSlots = SLOTS, field_mode: str | None = "induced",
                 speed: float = math.inf):
        self._deliver = deliver
        self._schedule = schedule
        self.slots = slots
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._stop = False
        self._want_run = False
        self._steps = 0
        self._pending_scene = None
        self._field_mode = field_mode
        self._field_dirty = True
        self._speed = speed
        self._queued = False
        self._latest: Frame | None = None
        self._dirty = True
        self._seq = 0
        self.frames_delivered = 0
        self.sim: Simulation | None = None
        self.scene = None
        self.last_field: streamlines.Field | None = None
        self._field_time = 0.0
        self._status, self._message, self._end_note = "", "", ""
        self._rebuild(scene)

    # ---- commands (any thread) ---------------------------------------------------------------
    def start(self) -> Worker:
        """Start the thread (idle until :meth:`run` or :meth:`step`)."""
        with _REGISTRY_LOCK:
            _REGISTRY.add(self)
        self._thread = threading.Thread(target=self._loop, name="pairflow-worker", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        self._command(_want_run=True)

    def pause(self) -> None:
        self._command(_want_run=False, _field_dirty=True)

    def step(self, n: int = 1) -> None:
        """Pause, then take ``n`` steps."""
        with self._cond:
            self._want_run = False
            self._steps += n
            self._cond.notify_all()
        if self._thread is None and not self._stop:
            self.process()

    def reset(self, scene) -> None:
        """Start over from ``scene`` (validated :class:`solver.scene.Scene`), keeping run/pause."""
        self._command(_pending_scene=scene)

    def set_field(self, mode: str | None) -> None:
        """Which streamlines to compute (one of ``streamlines.MODES``), None for none."""
        if mode is None:
            self.last_field = None
        self._command(_field_mode=mode, _field_dirty=True, _dirty=True)

    def set_speed(self, tau_per_second: float) -> None:
        """Cap the simulated τc per wall second (``inf``: as fast as the solver goes)."""
        self._command(_speed=float(tau_per_second))
        self._pace = None

    def stop(self, timeout: float = 10.0) -> None:
        """Stop and join the thread; the worker is then inert."""
        self._command(_stop=True, _want_run=False)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self.slots.release(self)
        with _REGISTRY_LOCK:
            _REGISTRY.discard(self)

    @property
    def running(self) -> bool:
        return self._want_run

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _command(self, **changes) -> None:
        with self._cond:
            for k, v in changes.items():
                setattr(self, k, v)
            self._cond.notify_all()
        if self._thread is None and not self._stop:
            self.process(max_steps=0)  # synchronous mode: apply resets and pauses at once

    # ---- the loop (worker thread) ------------------------------------------------------------
    def _has_work(self) -> bool:
        return (self._stop or self._pending_scene is not None or self._want_run
                or self._steps > 0 or (self._wants_frame() and not self._queued))

    def _wants_frame(self) -> bool:
        return (self._dirty or self._reset_pending
                or (self._field_dirty and self._field_mode is not None))

    def _loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(self._has_work, timeout=0.5)
                if self._stop:
                    break
            self.process()
        self.slots.release(self)

    def process(self, max_steps: int | None = None) -> None:
        """One round of work: apply a reset, run for one frame interval (at most ``max_steps``
        steps) or the requested single steps, then publish a frame if the last one was taken.

        Never raises: an exception is shown in the page as status "error" and the worker stays
        usable (Reset starts over).
        """
        try:
            self._process(max_steps)
        except Exception as exc:  # a bug or a kernel failure must not kill the session
            with self._cond:
                self._want_run = False
            self._status, self._message = "error", (
                f"{type(exc).__name__}: {exc}".strip() + "\n\n" + traceback.format_exc(limit=3))
            self.slots.release(self)
            self._dirty = True
            self._publish()

    def _process(self, max_steps: int | None) -> None:
        with self._cond:
            scene, self._pending_scene = self._pending_scene, None
            want_run, steps, self._steps = self._want_run, self._steps, 0
        if scene is not None:
            self._rebuild(scene)
        sim = self.sim
        if sim is None:
            want_run = False
        elif want_run and sim.stopped is None:
            wait = 0.2 if self._thread is not None else 0.0
            if not self.slots.acquire(self, timeout=wait):
                self._set_status("queued", self._queue_message())
                self._publish()
                return
            if self._status != "running":
                self._rates.clear()
                self._pace = None
                self._end_note = ""
            self._set_status("running", "")
            self._run_for(FRAME_INTERVAL, max_steps)
        else:
            self.slots.release(self)
            if steps and sim.stopped is None:
                for _ in range(steps if max_steps is None else min(steps, max_steps)):
                    if not self._step_once():
                        break
                self._field_dirty = True
        if sim is not None and sim.stopped is not None:
            with self._cond:
                self._want_run = False
            self.slots.release(self)
            s = sim.stopped
            self._set_status("stopped", f"{s.reason} at t = {s.t:.4g} τc — {s.detail}. {s.hint}")
        elif sim is not None and not self._want_run and self._status in ("running", "queued",
                                                                          "starting"):
            self.slots.release(self)
            self._set_status("paused", self._end_note)
        self._publish()

    def _run_for(self, seconds: float, max_steps: int | None) -> None:
        sim = self.sim
        # synchronous callers (tests) ask for a number of steps, the thread for a time slice
        deadline = time.perf_counter() + seconds if max_steps is None else math.inf
        n = 0
        while time.perf_counter() < deadline and (max_steps is None or n < max_steps):
            with self._cond:
                if self._stop or self._pending_scene is not None or not self._want_run:
                    break
            wait = self._pace_wait()
            if wait > 0:
                time.sleep(min(wait, 0.05) if self._thread else 0.0)
                if self._thread is None:
                    break
                continue
            if not self._step_once():
                break
            n += 1
            if not self._reached_end and sim.state.t >= self.scene.t_end - 1e-12:
                self._reached_end = True
                with self._cond:
                    self._want_run = False
                self._end_note = (f"reached t_end = {self.scene.t_end:g} τc; Run continues "
                                  "past it")
                break
        self._rates.add(self._n_steps, sim.state.t)

    def _pace_wait(self) -> float:
        """Seconds to wait so that the run keeps to the playback speed (0: step now)."""
        if not math.isfinite(self._speed):
            return 0.0
        now, t = time.perf_counter(), self.sim.state.t
        if self._pace is None:
            self._pace = (now, t)
        w0, t0 = self._pace
        ahead = (t - t0) - self._speed * (now - w0)
        return ahead / self._speed if ahead > 0 else 0.0

    def _step_once(self) -> bool:
        sim = self.sim
        max_dt = None if self._reached_end else max(self.scene.t_end - sim.state.t, 1e-12)
        ok = sim.step(max_dt=max_dt)
        if ok:
            self._n_steps += 1
            self._record(sim.history.rows[-1])
            self._dirty = True
        return ok

    def _record(self, row: tuple) -> None:
        t = row[0]
        if not t > 0:
            return
        if self._last_t is not None and math.log10(t) - math.log10(self._last_t) < DECIMATE_LOG10:
            return
        self._last_t = t
        for name, i in self._columns:
            self._pending[name].append(row[i])

    # ---- building and handing over frames ---------------------------------------------------
    def _rebuild(self, scene) -> None:
        """A fresh simulation of ``scene``; a scene the solver refuses shows as an error."""
        self.scene = scene
        self._reset_series()
        self._reached_end = False
        self._n_steps = 0
        self._rates = _Rates()
        self._pace = None
        self._field_dirty = True
        self._dirty = True
        self.last_field = None
        try:
            self.sim = Simulation(scene)
        except (ValueError, NotImplementedError, SimulationStopped) as exc:
            self.sim = None
            with self._cond:
                self._want_run = False
            self._status, self._message = "error", f"{type(exc).__name__}: {exc}"
            return
        self._status, self._message = ("starting" if self._want_run else "paused"), ""
        self._record(self.sim.history.rows[-1])
        self._window = self._fit_window(None)
        self._reset_pending = True

    def _reset_series(self) -> None:
        from pairflow.solver.simulation import History
        self._columns = [(n, History.COLUMNS.index(n)) for n in SERIES]
        self._pending = {n: [] for n in SERIES}
        self._last_t = None
        self._reset_pending = True

    def _set_status(self, status: str, message: str) -> None:
        if (status, message) != (self._status, self._message):
            self._status, self._message = status, message
            self._dirty = True

    def _queue_message(self) -> str:
        pos = self.slots.position(self)
        where = f"number {pos} in line" if pos else "waiting"
        return (f"{where}: {self.slots.running} of {self.slots.limit} simulations allowed on this "
                "host are running; this one starts when one of them pauses or closes")

    def _fit_window(self, old: tuple[float, float] | None) -> tuple[float, float]:
        """The x1 range shown (co-moving frame): the particles plus a margin of about W on each
        side; it only grows, so that the view holds still while the pair drifts apart."""
        nodes = np.concatenate([c.nodes for c in self.sim.state.curves])
        W = self.scene.W
        margin = max(3.0, 0.75 * W) if W is not None else 4.0
        lo, hi = float(nodes[:, 0].min()) - margin, float(nodes[:, 0].max()) + margin
        if old is not None:
            if lo >= old[0] + 0.25 * margin and hi <= old[1] - 0.25 * margin:
                return old
            lo, hi = min(lo, old[0]), max(hi, old[1])
        half = max(-lo, hi)  # symmetric: the frame is centred on the pair
        return (-half, half)

    def _field(self, running: bool) -> streamlines.Field | None:
        mode = self._field_mode
        if mode is None or self.sim is None:
            self._field_dirty = False
            return None
        now = time.perf_counter()
        if running:
            last = self.last_field
            if last is not None and not self._field_dirty and (
                    now - self._field_time < max(0.1, last.seconds / FIELD_SHARE)):
                return None
        elif not self._field_dirty:
            return None
        sim, st = self.sim, self.sim.state
        forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers)]
        f = streamlines.flow_field(
            st.curves, forces, sim.kernel, self.scene.Ca, self.scene.W, mode, self._window,
            streamlines.COARSE if running else streamlines.FINE,
            U_pair=streamlines.pair_velocity(sim.history),
            near_tol=streamlines.NEAR_TOL_COARSE if running else streamlines.NEAR_TOL_FINE)
        self._field_time = now
        self._field_dirty = running  # paused: once, fine; running: a fine one follows on pause
        self.last_field = f
        return f

    def _publish(self) -> None:
        """Hand the current state to the document unless a frame is still in flight."""
        with self._cond:
            if self._queued or self._stop:
                return
            if not self._wants_frame():
                return
            self._queued = True
        try:
            frame = self._frame()
        except Exception:
            with self._cond:
                self._queued = False
            raise
        self._latest = frame
        if self._schedule is None:
            self._deliver_latest()
            return
        try:
            self._schedule(self._deliver_latest)
        except Exception:  # the session is gone; on_session_destroyed stops us shortly
            with self._cond:
                self._queued = False

    def _frame(self) -> Frame:
        sim = self.sim
        self._seq += 1
        points = {k: np.asarray(v, dtype=float) for k, v in self._pending.items()}
        self._pending = {n: [] for n in SERIES}
        reset, self._reset_pending = self._reset_pending, False
        self._dirty = False
        if sim is None:
            return Frame(self._seq, reset, 0.0, [], points, self._status, self._message, {},
                         getattr(self.scene, "W", None), (-1.0, 1.0), 1.0, None)
        self._window = self._fit_window(self._window)
        running = self._status == "running"
        field = self._field(running)
        st = sim.state
        row = sim.history.rows[-1]
        cols = dict(zip(type(sim.history).COLUMNS, row))
        steps_s, tau_s = self._rates.rates() if running else (float("nan"), float("nan"))
        stats = dict(cols, steps=self._n_steps, steps_per_s=steps_s, tau_per_s=tau_s,
                     rejected=sim.rejected, offset=st.offset, N=self.scene.N,
                     field_seconds=field.seconds if field is not None else float("nan"),
                     wall_flux=field.wall_flux if field is not None else float("nan"),
                     U_pair=field.U_pair if field is not None else float("nan"))
        nodes = np.concatenate([c.nodes for c in st.curves])
        return Frame(self._seq, reset, st.t, [c.nodes.copy() for c in st.curves], points,
                     self._status, self._message, stats, self.scene.W, self._window,
                     streamlines.box_half_height(self.scene.W, nodes), field)

    def _deliver_latest(self) -> None:
        """Runs on the document's thread: draw the newest frame, then let the worker send more."""
        with self._cond:
            frame, self._latest = self._latest, None
            stopped = self._stop
        try:
            if frame is not None and not stopped:
                self._deliver(frame)
                self.frames_delivered += 1
        finally:
            with self._cond:
                self._queued = False
                self._cond.notify_all()

    # ---- exports (any thread: they copy what they read) --------------------------------------
    def history_csv(self) -> str:
        """The run's full history (every step the solver kept) as CSV, in R and τc."""
        if self.sim is None:
            return ""
        from pairflow.solver.simulation import History
        rows = list(self.sim.history.rows)
        lines = [",".join(History.COLUMNS)]
        lines += [",".join(f"{v:.17g}" for v in r) for r in rows]
        return "\n".join(lines) + "\n"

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
            out.update(field_mode=np.array(f.mode), field_x1=f.x1, field_x2=f.x2, psi=f.psi,
                       speed=f.speed, levels=f.levels, U_pair=np.array(f.U_pair))
        return out


def warm_up() -> float:
    """Run one step and one coarse field of a small scene so that Numba's kernels are loaded
    (from its cache, or compiled once) before the first session needs them; -> seconds taken."""
    from pairflow.solver.scene import Scene

    start = time.perf_counter()
    for W in (6.0, None):  # the channel kernel and the free-space one
        sim = Simulation(Scene(W=W, N=32, dx0=5.0, tol=1e-3))
        sim.step()
        st = sim.state
        forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers)]
        streamlines.flow_field(st.curves, forces, sim.kernel, 10.0, W, "co-moving", (-6.0, 6.0),
                               (16, 9), near_tol=streamlines.NEAR_TOL_COARSE)
    return time.perf_counter() - start
