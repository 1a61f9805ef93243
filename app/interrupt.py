"""SIGINT and SIGTERM for the long commands (``pairflow run``, ``pairflow sweep``): a flag their
loops ask, so that they end cleanly, with their files written.

Ctrl-C sends SIGINT; ``docker stop``, ``timeout`` and batch schedulers send SIGTERM, whose
default would end the process at once, mid-write, with the shell's status 143 and nothing saved
since the last checkpoint. Under :class:`Interrupt` either signal only sets the flag; the command
then stops at its next step (a run: its checkpoint written; a sweep: its finished tasks kept) and
exits with :attr:`Interrupt.exit_status`, 128 + the signal as a shell reports it. A second signal
aborts at once (``KeyboardInterrupt``), for a stop that takes too long.
"""
from __future__ import annotations

import signal

__all__ = ["Interrupt"]


class Interrupt:
    """``with Interrupt() as interrupt:`` SIGINT and SIGTERM set :attr:`requested` (the handlers
    before are given back at the end; outside the main thread the signals keep theirs)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._old: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        """The signal received, e.g. ``"SIGTERM"`` (``"SIGINT"`` if none was)."""
        return signal.Signals(self.signum or signal.SIGINT).name

    @property
    def exit_status(self) -> int:
        """The shell's convention, 128 + the signal: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + (self.signum or signal.SIGINT)

    def __enter__(self):
        for sig in self.SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: the signals keep their handlers
                pass
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        return False
