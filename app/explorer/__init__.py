"""The explorer: a Panel page per browser session whose background worker runs a scene and
streams particle contours, streamlines and ΔX(t) to Bokeh plots.

- :mod:`.model` — the scene parameters (widgets), accuracy presets, the paper's reference numbers;
- :mod:`.worker` — the per-session simulation thread and the frames it hands to the page;
- :mod:`.slots` — the host-wide cap on running simulations (``--max-running``);
- :mod:`.streamlines` — stream function ψ on a grid, whose iso-lines are the streamlines;
- :mod:`.plots` — the Bokeh figures and how a frame updates them;
- :mod:`.phase` — the "Phase diagram" view: precomputed branches, the running scene on them,
  a scan of the current W on demand;
- :mod:`.page` — one session: controls, plots, worker (:func:`create_app`).

``pairflow serve`` serves :func:`create_app`; ``panel serve app/explorer/serve.py`` works too.
"""
from .page import ExplorerPage, create_app

__all__ = ["ExplorerPage", "create_app"]
