"""Frames paced by the browser: a worker sends its next frame only once the tab has applied the
last one.

The :class:`~app.explorer.mailbox.Mailbox` keeps the server from queueing frames, but not the
browser: Bokeh sends every frame the document draws, and a tab that applies them more slowly
than they come (a starved classroom laptop, a busy CI machine) queues the messages itself. On
a loaded 2-core machine a paused run's ΔX(t) kept growing for more than 15 s after Pause while
the tab worked through its backlog.

:class:`FramePacer` closes the loop. After each delivered frame it sets a counter on a model of
its own (``carrier.tags``, a model that nothing draws: on the ΔX(t) source every change made
each of its renderers redo their data in the browser); a ``CustomJS`` on that model copies
the counter to a second model (``echo``) when the browser applies the change, and Bokeh syncs
the copy back to the server.
Messages are applied in order, so the echo of counter ``k`` means every frame up to ``k`` has
been applied. A worker waits for the echo of the frame it sent :data:`IN_FLIGHT` frames
ago (or :data:`ACK_TIMEOUT`) before it publishes again; meanwhile it keeps stepping and its ΔX(t)
points pile up for the next frame, so a slow tab gets fewer frames and nothing is lost.
"""
from __future__ import annotations

import threading
import time
import weakref
from collections import deque
from collections.abc import Callable

from bokeh.model import Model
from bokeh.models import ColumnDataSource, CustomJS

__all__ = ["FramePacer", "Pacing", "ACK_TIMEOUT", "IN_FLIGHT"]

IN_FLIGHT = 2
"""Frames one worker may have sent that the tab has not yet applied: with 2, the next frame is
built while the tab applies the last (1 lowered the frame rate of an idle machine's tab from
10.6 to 8 frames/s). A slow tab's backlog stays at 2 frames per run: the page's own and each
compared run (at most ``compare.MAX_COMPARED``) have their own 2."""

ACK_TIMEOUT = 5.0
"""Seconds a worker waits for the tab to apply its oldest unapplied frame before it sends the
next anyway: a tab whose echo never comes (a lost message, an old page) is then served one frame
every 5 s instead of none, and a tab that applies a frame in less (every working one) is never
held by it."""

_ECHO_JS = "echo.tags = [cb_obj.tags[0]];"


class FramePacer:
    """The frame counter of one page's document, and its echo from the browser.

    :meth:`attach` keeps ``carrier`` in the page's document. Workers call
    :meth:`sent` on the document's thread after drawing a frame, and :meth:`applied` from their
    own thread; ``on_echo`` callbacks (:meth:`listen`) run on the document's thread when an echo
    arrives.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._sent = 0
        self._applied = 0
        self._listeners: weakref.WeakSet = weakref.WeakSet()
        self.echo = ColumnDataSource(data={}, tags=[0], name="pairflow-frame-echo")
        self.carrier = ColumnDataSource(data={}, tags=[0], name="pairflow-frame-counter")
        self.carrier.js_on_change("tags", CustomJS(args={"echo": self.echo}, code=_ECHO_JS))
        self.echo.on_change("tags", self._on_echo)

    def attach(self, anchor: Model) -> None:
        """Keep the counter (and, through its callback, the echo) in the document of ``anchor``,
        a model of the page, by listing it in the anchor's ``tags``: call it before the page is
        sent, or the tab never sees a counter and every frame waits :data:`ACK_TIMEOUT`. Not a
        document root: a root added to the loaded page stopped Panel's sync of the URL
        (``pn.state.location``; tests/test_links.py failed)."""
        if self.carrier not in anchor.tags:
            anchor.tags = [*anchor.tags, self.carrier]

    def sent(self) -> int:
        """Number the frame just drawn (document thread); -> its counter."""
        with self._lock:
            self._sent += 1
            k = self._sent
        self.carrier.tags = [k]
        return k

    def applied(self, k: int) -> bool:
        """Whether the tab has applied the frame numbered ``k`` (and every one before it)."""
        with self._lock:
            return self._applied >= k

    @property
    def counts(self) -> tuple[int, int]:
        """(frames sent, frames the tab has applied)."""
        with self._lock:
            return self._sent, self._applied

    def listen(self, wake: object) -> None:
        """Call ``wake.wake()`` on every echo (held weakly: a stopped worker drops out)."""
        self._listeners.add(wake)

    def _on_echo(self, attr: str, old: list, new: list) -> None:
        try:
            k = int(new[0])
        except (TypeError, ValueError, IndexError):
            return  # not ours to trust: a tab may send anything
        with self._lock:
            if self._applied < k <= self._sent:
                self._applied = k
        for w in list(self._listeners):
            w.wake()


class Pacing:
    """One worker's side of a :class:`FramePacer` (``None``: no browser, never waits)."""

    def __init__(self, pacer: FramePacer | None, clock: Callable[[], float] = time.monotonic):
        self.pacer = pacer
        self._clock = clock
        self._lock = threading.Lock()
        self._sent: deque[tuple[int, float]] = deque()  # (counter, when), oldest first
        self._on_its_way = False  # published, not yet drawn by the document

    def published(self) -> None:
        """A frame was handed to the document (worker thread): it counts from now, so that the
        worker cannot publish another while the document is still drawing it."""
        with self._lock:
            self._on_its_way = self.pacer is not None

    def dropped(self) -> None:
        """The frame handed over will not be drawn (the session is gone)."""
        with self._lock:
            self._on_its_way = False

    def delivered(self) -> None:
        """The frame was drawn (document thread)."""
        if self.pacer is None:
            return
        k = self.pacer.sent()
        with self._lock:
            self._sent.append((k, self._clock()))
            self._on_its_way = False

    def ready(self) -> bool:
        """Fewer than :data:`IN_FLIGHT` of this worker's frames wait to be applied, counting one
        still on its way to the document; past :data:`ACK_TIMEOUT` the oldest counts as lost."""
        if self.pacer is None:
            return True
        with self._lock:
            while self._sent and self.pacer.applied(self._sent[0][0]):
                self._sent.popleft()
            waiting = len(self._sent) + self._on_its_way
            if waiting < IN_FLIGHT:
                return True
            now = self._clock()
            if self._sent and now - self._sent[0][1] > ACK_TIMEOUT:
                # the oldest is given up; the others wait a full timeout from now, so that a
                # tab that never echoes gets one frame per timeout, not IN_FLIGHT at once
                self._sent.popleft()
                self._sent = deque((k, now) for k, _ in self._sent)
                return len(self._sent) + self._on_its_way < IN_FLIGHT
            return False
