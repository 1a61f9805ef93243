"""The host-wide cap on running simulations: a first-come-first-served queue of run slots.

A solver step is compiled code that keeps a core busy; with more runs than cores every run slows
down and the server's event loop starves. Sessions beyond the cap wait in order and show
"queued". One module-level :data:`SLOTS` is shared by every session of the process;
``pairflow serve --max-running N`` sets its limit.
"""
from __future__ import annotations

import os
import threading
from collections import deque


class RunSlots:
    """``limit`` slots; :meth:`acquire` queues an owner in FIFO order until one is free."""

    def __init__(self, limit: int | None = None):
        self._cond = threading.Condition()
        self._queue: deque = deque()
        self._holders: set = set()
        self.limit = limit or os.cpu_count() or 1

    def configure(self, limit: int | None) -> None:
        """Set the limit (``None``: the number of cores); waiting owners re-check at once."""
        with self._cond:
            self.limit = max(int(limit or os.cpu_count() or 1), 1)
            self._cond.notify_all()

    def acquire(self, owner, timeout: float | None = None) -> bool:
        """Hold a slot for ``owner`` (True), or stay queued and return False after ``timeout``."""
        with self._cond:
            if owner in self._holders:
                return True
            if owner not in self._queue:
                self._queue.append(owner)
            ok = self._cond.wait_for(
                lambda: self._queue[0] is owner and len(self._holders) < self.limit, timeout)
            if ok:
                self._queue.popleft()
                self._holders.add(owner)
                self._cond.notify_all()
            return ok

    def release(self, owner) -> None:
        """Give back ``owner``'s slot, or leave the queue; harmless if it holds neither."""
        with self._cond:
            self._holders.discard(owner)
            try:
                self._queue.remove(owner)
            except ValueError:
                pass
            self._cond.notify_all()

    def position(self, owner) -> int | None:
        """1 for the next in line, ...; None if ``owner`` is not waiting."""
        with self._cond:
            try:
                return list(self._queue).index(owner) + 1
            except ValueError:
                return None

    @property
    def running(self) -> int:
        with self._cond:
            return len(self._holders)

    @property
    def waiting(self) -> int:
        with self._cond:
            return len(self._queue)


SLOTS = RunSlots()
