"""The host-wide cap on running simulations: a first-come-first-served queue of run slots, and
the one slot that a tab's runs share.

A solver step is compiled code that keeps a core busy; with more runs than cores every run slows
down and the server's event loop starves. Sessions beyond the cap wait in order and show
"queued". One module-level :data:`SLOTS` is shared by every session of the process;
``pairflow serve --max-running N`` sets its limit.

A tab that compares runs (its own and up to three more) must not take a slot per run: that let
one tab fill the host. :class:`TabSlot` holds one slot of the host for all of a tab's runs and
passes it from run to run in turns (:meth:`TabSlot.yield_turn` after each time slice), so that
four compared runs each get a quarter of one core.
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

    def yield_turn(self, owner) -> None:
        """Nothing: host slots are first come, first served; a holder keeps its slot until it
        pauses (turns are taken within a tab, :class:`TabSlot`)."""

    def between_turns(self, owner) -> bool:
        """False: a host slot has no turns (:meth:`TabSlot.between_turns`)."""
        return False

    def queue_message(self, owner) -> str:
        """Why ``owner`` waits, for its status line."""
        pos = self.position(owner)
        where = f"number {pos} in line" if pos else "waiting"
        return (f"{where}: {self.running} of {self.limit} simulations allowed on this host are "
                "running; this one starts when one of them pauses or closes")

    @property
    def running(self) -> int:
        with self._cond:
            return len(self._holders)

    @property
    def waiting(self) -> int:
        with self._cond:
            return len(self._queue)


class TabSlot:
    """One slot of ``host`` shared by the runs of one tab, taken in turns: a run holds the turn
    for a time slice, then :meth:`yield_turn` hands it to the next run of the tab that waits.
    The host slot is held while any of the tab's runs holds or waits for the turn, and given
    back when none does."""

    def __init__(self, host: RunSlots):
        self.host = host
        self._cond = threading.Condition()
        self._turns: deque = deque()  # the tab's runs waiting for the turn, in order
        self._holder = None

    def acquire(self, owner, timeout: float | None = None) -> bool:
        """The turn for ``owner`` (True); else it stays in line and False after ``timeout``
        (which bounds the wait for the turn and, again, for the host's slot)."""
        with self._cond:
            if self._holder is owner:
                return True
            if owner not in self._turns:
                self._turns.append(owner)
            if not self._cond.wait_for(
                    lambda: self._holder is None and self._turns[0] is owner, timeout):
                return False
        # outside our lock: the host's wait may be long, and releases must get in meanwhile
        if not self.host.acquire(self, timeout):
            return False
        with self._cond:
            if not (self._turns and self._turns[0] is owner):  # released while it waited
                self._release_host_if_idle()
                return False
            self._turns.popleft()
            self._holder = owner
            return True

    def release(self, owner) -> None:
        """``owner`` gives back the turn or leaves the line; harmless if it has neither."""
        with self._cond:
            if self._holder is owner:
                self._holder = None
            try:
                self._turns.remove(owner)
            except ValueError:
                pass
            self._release_host_if_idle()
            self._cond.notify_all()

    def yield_turn(self, owner) -> None:
        """After a time slice: if another run of the tab waits, ``owner`` goes to the back of
        the line and the next run takes the turn (the tab keeps the host's slot)."""
        with self._cond:
            if self._holder is owner and self._turns:
                self._holder = None
                self._turns.append(owner)
                self._cond.notify_all()

    def _release_host_if_idle(self) -> None:
        if self._holder is None and not self._turns:
            self.host.release(self)

    def between_turns(self, owner) -> bool:
        """True while ``owner`` waits for its turn and the tab holds its host slot: the tab's
        runs are running, in turns, not queued."""
        with self._cond:
            return owner in self._turns and self.host.position(self) is None

    def queue_message(self, owner) -> str:
        return self.host.queue_message(self)

    @property
    def running(self) -> int:
        """Runs holding a host slot (the worker's frame interval grows with it)."""
        return self.host.running


Slots = RunSlots | TabSlot
"""What a worker or a scan takes its slot from: the host's cap, or a tab's share of it."""

SLOTS = RunSlots()
