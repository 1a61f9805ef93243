"""One session's simulation worker: a thread that steps the session's
:class:`~app.explorer.run.RunState` and hands frames to the session's document.

Bokeh models may only be touched on their session's thread, so the worker never does: it builds
a :class:`~app.explorer.frames.Frame` (plain arrays), puts it in a
:class:`~app.explorer.mailbox.Mailbox` and asks ``schedule`` to run :meth:`Worker._deliver_latest`
on the document's thread (in a session, ``doc.add_next_tick_callback`` on a ``doc`` captured in
session code, wrapped by the page to hold a frame's changes into one message). At most one frame
waits: while the document has not taken the last one, or the tab has not yet applied the last
two (``pacer``, :mod:`.pacing`), the worker keeps stepping and the new ΔX(t) points pile up for
the next frame, so nothing is lost and a slow browser only lowers the frame rate.
``schedule=None`` delivers at once on the calling thread: unit tests drive
:meth:`Worker.process` synchronously, without a thread or a document.

The solver's compiled kernels release the GIL (``nogil=True``), so stepping in a thread leaves
the server's event loop free; ``Simulation.step`` keeps BLAS to one thread while it solves.
Running workers hold a slot of :data:`app.explorer.slots.SLOTS` (the host-wide cap), or take
turns on their tab's one slot (:class:`~app.explorer.slots.TabSlot`); a paused one gives its
slot back.
"""
from __future__ import annotations

import logging
import math
import threading
import time
import weakref
from collections.abc import Callable

from pairflow.solver.flowfield import flow_field
from pairflow.solver.simulation import Simulation

from . import streamlines
from .frames import Frame, build_frame
from .mailbox import Mailbox
from .pacing import FramePacer, Pacing
from .run import RunState
from .slots import SLOTS, Slots
from .status import RunStatus

__all__ = ["Worker", "FRAME_INTERVAL", "live_workers", "warm_up"]

log = logging.getLogger(__name__)

FRAME_INTERVAL = 0.05
"""Seconds between frames while running (≤ 20 frames/s: smooth, and cheap for the browser)."""
FAST_FORWARD_INTERVAL = 1.0
"""Seconds between frames while fast-forwarding (:meth:`Worker.fast_forward`): one frame a
second, without streamlines, so that nearly all of the time goes to the solver; the ΔX(t)
points of the whole stretch still reach the plots (decimated in log t as always)."""

_REGISTRY: weakref.WeakSet[Worker] = weakref.WeakSet()
_REGISTRY_LOCK = threading.Lock()


def live_workers() -> list[Worker]:
    """The workers whose thread has started and not yet been stopped (all sessions)."""
    with _REGISTRY_LOCK:
        return list(_REGISTRY)


class Worker:
    """Steps one scene; commands (:meth:`run`, :meth:`pause`, :meth:`step`, :meth:`reset`,
    :meth:`set_field`, :meth:`set_speed`, :meth:`stop`) may come from any thread.

    ``deliver(frame)`` draws a frame (on the document's thread); ``schedule(fn)`` runs ``fn``
    there (``None``: now, on the calling thread). The commands are kept under ``_cond`` and
    applied by the worker's thread at the start of each round of work (:meth:`process`).
    """

    def __init__(self, scene, deliver: Callable[[Frame], None],
                 schedule: Callable[[Callable[[], None]], None] | None = None,
                 slots: Slots = SLOTS, field_mode: str | None = "induced",
                 speed: float = math.inf, connected: Callable[[], bool] | None = None,
                 on_disconnect: Callable[[], None] | None = None,
                 pacer: FramePacer | None = None):
        self._deliver = deliver
        self._schedule = schedule
        # ``connected()``: whether the session's browser tab still has its websocket. Once it
        # is gone the worker pauses, gives back its slot and sends nothing more: Bokeh destroys
        # the session only after its unused-session lifetime (60 s), and until then every frame
        # sent to it failed (and was logged) and the slot stayed taken.
        self._connected = connected
        self._on_disconnect = on_disconnect
        self.disconnected = False
        self.slots = slots
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._box: Mailbox[Frame] = Mailbox()
        # the next frame waits until the tab has applied the last one (pacing.py)
        self._pacing = Pacing(pacer)
        if pacer is not None:
            pacer.listen(self)
        self._seq = 0
        self.frames_delivered = 0
        # commands, guarded by _cond
        self._stop = False
        self._want_run = False
        self._steps = 0
        self._pending_scene = None
        self._field_mode = field_mode
        self._refresh_field = False
        self._speed = speed
        self._fast = False  # fast-forwarding to the scene's t_end
        self._steady = False  # ... or, with _fast, to the steady state
        self._steady_note = "starting"  # where it is heading, as the last check said
        self.state = RunState(scene)

    # ---- what the page reads -----------------------------------------------------------------
    @property
    def sim(self) -> Simulation | None:
        return self.state.sim

    @property
    def scene(self):
        return self.state.scene

    @property
    def last_field(self) -> streamlines.Field | None:
        return self.state.last_field

    @property
    def running(self) -> bool:
        return self._want_run

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def history_csv(self) -> str:
        return self.state.history_csv()

    def snapshot_arrays(self):
        return self.state.snapshot_arrays()

    # ---- commands (any thread) ---------------------------------------------------------------
    def start(self) -> Worker:
        """Start the thread (idle until :meth:`run` or :meth:`step`)."""
        with _REGISTRY_LOCK:
            _REGISTRY.add(self)
        self._thread = threading.Thread(target=self._loop, name="pairflow-worker", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        self._command(_want_run=True, _fast=False, _steady=False)

    def fast_forward(self) -> None:
        """Run to the scene's t_end at full speed, whatever the playback speed: a frame every
        ``FAST_FORWARD_INTERVAL`` without streamlines, then pause there with the fine field.
        Past t_end (or with no end ahead) it is a plain Run."""
        self._command(_want_run=True, _fast=True, _steady=False)

    def run_to_steady(self) -> None:
        """Fast-forward, as :meth:`fast_forward` but past t_end, until the pair is within
        ``run.STEADY_TOL`` of the stable stationary ΔX it approaches
        (:meth:`RunState.steady_check`, checked every frame), or to ``run.STEADY_MAX_T``."""
        self._command(_want_run=True, _fast=True, _steady=True, _steady_note="starting")

    @property
    def fast_forwarding(self) -> bool:
        return self._fast and self._want_run

    def pause(self) -> None:
        """Stop stepping; the streamlines are redrawn on the fine grid."""
        self._command(_want_run=False, _fast=False, _steady=False, _refresh_field=True)

    def step(self, n: int = 1) -> None:
        """Pause, then take ``n`` steps."""
        with self._cond:
            self._want_run = False
            self._steps += n
            self._cond.notify_all()
        if self._thread is None and not self._stop:
            self.process()

    def reset(self, scene) -> None:
        """Start over from ``scene`` (validated :class:`solver.scene.Scene`), keeping run/pause
        (a fast-forward becomes a plain run)."""
        self._command(_pending_scene=scene, _fast=False, _steady=False)

    def set_field(self, mode: str | None) -> None:
        """Which streamlines to compute (one of ``streamlines.MODES``), None for none."""
        self._command(_field_mode=mode, _refresh_field=True)

    def set_speed(self, tau_per_second: float) -> None:
        """Cap the simulated τc per wall second (``inf``: as fast as the solver goes)."""
        self._command(_speed=float(tau_per_second))

    def stop(self, timeout: float = 10.0) -> None:
        """Stop and join the thread; the worker is then inert and delivers nothing more."""
        self._command(_stop=True, _want_run=False)
        self._box.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self.slots.release(self)
        with _REGISTRY_LOCK:
            _REGISTRY.discard(self)

    def wake(self) -> None:
        """The tab applied a frame (:class:`~app.explorer.pacing.FramePacer`): look for work."""
        with self._cond:
            self._cond.notify_all()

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
                or self._steps > 0 or self._refresh_field
                or (self.state.wants_frame(self._field_mode) and not self._box.full
                    and self._pacing.ready()))

    def _loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(self._has_work, timeout=0.5)
                if self._stop:
                    break
            if self._lost_connection():
                break  # the thread ends; stop() (session destroyed) finds it done
            self.process()
        self.slots.release(self)

    def _lost_connection(self) -> bool:
        """True once the tab's connection has closed: the run is paused, its slot released, the
        page's other work ended (``on_disconnect``), and it is logged once."""
        if self._connected is None or self._connected():
            return False
        self.disconnected = True
        with self._cond:
            self._want_run = False
            self._steps = 0
        self.slots.release(self)
        self._box.close()
        log.warning("pairflow: a session lost its connection at t = %.4g: its run is paused "
                    "and its slot released; the session ends when Bokeh expires it",
                    self.state.sim.state.t if self.state.sim is not None else 0.0)
        if self._on_disconnect is not None:
            try:
                self._on_disconnect()
            except Exception:  # the page's cleanup must not kill this thread
                log.exception("pairflow: on_disconnect failed")
        return True

    def process(self, max_steps: int | None = None) -> None:
        """One round of work: apply the commands, run for one frame interval (at most
        ``max_steps`` steps) or the requested single steps, then publish a frame if the last one
        was taken.

        Never raises: an exception is shown in the page as :attr:`RunStatus.ERROR` and the
        worker stays usable (Reset starts over).
        """
        try:
            self._process(max_steps)
        except Exception as exc:  # a bug or a kernel failure must not kill the session
            with self._cond:
                self._want_run = False
            self.state.fail(exc)
            self.slots.release(self)
            self._publish()

    def _take_commands(self) -> tuple[bool, int]:
        """Apply a new scene and a field refresh; -> (run wanted, single steps asked for)."""
        with self._cond:
            scene, self._pending_scene = self._pending_scene, None
            refresh, self._refresh_field = self._refresh_field, False
            want_run, steps, self._steps = self._want_run, self._steps, 0
            field_mode = self._field_mode
        if scene is not None:
            self.state = RunState(scene, want_run)
            if self.state.sim is None:
                with self._cond:
                    self._want_run = False
        if refresh:
            self.state.field_dirty = self.state.dirty = True
            if field_mode is None:
                self.state.last_field = None
        return want_run, steps

    def _process(self, max_steps: int | None) -> None:
        want_run, steps = self._take_commands()
        st = self.state
        sim = st.sim
        if sim is None:
            pass
        elif want_run and sim.stopped is None:
            if not self._take_slot(""):
                return
            st.begin_running()
            if self._fast and not self._steady and st.reached_end:  # nothing ahead: a Run
                with self._cond:
                    self._fast = False
            if self._fast:
                if self._steady:
                    st.reached_end = True  # t_end neither bounds nor pauses this run
                    st.set_status(RunStatus.RUNNING, "to the steady state: "
                                  f"{self._steady_note}; a frame every "
                                  f"{FAST_FORWARD_INTERVAL:g} s, no streamlines")
                else:
                    st.set_status(RunStatus.RUNNING, f"fast-forward to t = {st.scene.t_end:g} "
                                  f"τc: a frame every {FAST_FORWARD_INTERVAL:g} s, no "
                                  "streamlines")
                self._run_for(FAST_FORWARD_INTERVAL, max_steps, fast=True)
                if self._steady and self._want_run and st.sim.stopped is None:
                    done, self._steady_note = st.steady_check()  # once per slice
                    if done:
                        with self._cond:
                            self._want_run = False
                        st.end_note = self._steady_note
                if not self._want_run:  # arrived (or paused): the fine field of where it is
                    with self._cond:
                        self._fast = self._steady = False
                    st.field_dirty = True
            else:
                # the event loop draws every session's frames: all running tabs together get
                # about 1 / FRAME_INTERVAL frames a second (17-22 ms of the loop each, median
                # with 6 tabs; at 20 frames/s each, 2 running tabs took 21-35 % of the loop)
                self._run_for(FRAME_INTERVAL * max(1, self.slots.running), max_steps)
            self.slots.yield_turn(self)  # the tab's other runs, if any wait, step next
        elif steps and sim.stopped is None:
            # a Step is a computation like a Run: it waits for a slot of the host-wide cap
            if not self._take_slot("Step waits, "):
                with self._cond:
                    self._steps += steps  # still asked for: taken when a slot frees
                return
            try:
                for _ in range(steps if max_steps is None else min(steps, max_steps)):
                    if not st.step_once():
                        break
                    st.check_t_end()
            finally:
                self.slots.release(self)
            st.field_dirty = True
        else:
            self.slots.release(self)
        if sim is not None and sim.stopped is not None:
            with self._cond:
                self._want_run = False
            self.slots.release(self)
            s = sim.stopped
            st.set_status(RunStatus.STOPPED,
                          f"{s.reason} at t = {s.t:.4g} τc — {s.detail}. {s.hint}")
        elif sim is not None and not self._want_run and st.status in (
                RunStatus.RUNNING, RunStatus.QUEUED, RunStatus.STARTING):
            self.slots.release(self)
            st.set_status(RunStatus.PAUSED, st.end_note)
        self._publish()

    def _take_slot(self, what: str) -> bool:
        """Hold a slot of the host-wide cap, or the turn of the tab's slot (the thread waits
        briefly for it); else show the queue, ``what`` first, and False. Waiting for its turn
        within the tab is not queuing: the status stays."""
        if self.slots.acquire(self, timeout=0.2 if self._thread is not None else 0.0):
            return True
        if not self.slots.between_turns(self):
            self.state.set_status(RunStatus.QUEUED, what + self.slots.queue_message(self))
            self._publish()
        return False

    def _run_for(self, seconds: float, max_steps: int | None, fast: bool = False) -> None:
        st = self.state
        # synchronous callers (tests) ask for a number of steps, the thread for a time slice
        deadline = time.perf_counter() + seconds if max_steps is None else math.inf
        n = 0
        while time.perf_counter() < deadline and (max_steps is None or n < max_steps):
            with self._cond:
                if self._stop or self._pending_scene is not None or not self._want_run:
                    break
                speed = math.inf if fast else self._speed
            wait = st.pace_wait(speed)
            if wait > 0:
                if self._thread is None:
                    break
                time.sleep(min(wait, 0.05))
                continue
            if not st.step_once():
                break
            n += 1
            if st.check_t_end():
                with self._cond:
                    self._want_run = False
                break
        assert st.sim is not None
        st.rates.add(st.n_steps, st.sim.state.t)

    # ---- handing over frames -----------------------------------------------------------------
    def _publish(self) -> None:
        """Hand the current state to the document unless the last frame still waits there."""
        with self._cond:
            if self._stop:
                return
            # no streamlines on the way: they cost more than the steps between two frames
            field_mode = None if self._fast and self._want_run else self._field_mode
        if self._box.full or not self._pacing.ready() or not self.state.wants_frame(field_mode):
            return
        self._seq += 1
        # threaded, the loop sends a deferred fine field next; synchronous callers get it now
        frame = build_frame(self.state, self._seq, field_mode,
                            defer_fine=self._thread is not None)
        self._pacing.published()  # before the hand-over: the document may draw it at once
        if not self._box.put(frame):
            self._pacing.dropped()
            return  # closed: the session is gone
        if self._schedule is None:
            self._deliver_latest()
            return
        try:
            self._schedule(self._deliver_latest)
        except Exception:  # the session is gone; on_session_destroyed stops us shortly
            self._box.take()
            self._pacing.dropped()

    def _deliver_latest(self) -> None:
        """Runs on the document's thread: draw the newest frame, then let the worker send more."""
        frame = self._box.take()
        try:
            if frame is not None:
                self._deliver(frame)
                self.frames_delivered += 1
                self._pacing.delivered()
        finally:
            with self._cond:
                self._cond.notify_all()


def warm_up() -> float:
    """Run one step and one coarse field of a small scene so that Numba's kernels are loaded
    (from its cache, or compiled once) before the first session needs them; -> seconds taken."""
    from pairflow.solver.scene import Scene

    start = time.perf_counter()
    for W in (6.0, None):  # the channel kernel and the free-space one
        sim = Simulation(Scene(W=W, N=32, dx0=5.0, tol=1e-3))
        sim.step()
        st = sim.state
        forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers,
                                                            strict=True)]
        flow_field(st.curves, forces, sim.greens, 10.0, "co-moving", (-6.0, 6.0), (16, 9),
                   near_tol=streamlines.NEAR_TOL_COARSE)
    return time.perf_counter() - start
