"""Frames paced by the browser: a worker sends its next frame only once the tab has applied the
last one.

The :class:`~app.explorer.mailbox.Mailbox` keeps the server from queueing frames, but not the
browser: Bokeh sends every frame the document draws, and a tab that applies them more slowly
than they come (a starved classroom laptop, a busy CI machine) queues the messages itself. On
a loaded 2-core machine a paused run's ΔX(t) kept growing for more than 15 s after Pause while
the tab worked through its backlog.

:class:`FramePacer` closes the loop. After each delivered frame it sets a counter on a model of
the page (``carrier.tags``); a ``CustomJS`` on that model copies the counter to a second model
(``echo``) when the browser applies the change, and Bokeh syncs the copy back to the server.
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
"""Frames a worker may have sent that the tab has not yet applied: with 2, the next frame is
built while the tab applies the last (1 lowered the frame rate of an idle machine's tab from
10.6 to 8 frames/s), and a slow tab's backlog stays at 2 frames."""

ACK_TIMEOUT = 5.0
"""Seconds a worker waits for the tab to apply its last frame before it sends the next anyway:
a tab whose echo never comes (a lost message, an old page) is then served a frame every 5 s
instead of none, and a tab that applies a frame in less (every working one) is never held by it."""

_ECHO_JS = "echo.tags = [cb_obj.tags[0]];"


class FramePacer:
    """The frame counter of one page's document, and its echo from the browser.

    ``carrier``: a model of the page (it must be in the document the tab shows). Workers call
    :meth:`sent` on the document's thread after drawing a frame, and :meth:`applied` from their
    own thread; ``on_echo`` callbacks (:meth:`listen`) run on the document's thread when an echo
    arrives.
    """

    def __init__(self, carrier: Model):
        self._lock = threading.Lock()
        self._sent = 0
        self._applied = 0
        self._listeners: weakref.WeakSet = weakref.WeakSet()
        self.echo = ColumnDataSource(data={}, tags=[0], name="pairflow-frame-echo")
        self.carrier = carrier
        carrier.tags = [0]
        carrier.js_on_change("tags", CustomJS(args={"echo": self.echo}, code=_ECHO_JS))
        self.echo.on_change("tags", self._on_echo)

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
        self._sent: deque[tuple[int, float]] = deque(maxlen=IN_FLIGHT)  # (counter, when)

    def delivered(self) -> None:
        """A frame was drawn (document thread)."""
        if self.pacer is not None:
            self._sent.append((self.pacer.sent(), self._clock()))

    def ready(self) -> bool:
        """Fewer than :data:`IN_FLIGHT` of this worker's frames wait to be applied, or the
        oldest of them has waited :data:`ACK_TIMEOUT`."""
        if self.pacer is None or len(self._sent) < IN_FLIGHT:
            return True
        k, when = self._sent[0]
        return self.pacer.applied(k) or self._clock() - when > ACK_TIMEOUT
