"""The explorer in a Jupyter notebook: ``pairflow.explore(scene)`` after ``pn.extension()``.

A notebook has no Bokeh server document, so the page's worker runs without its thread: a Panel
periodic callback on the kernel's event loop does one round of its work every
``NOTEBOOK_PERIOD_MS`` (apply the buttons' commands; while running, step for one frame
interval, ``worker.FRAME_INTERVAL``, and draw the frame). A round takes at most 50 ms of every
100 ms (not counting the frame's drawing), and between rounds the kernel answers other cells.
Pause stops the stepping. ``page.stop()`` ends the callback (``page.periodic``) and the worker.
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
    page.periodic = pn.state.add_periodic_callback(page.worker.process, period=period_ms)
    if run:
        page.run()
    return page
