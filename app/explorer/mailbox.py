"""A single-slot, thread-safe "latest wins" box between a producer thread and a session's
document.

A background thread (the simulation :class:`~app.explorer.worker.Worker`, the phase diagram's
:class:`~app.explorer.scan.ScanJob`) produces updates faster than a browser may draw them. It
:meth:`~Mailbox.put`\\ s each one into the box; only when the box was empty does it ask the
document to :meth:`~Mailbox.take` (one ``add_next_tick_callback`` per delivery, never a backlog).
An update put while another still waits replaces it: the document always draws the newest one,
a slow browser only skips intermediate ones, and the last update put is never lost.
:meth:`~Mailbox.close` (the session is gone) drops what waits and refuses everything after.
"""
from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class Mailbox(Generic[T]):
    """One slot: :meth:`put` (any thread), :meth:`take` (the consumer), :meth:`close`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._item: T | None = None
        self._full = False
        self._closed = False

    def put(self, item: T) -> bool:
        """Leave ``item``, replacing one not yet taken. True when the box was empty: the caller
        must then arrange one :meth:`take` (a take is already due otherwise). False, keeping
        nothing, once closed."""
        with self._lock:
            if self._closed:
                return False
            was_empty = not self._full
            self._item, self._full = item, True
            return was_empty

    def take(self) -> T | None:
        """The newest item, emptying the box; None if it is empty or closed."""
        with self._lock:
            item, self._item, self._full = self._item, None, False
            return item

    def close(self) -> None:
        """Drop a waiting item; later puts keep nothing and takes return None."""
        with self._lock:
            self._closed = True
            self._item, self._full = None, False

    @property
    def full(self) -> bool:
        """An item waits to be taken (a take is due)."""
        with self._lock:
            return self._full

    @property
    def closed(self) -> bool:
        with self._lock:
            return self._closed
