"""The explorer in a Jupyter notebook: ``pairflow.explore(scene)`` after ``pn.extension()``.

A notebook has no Bokeh server document, so the page's worker runs without its thread:
:class:`KernelRounds`, a task on the kernel's event loop, does one round of its work (apply the
buttons' commands; while running, step for one frame interval, ``worker.FRAME_INTERVAL``, and draw
the frame) every ``NOTEBOOK_PERIOD_MS``, and after each round leaves the loop to the kernel for
at least ``NOTEBOOK_IDLE_MS``, so that other cells (and an ``await asyncio.sleep``) still run.
Pause stops the stepping. ``page.stop()`` ends the rounds (``page.periodic``) and the worker.
"""
from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Any

from pairflow.solver.scene import Scene, SceneError

from .model import ExplorerModel
from .page import ExplorerPage

__all__ = ["explore", "KernelRounds", "NOTEBOOK_PERIOD_MS", "NOTEBOOK_IDLE_MS"]

log = logging.getLogger(__name__)

NOTEBOOK_PERIOD_MS = 100
"""Milliseconds from the start of one of the worker's rounds to the next in a notebook, when the
round is short: a round steps for one frame interval (50 ms), then draws."""
NOTEBOOK_IDLE_MS = 50
"""Milliseconds the kernel's loop is left free after every round, however long the round took. A
round with its frame's streamlines and drawing takes about 140 ms (a drop pair at W = 13); Panel's
periodic callback, which starts the next round at once when one overruns its period, then never
gave the loop back: an ``await asyncio.sleep(6)`` in the next cell returned only when the run
reached t_end, 330 s later."""


class KernelRounds:
    """Calls ``work()`` on the running event loop every ``period_ms``, and always leaves the loop
    free for at least ``idle_ms`` between two calls; without a running loop (a plain script)
    nothing is scheduled and the caller steps ``work`` itself. ``stop()`` ends it."""

    def __init__(self, work: Callable[[], None], period_ms: int = NOTEBOOK_PERIOD_MS,
                 idle_ms: int = NOTEBOOK_IDLE_MS):
        if period_ms <= 0 or idle_ms <= 0:
            raise ValueError(f"period_ms={period_ms}, idle_ms={idle_ms}: both must be > 0 ms "
                             "(a round that never waits keeps the kernel from other cells)")
        self._work = work
        self.period_s, self.idle_s = period_ms / 1000.0, idle_ms / 1000.0
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            loop = None
        self._task = loop.create_task(self._repeat()) if loop is not None else None

    async def _repeat(self) -> None:
        while True:
            start = time.monotonic()
            try:
                self._work()
            except Exception:  # the worker never raises (Worker.process); anything else is a bug
                log.exception("pairflow: a notebook round failed")
            elapsed = time.monotonic() - start
            await asyncio.sleep(max(self.period_s - elapsed, self.idle_s))

    def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            self._task = None


def _scene(scene: Any, fields: dict) -> Scene | None:
    """``scene`` (a Scene, a dict of its fields, its JSON, or None) with ``fields`` over it."""
    if scene is None and not fields:
        return None
    if scene is None:
        base: dict = {}
    elif isinstance(scene, Scene):
        base = scene.to_dict()
    elif isinstance(scene, str):
        base = Scene.from_json(scene).to_dict()
    elif isinstance(scene, dict):
        base = scene
    else:
        raise SceneError(f"scene={scene!r}: expected a Scene, a dict of its fields, its JSON "
                         "text or None (the explorer's default scene)")
    return Scene.from_dict({**base, **fields})


def explore(scene: Any = None, *, run: bool = False, period_ms: int = NOTEBOOK_PERIOD_MS,
            **fields) -> ExplorerPage:
    """An explorer page for a notebook cell, on ``scene`` (a :class:`Scene`, a dict of its
    fields, its JSON, or None for the default scene) with ``fields`` overriding its values;
    ``run=True`` starts it at once. Display the returned page (the cell's last expression).

    Raises :class:`SceneError` for a scene that cannot run, before anything is built."""
    chosen = _scene(scene, fields)
    model = ExplorerModel()
    if chosen is not None:
        model.limits.check(chosen.to_dict())
        model.load(chosen)
    page = ExplorerPage(model)
    page.periodic = KernelRounds(page.worker.process, period_ms=period_ms)
    if run:
        page.run()
    return page
