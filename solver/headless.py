"""Headless runs into a run directory: a Simulation stepped to its ``t_end``, checkpointed.

:func:`open_run` makes (or, ``resume=True``, reopens) the run of a scene in a directory;
:meth:`HeadlessRun.run` steps it to the scene's ``t_end`` and writes, every ``checkpoint_every``
wall seconds and at the end, the directory's files (see :mod:`solver.checkpoint` for the formats):
``scene.json``, ``history.csv``, ``shapes.npz`` and ``checkpoint.npz``. ``pairflow run``
(:mod:`pairflow.app.run_cli`) is this with its options parsed, a progress line and Ctrl-C.

Time grid
---------
The run steps towards the output times ``k·output_dt`` (k = 1, 2, …; the last is ``t_end``),
shortening the step that would pass one so as to land on it, as ``Simulation.snapshots`` does. A
run that ends at a ``t_end`` off this grid shortens its last step to land there, which a longer run
would not do; its checkpoint is therefore the state *before* that step, so a resumed run repeats
the longer run's steps exactly (the files written hold the final state all the same). A run split
in two, to ``t1`` then resumed to ``t2``, gives bit-for-bit the run to ``t2`` with the
step-doubling scheme (the default). With ``scheme="bdf2"`` the resumed run restarts its memory of
past states (two step-doubling steps, docs/stepper.md), which the checkpoint does not hold: it
differs from the uninterrupted run by the start-up's error.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from . import checkpoint as ck
from .scene import Scene, SceneError
from .simulation import T_EPS, Simulation

__all__ = ["DONE", "STOPPED", "INTERRUPTED", "RunDirError", "RunExists", "SceneMismatch",
           "CheckpointPastEnd", "HeadlessRun", "open_run", "scene_differences"]

DONE, STOPPED, INTERRUPTED = "done", "stopped", "interrupted"
"""How :meth:`HeadlessRun.run` ended: ``t_end`` reached; the simulation stopped (its ``stopped``
says why); asked to stop (``stop_requested``) with a checkpoint written to resume from."""


class RunDirError(ValueError):
    """A run directory that cannot hold this run (the message says which and why)."""


class RunExists(RunDirError):
    """A fresh run asked for in a directory that already holds one (neither resume nor
    overwrite)."""


class SceneMismatch(ck.CheckpointError):
    """Resuming with a scene that differs from the run's (only ``t_end`` may change)."""


class CheckpointPastEnd(ck.CheckpointError):
    """Resuming from a checkpoint beyond the scene's ``t_end``."""


def scene_differences(a: dict, b: dict, ignore=("t_end",)) -> list[str]:
    """``"name (given A, in the run B)"`` for every field of scene dict ``a`` that ``b`` holds
    otherwise."""
    return [f"{k} (given {_short(a.get(k))}, in the run {_short(b.get(k))})"
            for k in a if k not in ignore and a.get(k) != b.get(k)]


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


class HeadlessRun:
    """A Simulation and its run directory ``out``; ``next_output`` is the index ``k`` of the next
    output time ``k·output_dt`` (part of every checkpoint)."""

    def __init__(self, sim: Simulation, out: str | os.PathLike, next_output: int = 1,
                 checkpoint_every: float = 60.0):
        self.sim, self.out = sim, Path(out)
        self.k = next_output
        self.every = checkpoint_every
        self.resume_point: ck.Checkpoint | None = None  # before an off-grid landing on t_end
        self.last_checkpoint = time.monotonic()

    def checkpoint(self, dt: float | None = None, rejected: int | None = None) -> None:
        """Write the checkpoint (the one before an off-grid landing on ``t_end`` once there is
        one), the history and the shapes."""
        if self.resume_point is not None:
            c = self.resume_point
        else:
            c = ck.capture(self.sim, self.k, dt=dt, rejected=rejected)
        sim, out = self.sim, self.out
        ck.write_checkpoint(out / ck.CHECKPOINT_FILE, c)
        sim.history.to_csv(out / ck.HISTORY_FILE, len(sim.state.curves))
        ck.write_shapes(out / ck.SHAPES_FILE, sim)
        self.last_checkpoint = time.monotonic()

    def run(self, on_step: Callable[[Simulation], None] | None = None,
            stop_requested: Callable[[], bool] | None = None) -> str:
        """Step to the scene's ``t_end`` (:data:`DONE`, :data:`STOPPED` or :data:`INTERRUPTED`);
        ``on_step(sim)`` after every accepted step; ``stop_requested()`` is asked before every
        step (a checkpoint is written before it returns :data:`INTERRUPTED`)."""
        sim = self.sim
        sc = sim.scene
        t_end, odt = sc.t_end, sc.output_dt
        while sim.state.t < t_end - T_EPS:
            grid = self.k * odt
            target = min(grid, t_end)
            while sim.state.t < target - T_EPS:
                if stop_requested is not None and stop_requested():
                    self.checkpoint()
                    return INTERRUPTED
                remaining = target - sim.state.t
                shorten = sim.dt > remaining
                if shorten and target != grid and self.resume_point is None:
                    self.resume_point = ck.capture(sim, self.k)
                dt_before, rejected_before = sim.dt, sim.rejected
                if not sim.step(max_dt=remaining):
                    # the state is the last good one; dt and the count as before the failed step
                    self.checkpoint(dt=dt_before, rejected=rejected_before)
                    return STOPPED
                if on_step is not None:
                    on_step(sim)
                if time.monotonic() - self.last_checkpoint >= self.every:
                    self.checkpoint()
            if target == grid:
                self.k += 1
        self.checkpoint()
        return DONE


def open_run(scene: Scene, out: str | os.PathLike, *, resume: bool = False,
             overwrite: bool = False, checkpoint_every: float = 60.0) -> HeadlessRun:
    """The run of ``scene`` in directory ``out``, its ``scene.json`` written: fresh (the initial
    state's files written at once, so no stale file of an overwritten run remains) or, with
    ``resume``, restored from ``out``'s checkpoint.

    Nothing is written before every check has passed. Raises :class:`RunDirError` (``out`` is a
    file; :class:`RunExists`: it holds a run and neither ``resume`` nor ``overwrite``),
    :class:`~solver.checkpoint.CheckpointError` (no or a bad checkpoint; :class:`SceneMismatch`,
    :class:`CheckpointPastEnd`), what ``Simulation(scene)`` raises for a scene it cannot run
    (SceneError, NotImplementedError, ValueError), and OSError if ``out`` cannot be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"{out} exists and is not a directory")
    ckpt_path = out / ck.CHECKPOINT_FILE
    ckpt = None
    if resume:
        ckpt = ck.load(ckpt_path)
        try:
            stored = Scene.from_json(ckpt.scene_json)
        except SceneError as e:
            raise ck.CheckpointError(f"the scene of the checkpoint in {out}: {e}") from None
        diff = scene_differences(scene.to_dict(), stored.to_dict())
        if diff:
            raise SceneMismatch(f"the scene given differs from the one of the run in {out}: "
                                f"{'; '.join(diff)}. Only t_end may change on resume")
        if ckpt.t > scene.t_end + T_EPS:
            raise CheckpointPastEnd(f"the checkpoint in {out} is at t = {ckpt.t:g}, beyond "
                                    f"t_end={scene.t_end!r}")
    elif ckpt_path.exists() and not overwrite:
        raise RunExists(f"{out} already holds a run ({ck.CHECKPOINT_FILE})")

    sim = Simulation(scene)
    if ckpt is not None:
        ck.restore(sim, ckpt)
    out.mkdir(parents=True, exist_ok=True)
    ck.remove_stale_temporaries(out)  # a run killed mid-write (SIGKILL) left them
    ck.write_scene(out / ck.SCENE_FILE, scene)
    run = HeadlessRun(sim, out, ckpt.next_output if ckpt is not None else 1, checkpoint_every)
    if ckpt is None:
        run.checkpoint()
    return run
