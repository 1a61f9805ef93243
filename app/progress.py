"""The progress line of the long commands (``pairflow run``, ``pairflow sweep``), on stderr.

One line: how far (``done`` of ``total``, in a unit: τc of simulated time, tasks), the rates
over the last :data:`RATE_WINDOW` seconds of wall time, the ETA they give, and a note (ΔX, failed
tasks). On a terminal it is rewritten in place (``\\r``) at most 4 times a second; into a log (not a
terminal) it is one line every 10 s, so that a log stays readable.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

__all__ = ["Progress", "duration", "EVERY_TTY", "EVERY_LOG", "RATE_WINDOW"]

EVERY_TTY = 0.25
"""Seconds between in-place updates on a terminal (faster is flicker, not information)."""
EVERY_LOG = 10.0
"""Seconds between progress lines when the stream is not a terminal."""
RATE_WINDOW = 30.0
"""Seconds of wall time the rates and the ETA are measured over: recent enough to follow a run
that slows down (a pair closing in needs smaller steps), long enough not to jitter."""
BAR_WIDTH = 30


def duration(s: float) -> str:
    """``4.2s``, ``42s``, ``3m07s``, ``2h05m``; ``?`` for an unknown (infinite or nan) time."""
    if not math.isfinite(s):
        return "?"
    if s < 10:
        return f"{s:.1f}s"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class Progress:
    """``update(done)`` as the work goes on, ``close()`` at the end; a no-op with ``quiet``.

    ``total``: where ``done`` ends (may grow: ``update(done, total=...)``); ``unit``: of both
    (``"τc"``, ``"tasks"``); ``label``: before ``done`` (``"t = "``); ``per``: what one
    ``update`` call stands for, whose rate is shown too (``"steps"``: steps/s); ``bar``: a
    ``[###...]`` bar in front."""

    def __init__(self, total: float = 0.0, unit: str = "", *, label: str = "", per: str = "",
                 bar: bool = False, stream=None, quiet: bool = False):
        self.total, self.unit, self.label, self.per, self.bar = total, unit, label, per, bar
        self.stream = sys.stderr if stream is None else stream
        self.enabled = not quiet
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.every = EVERY_TTY if self.tty else EVERY_LOG
        self.samples: deque = deque()  # (wall, done, updates)
        self.updates = 0
        self.done = 0.0
        self.note = ""
        self.last = -math.inf if self.tty else time.monotonic()
        self.shown = True  # nothing new to show yet
        self.width = 0

    def update(self, done: float, *, total: float | None = None, note: str = "",
               force: bool = False) -> None:
        """``done`` so far (and the ``note`` after it); shown if the last line is old enough."""
        self.updates += 1
        self.done, self.note, self.shown = done, note, False
        if total is not None:
            self.total = total
        now = time.monotonic()
        self.samples.append((now, done, self.updates))
        while len(self.samples) > 2 and now - self.samples[1][0] > RATE_WINDOW:
            self.samples.popleft()
        if self.enabled and (force or now - self.last >= self.every):
            self.show(now)

    def line(self, now: float | None = None) -> str:
        """The progress line as it would be shown now."""
        now = time.monotonic() if now is None else now
        rate = per_s = math.nan
        if len(self.samples) >= 2:
            w0, d0, u0 = self.samples[0]
            wall = now - w0
            if wall > 0:
                rate, per_s = (self.done - d0) / wall, (self.updates - u0) / wall
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        parts = [f"{self.label}{self.done:.6g} / {self.total:g} {self.unit}"]
        if self.per:
            parts.append(f"{per_s:.3g} {self.per}/s")
        parts += [f"{rate:.3g} {self.unit}/s", f"ETA {duration(eta)}"]
        if self.note:
            parts.append(self.note)
        text = "  ".join(parts)
        if self.bar:
            filled = int(BAR_WIDTH * min(self.done / self.total, 1.0)) if self.total > 0 else 0
            text = f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] " + text
        return text

    def show(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        self.last, self.shown = now, True
        text = self.line(now)
        if self.tty:
            self.stream.write("\r" + text.ljust(self.width))
            self.width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """Show the last state (if not shown yet) and end the line."""
        if not self.enabled:
            return
        if not self.shown:
            self.show()
        if self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()
            self.width = 0
