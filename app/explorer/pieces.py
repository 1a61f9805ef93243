"""New pages go into their tabs one piece at a time for the whole server, with the event loop
free between two pieces.

A served page goes into its document in pieces (:meth:`~app.explorer.page.ExplorerPage.start`),
each 55-290 ms of the event loop. When each tab chained its own next piece on the next tick,
k tabs opening at once put k pieces in every turn of the loop, and ``/liveness``, the running
tabs' frames and every click waited behind all of them: up to 7.7 s with 30 tabs
(``benchmarks/results/load_ed8c79a.json``), against 1.2 s through this line (``load.json``).

:func:`submit` queues the pieces of all tabs in one first-come-first-served line per event loop,
runs one, and only then the next, after a rest (:data:`REST_MIN_S`, or as long as the piece took
when another tab's piece is waiting). Whatever arrives meanwhile runs in the rest, so it waits
behind one piece, not behind one per tab, and opening pages takes at most half of a busy loop.
"""
from __future__ import annotations

import asyncio
import logging
import time
import weakref
from collections import deque
from collections.abc import Callable
from typing import Any

__all__ = ["submit", "PieceGate", "REST_MIN_S", "REST_PER_PIECE", "PIECE_TIMEOUT_S"]

log = logging.getLogger(__name__)

REST_MIN_S = 0.02
"""Seconds the loop is left to everything else after every piece: one turn of the loop runs all
that is ready then (a ``/liveness`` request, a frame, a click), whatever its length, so a short
rest is enough to let them through; longer ones only delay the page."""

REST_PER_PIECE = 1.0
"""Rest after a piece, as a multiple of the piece's own time, when a piece of another tab is
waiting: with 1, opening pages takes at most half of the loop while tabs compete for it (the
running tabs' frames get the other half), and a tab that opens alone is not slowed by it."""

PIECE_TIMEOUT_S = 5.0
"""Seconds the line waits for a piece it has scheduled to run. A document whose session is
destroyed drops its callbacks, and a piece that never runs must not hold up every later tab."""

class PieceGate:
    """One line of pieces on one event loop (:func:`submit` keeps one per loop). Each piece
    belongs to a tab's document: the rest is longer only when a piece of another document is
    waiting."""

    def __init__(self, rest_min_s: float = REST_MIN_S, rest_per_piece: float = REST_PER_PIECE,
                 timeout_s: float = PIECE_TIMEOUT_S):
        if not rest_min_s >= 0 or not rest_per_piece >= 0 or not timeout_s > 0:
            raise ValueError(f"PieceGate: rest_min_s = {rest_min_s!r} and rest_per_piece = "
                             f"{rest_per_piece!r} must be ≥ 0 and timeout_s = {timeout_s!r} > 0")
        self.rest_min_s, self.rest_per_piece, self.timeout_s = rest_min_s, rest_per_piece, timeout_s
        self._line: deque[tuple[Any, Callable[[], None]]] = deque()
        self._driver: asyncio.Task | None = None

    def submit(self, doc: Any, piece: Callable[[], None]) -> None:
        """Queue ``piece``; in its turn ``doc.add_next_tick_callback`` runs it (with the
        document locked). Call it on the loop."""
        self._line.append((doc, piece))
        if self._driver is None or self._driver.done():
            self._driver = asyncio.get_running_loop().create_task(self._drive())

    async def _drive(self) -> None:
        try:
            await self._run_line()
        finally:  # a finished driver holds its loop; the gates hold loops only weakly
            self._driver = None

    async def _run_line(self) -> None:
        loop = asyncio.get_running_loop()
        while self._line:
            doc, piece = self._line.popleft()
            done: asyncio.Future[float] = loop.create_future()

            def run(piece=piece, done=done) -> None:
                t0 = time.perf_counter()
                try:
                    piece()
                finally:
                    if not done.done():
                        done.set_result(time.perf_counter() - t0)

            try:
                doc.add_next_tick_callback(run)
            except Exception:  # a document already gone: its piece is moot, the line goes on
                log.debug("pairflow: a page piece could not be scheduled", exc_info=True)
                continue
            try:
                took = await asyncio.wait_for(done, self.timeout_s)
            except TimeoutError:
                took = 0.0
            await asyncio.sleep(self.rest(doc, took))

    def rest(self, doc: Any, took: float) -> float:
        """Seconds to leave the loop after a piece of ``doc``'s that took ``took`` seconds."""
        if any(other is not doc for other, _ in self._line):
            return max(self.rest_min_s, self.rest_per_piece * took)
        return self.rest_min_s


_GATES: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, PieceGate] = (
    weakref.WeakKeyDictionary())


def submit(doc: Any, piece: Callable[[], None]) -> None:
    """Queue ``piece`` in the line of the running event loop (see :class:`PieceGate.submit`)."""
    loop = asyncio.get_running_loop()
    gate = _GATES.get(loop)
    if gate is None:
        gate = _GATES[loop] = PieceGate()
    gate.submit(doc, piece)
