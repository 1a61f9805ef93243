"""The explorer: a Panel page per browser session whose background worker runs a scene and
streams particle contours, streamlines and ΔX(t) to Bokeh plots.

- :mod:`.model` — the scene parameters (widgets), accuracy presets, the paper's reference numbers;
- :mod:`.run` — the state of one run: simulation, status, decimated ΔX(t) points, rates;
- :mod:`.frames` — the :class:`~.frames.Frame` of plain arrays built from a run for the page;
- :mod:`.worker` — the per-session simulation thread and its commands;
- :mod:`.mailbox` — the single-slot "latest wins" hand-over from a thread to the document;
- :mod:`.pacing` — the tab's echo of each frame it applied: a slow tab gets fewer frames;
- :mod:`.status` — the run's and the scan's states (string enums);
- :mod:`.slots` — the host-wide cap on running simulations (``--max-running``);
- :mod:`.hosting` — ``pairflow serve``'s options as ``pn.serve`` keywords (signed sessions,
  message size); :mod:`.limits` — what one tab may ask for (``--max-nodes``);
- :mod:`.connection` — a closed websocket: the worker frees its slot, the page says so;
- :mod:`.upload` — the scene-file input that checks a file's size in the browser;
- :mod:`.streamlines` — which iso-lines of ψ to draw (the field: :mod:`solver.flowfield`);
- :mod:`.plots` — the Bokeh figures and how a frame updates them;
- :mod:`.diagrams` — the precomputed phase diagrams and the data drawn from them;
- :mod:`.scan` — "Recompute this W" in a background thread;
- :mod:`.phase` — the "Phase diagram" view: precomputed branches, the running scene on them,
  a scan of the current W on demand;
- :mod:`.page` — one session: controls, plots, worker (:func:`create_app`).

``pairflow serve`` serves :func:`create_app`; ``panel serve app/explorer/serve.py`` works too.
"""
from .page import ExplorerPage, create_app

__all__ = ["ExplorerPage", "create_app"]
