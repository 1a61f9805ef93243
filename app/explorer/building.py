"""New tabs' pages built one part at a time across the whole server (issue 15, item 4).

A page adds its main parts (the channel card, the dynamics card, ...) in later callbacks of the
event loop, each 30-100 ms on a free core, several times that under load. When each tab scheduled
its own next part, thirty tabs opening together kept thirty such callbacks ready at once, and
the event loop runs all the callbacks that are ready before it looks at the network again: a
``/liveness`` request, a click or a frame of a running tab waited for all of them, seconds under
load. :data:`BUILDS` keeps one part in flight for the whole server: the tabs' parts wait in one
first-come queue (a tab puts its next part at the back when one is built, so new tabs take
turns), and the loop polls the network between every two of them.

Everything here runs on the event loop's thread: no lock.
"""
from __future__ import annotations

import itertools
import logging
from collections import deque
from collections.abc import Callable
from functools import partial

from .connection import session_connected

__all__ = ["BUILDS", "BuildQueue"]

log = logging.getLogger(__name__)


class BuildQueue:
    """Callbacks ``(doc, fn)`` run one at a time, each in its own tick of ``doc``'s loop."""

    def __init__(self) -> None:
        self._queue: deque[tuple[object, Callable[[], None]]] = deque()
        self._tokens = itertools.count()
        self._in_flight: tuple[int, object] | None = None  # (token, doc) scheduled, not yet run

    def add(self, doc, fn: Callable[[], None]) -> None:
        """Run ``fn`` in a later tick of ``doc``, after the parts queued before it."""
        self._queue.append((doc, fn))
        if self._in_flight is None:
            self._next()

    def discard(self, doc) -> None:
        """Forget ``doc``'s parts (its session is gone: Bokeh drops its pending callbacks, so
        one in flight would never run and hold up the queue)."""
        self._queue = deque(item for item in self._queue if item[0] is not doc)
        if self._in_flight is not None and self._in_flight[1] is doc:
            self._in_flight = None
            self._next()

    @property
    def waiting(self) -> int:
        return len(self._queue) + (self._in_flight is not None)

    def _next(self) -> None:
        while self._queue:
            doc, fn = self._queue.popleft()
            if not session_connected(doc):
                continue
            token = next(self._tokens)
            self._in_flight = (token, doc)
            try:
                doc.add_next_tick_callback(partial(self._run, token, fn))
            except Exception:  # the session was destroyed meanwhile
                self._in_flight = None
                continue
            return
        self._in_flight = None

    def _run(self, token: int, fn: Callable[[], None]) -> None:
        try:
            fn()
        except Exception:  # one tab's failure must not stop the others' pages
            log.exception("pairflow: building a page part failed")
        finally:
            if self._in_flight is not None and self._in_flight[0] == token:
                self._in_flight = None
                self._next()


BUILDS = BuildQueue()
"""The server's one queue of page parts (every session of the process)."""
