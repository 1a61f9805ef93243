"""The notebook example (docs/explorer.ipynb) runs: executed by nbclient in a fresh kernel of
this environment, its page plays a run on the kernel's event loop and reports it."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from pairflow.solver.scene import SceneError

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "explorer.ipynb"


def test_the_notebook_example_plays_a_run():
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3").execute()
    last = [o for o in nb.cells[-1].outputs if o.get("name") == "stdout"]
    report = json.loads(last[-1]["text"].strip().splitlines()[-1])
    assert report["kind"] == "drop" and report["W"] == 13.0
    assert report["t"] > 0.01 and report["points"] > 3  # it ran while the kernel awaited
    assert abs(report["delta_x"] - 7.75) < 0.5
    shown = [o for o in nb.cells[3].outputs if o.output_type in ("display_data",
                                                                  "execute_result")]
    assert shown and any("application/vnd.holoviews_load.v0+json" in o.data
                         or "text/html" in o.data for o in shown)


def test_explore_takes_a_scene_in_every_form_and_refuses_a_bad_one():
    import pairflow
    from pairflow.solver.scene import Scene

    base = Scene(kind="drop", W=13.0, Ca=0.3, dx0=7.75)
    for form in (base, base.to_dict(), base.to_json()):
        page = pairflow.explore(form, n_particles=2)
        assert page.worker.scene.to_dict() == base.to_dict()
        page.stop()
    page = pairflow.explore()  # the explorer's default scene
    assert page.worker.scene.W == 15.25
    page.stop()
    with pytest.raises(SceneError, match="W=0.5"):
        pairflow.explore(W=0.5)
    with pytest.raises(SceneError, match="expected a Scene"):
        pairflow.explore(42)
