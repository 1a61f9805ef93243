""""Recompute this W" in the background: :func:`solver.stationary.width_scan` (or
:func:`solver.branches.scan_width`) of the current scene
in a thread (one :class:`ScanJob` per session, holding a run slot like a simulation), its
progress handed to the document as :class:`ScanUpdate`\\ s.

As the simulation worker does with frames, updates go through a
:class:`~app.explorer.mailbox.Mailbox` and ``doc.add_next_tick_callback``: at most one waits for
the document, so a slow browser only skips intermediate progress, never the final result.
Without a document (unit tests) the scan runs synchronously on the caller's thread.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pairflow.solver import branches, stationary
from pairflow.solver.branches import WidthScan

from .mailbox import Mailbox
from .slots import SLOTS, RunSlots
from .status import ScanState

__all__ = ["SCANS", "ScanJob", "ScanUpdate"]

SCANS: dict[str, Callable] = {"newton": stationary.width_scan,
                              "continuation": stationary.continued_width,
                              "relaxation": branches.scan_width,
                              "stationary": stationary.stationary_from}
"""What a job computes at one width: all its stationary pairs by the steady equations solved
directly (``newton``: a held scan of the width; ``continuation``: from a diagram's stored
states, its ``states`` and ``diagram`` as keywords) or by held pairs relaxed in time
(``relaxation``, the independent check), or the one nearest the running pair's shapes
(``stationary``: "Go to the stationary state")."""


@dataclass
class ScanUpdate:
    """What the page shows of a scan: its ``state``; ``samples`` held-pair runs so far;
    ``scan`` once it has ended."""

    state: ScanState
    W: float
    samples: int
    elapsed: float
    scan: WidthScan | None = None
    message: str = ""
    method: str = ""

    @property
    def busy(self) -> bool:
        return self.state.busy


class ScanJob:
    """At most one :func:`~solver.branches.scan_width` at a time, in a thread (``threaded``) or
    on the caller's. ``deliver(update)`` runs through ``schedule`` (the document's thread when
    served). The scan holds a run slot of ``slots`` while it computes: it loads a core as a
    simulation does."""

    def __init__(self, deliver: Callable[[ScanUpdate], None],
                 schedule: Callable[[Callable[[], None]], None] | None = None,
                 slots: RunSlots = SLOTS, threaded: bool = False):
        self._deliver = deliver
        self._schedule = schedule or (lambda fn: fn())
        self.slots = slots
        self.threaded = threaded
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None
        self._busy = False
        self._closed = False
        self._box: Mailbox[ScanUpdate] = Mailbox()

    @property
    def busy(self) -> bool:
        return self._busy

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, scene, method: str = "newton", **scan_kw) -> bool:
        """Scan ``scene`` at its W, by held Newton solves (``method="newton"``:
        :func:`solver.stationary.width_scan`) or held relaxations (``"relaxation"``:
        :func:`solver.branches.scan_width`), ``scan_kw`` going to it; False, doing nothing, if
        a scan is already running or the job is stopped."""
        if method not in SCANS:
            raise ValueError(f"scan method {method!r}: expected one of {', '.join(SCANS)}")
        with self._lock:
            if self._busy or self._closed:
                return False
            self._busy = True
            self._cancel.clear()
        if not self.threaded:
            self._run(scene, method, scan_kw)
            return True
        self._thread = threading.Thread(target=self._run, args=(scene, method, scan_kw),
                                        name="pairflow-scan", daemon=True)
        self._thread.start()
        return True

    def cancel(self) -> None:
        """Ask the scan to end: its ``should_stop`` reaches the time steps of a held run and the
        iterations of a Newton solve (``solver.cancel``), so it ends within one of them, a
        fraction of a second, with what it has."""
        self._cancel.set()

    def stop(self, timeout: float = 10.0) -> None:
        """Cancel, wait up to ``timeout`` s for the thread, and deliver nothing more (the
        session is gone). The thread ends within a time step or a Newton iteration; one still
        in it after ``timeout`` gives its slot back as it ends."""
        with self._lock:
            self._closed = True
        self._box.close()
        self._cancel.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
        if not self.alive:
            self.slots.release(self)

    def _run(self, scene, method: str, scan_kw: dict) -> None:
        t0 = time.perf_counter()
        W = scene.W
        scan = SCANS[method]

        def update(state: ScanState, samples: int = 0, result: WidthScan | None = None,
                   message: str = "") -> ScanUpdate:
            return ScanUpdate(state, W, samples, time.perf_counter() - t0, result, message,
                              method)

        last = update(ScanState.ERROR, message="the scan ended without a result")
        try:
            if not self._acquire(lambda: self._post(update(ScanState.QUEUED))):
                last = update(ScanState.CANCELLED,
                              message="cancelled while waiting for a run slot")
            else:
                self._post(update(ScanState.COMPUTING))
                result = scan(scene, should_stop=self._cancel.is_set, **scan_kw,
                              on_sample=lambda n: self._post(update(ScanState.COMPUTING, n)))
                state = ScanState.CANCELLED if self._cancel.is_set() else ScanState.DONE
                last = update(state, len(result.samples), result, result.stopped or "")
        except Exception as exc:  # shown in the page; the session stays usable
            last = update(ScanState.ERROR, message=f"{type(exc).__name__}: {exc}")
        finally:
            self.slots.release(self)
            with self._lock:
                self._busy = False  # before the last update: its delivery re-enables the button
        self._post(last)

    def _acquire(self, queued: Callable[[], None]) -> bool:
        """Hold a run slot (True), calling ``queued()`` once if none is free at once; False if
        cancelled while waiting."""
        if self.slots.acquire(self, timeout=0):
            return True
        if not self.threaded:  # nobody could free a slot while the caller's thread waits
            raise RuntimeError(f"no free run slot ({self.slots.running} of {self.slots.limit} "
                               "running): pause the simulation and try again")
        queued()
        while not self._cancel.is_set():
            if self.slots.acquire(self, timeout=0.25):
                return True
        return False

    def _post(self, update: ScanUpdate) -> None:
        if not self._box.put(update):
            return  # a delivery is due already (it takes this newer update), or closed
        try:
            self._schedule(self._deliver_latest)
        except Exception:  # the session's document is gone; stop() follows
            self._box.take()

    def _deliver_latest(self) -> None:
        update = self._box.take()
        if update is not None:
            self._deliver(update)
