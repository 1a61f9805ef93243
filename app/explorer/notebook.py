"""The explorer in a Jupyter notebook: ``pairflow.explore(scene)`` after ``pn.extension()``.

A notebook has no Bokeh server document, so the page's worker runs without its thread: a Panel
periodic callback on the kernel's event loop does one round of its work every
``NOTEBOOK_PERIOD_MS`` (apply the buttons' commands; while running, step for one frame
interval, ``worker.FRAME_INTERVAL``, and draw the frame). The kernel is therefore busy about
half of the time while a run plays; between rounds it answers other cells. Pause stops the
stepping. ``page.stop()`` ends the callback and the worker.
"""
from __future__ import annotations

from typing import Any

import panel as pn

from pairflow.solver.scene import Scene, SceneError

from .model import ExplorerModel
from .page import ExplorerPage

__all__ = ["explore", "NOTEBOOK_PERIOD_MS"]

NOTEBOOK_PERIOD_MS = 100
"""Milliseconds between the worker's rounds in a notebook: each round runs for at most one frame
interval (50 ms), so the kernel stays free for the other half."""


def _scene(scene: Any, fields: dict) -> Scene | None:
    if isinstance(scene, Scene):
        if fields:
            return Scene.from_dict({**scene.to_dict(), **fields})
        return scene
    if isinstance(scene, str):
        return Scene.from_json(scene) if not fields else Scene.from_dict(
            {**Scene.from_json(scene).to_dict(), **fields})
    if isinstance(scene, dict):
        return Scene.from_dict({**scene, **fields})
    if scene is None:
        return Scene.from_dict(fields) if fields else None
    raise SceneError(f"scene={scene!r}: expected a Scene, a dict of its fields, its JSON text or "
                     "None (the explorer's default scene)")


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
    callback = pn.state.add_periodic_callback(page.worker.process, period=period_ms)
    stop = page.stop

    def stop_all() -> None:
        callback.stop()
        stop()

    page.stop = stop_all  # type: ignore[method-assign]
    if run:
        page.run()
    return page
