"""Explorer pages without a browser, for the tests: synchronous, with their own run slots."""
from __future__ import annotations

from pairflow.app.explorer.page import ExplorerPage
from pairflow.app.explorer.slots import RunSlots
from pairflow.solver.scene import Scene

SMALL = dict(W=6.0, N=32, dx0=5.0, tol=1e-3)  # a quick scene for the worker tests


def new_page() -> ExplorerPage:
    """A synchronous page (no document, no thread) with its own run slots: the host-wide ones
    are left to the served tests."""
    return ExplorerPage(slots=RunSlots(1))


def small_page() -> ExplorerPage:
    """A synchronous page on a small, fast scene."""
    page = new_page()
    page.load_scene_json(Scene(**SMALL).to_json())
    return page
