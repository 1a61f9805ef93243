"""Stopping a long computation from outside: a ``should_stop()`` callback asked inside its loops.

The explorer's scans (a lost connection, the Cancel button) and ``pairflow sweep`` (SIGINT,
SIGTERM) pass ``should_stop`` down to the time steps of a run and the iterations of a Newton
solve, which call :func:`check` once per step or iteration: a held run takes seconds to
minutes, a step or an iteration a fraction of a second, so a stop asked between two of them
takes effect within about that. :class:`Cancelled` unwinds the computation; the function that
was given ``should_stop`` by its caller catches it and returns what it has, marked stopped.
"""
from __future__ import annotations

from collections.abc import Callable

__all__ = ["Cancelled", "ShouldStop", "check"]

ShouldStop = Callable[[], bool] | None
"""``should_stop()``: True once the computation is to end; None: never."""


class Cancelled(Exception):
    """``should_stop()`` said True inside a computation (not an error: nothing failed)."""

    def __init__(self, where: str = "cancelled"):
        super().__init__(where)


def check(should_stop: ShouldStop, where: str = "cancelled") -> None:
    """Raise :class:`Cancelled` (``where``: what was stopped) if ``should_stop()`` is True."""
    if should_stop is not None and should_stop():
        raise Cancelled(where)
