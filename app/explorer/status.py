"""The states the explorer's background work reports to the page.

String-valued (:class:`enum.StrEnum`): a status is written into the page as it is, and compares
equal to its text.
"""
from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    """A simulation worker's state, carried by every :class:`~app.explorer.frames.Frame`."""

    STARTING = "starting"
    """A new simulation is built and Run was asked for; the first steps follow."""
    QUEUED = "queued"
    """Run was asked for, but every host-wide run slot is taken (``--max-running``)."""
    RUNNING = "running"
    PAUSED = "paused"
    """Not stepping (Pause, a new scene, Step, or t_end reached)."""
    STOPPED = "stopped"
    """The solver stopped the run (:class:`~solver.simulation.SimulationStopped`): the message
    holds its reason and a hint."""
    ERROR = "error"
    """The scene was refused, or an exception ended the work; Reset starts over."""


class ScanState(StrEnum):
    """A phase-diagram scan's state (:class:`~app.explorer.scan.ScanUpdate`)."""

    QUEUED = "queued"
    """Waiting for a host-wide run slot."""
    COMPUTING = "computing"
    DONE = "done"
    CANCELLED = "cancelled"
    ERROR = "error"

    @property
    def busy(self) -> bool:
        """The scan has not ended yet."""
        return self in (ScanState.QUEUED, ScanState.COMPUTING)
