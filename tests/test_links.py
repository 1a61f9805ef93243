"""Links that reproduce a view (issue 16): the scene and the view in the URL query, parsed and
written back, refused with a message that names the key, and end to end in chromium."""
from __future__ import annotations

import re
from urllib.parse import parse_qs, urlencode, urlparse

import pytest

from pairflow.app.explorer.links import apply_link, parse_query, query_of, search_of
from pairflow.app.explorer.model import ExplorerModel, presets
from pairflow.app.explorer.page import ExplorerPage
from pairflow.solver.scene import Scene, SceneError


def as_args(query: dict) -> dict:
    """A query as Tornado hands it to the session: lists of bytes."""
    return {k: [v.encode()] for k, v in query.items()}


def test_the_issues_example_is_the_scene_it_names():
    scene, view = parse_query(as_args({"kind": "drop", "W": "13", "Ca": "0.3", "dx0": "7.75"}))
    assert scene is not None
    assert scene.to_dict() == Scene(kind="drop", W=13.0, Ca=0.3, dx0=7.75).to_dict()
    assert view == {}
    assert query_of(scene) == {"kind": "drop", "W": "13", "Ca": "0.3", "dx0": "7.75"}


@pytest.mark.parametrize("scene", [
    *[s for s in presets().values() if not s.contours],
    Scene(W=None, kind="drop", Ca=0.3, nu=1.0, dx0=3.1415926535897931, x2_offset=[0.1, -0.25],
          symmetric=False, dt=None, scheme="bdf2", tol=3e-5, t_end=250.0),
    Scene(dt=1e-3, symmetric=True, n_particles=3, kernel_tol=1e-10),
], ids=lambda s: getattr(s, "name", None) or "custom")
def test_a_link_reproduces_its_scene_exactly(scene):
    """Written and read back, every field survives, floats to the last bit (the paper's scenes
    and scenes with the unbounded flow, offsets, a fixed step and the other time schemes)."""
    again, _ = parse_query(parse_qs(urlparse(search_of(scene)).query))
    assert again is not None and again.to_dict() == scene.to_dict()


def test_the_view_travels_with_the_scene():
    model = ExplorerModel()
    model.param.update(field="co-moving (u − U_pair)", log_time=True, speed="0.5 τc/s")
    scene = model.scene()
    q = query_of(scene, model)
    assert q["streamlines"] == "co-moving" and q["log_time"] == "1" and "units" not in q
    assert q["speed"] == "0.5"
    other = ExplorerModel()
    assert apply_link(other, as_args(q))
    assert other.scene().to_dict() == scene.to_dict()
    assert (other.field, other.log_time) == (model.field, model.log_time)
    assert other.speed == "0.5 τc/s" and other.speed_value == 0.5
    assert "speed" not in query_of(scene, ExplorerModel())  # the default speed is not written


@pytest.mark.parametrize("query,message", [
    ({"Cq": "3"}, "the link's key 'Cq' is not a scene field or a view key (did you mean 'Ca'?)"),
    ({"W": "-1"}, "W=-1"),
    ({"W": "abc"}, "W='abc'"),
    ({"kind": "cell"}, "kind='cell'"),
    ({"streamlines": "vorticity"}, "streamlines='vorticity' is not one of"),
    ({"log_time": "maybe"}, "log_time='maybe' must be 0 or 1"),
    ({"speed": "3"}, "speed='3' is not one of max, 10, 2, 0.5"),
    ({"n_particles": "32", "N": "4096"}, "boundary nodes"),
])
def test_a_bad_link_is_refused_by_name_and_changes_nothing(query, message):
    model = ExplorerModel()
    before = model.scene().to_dict()
    with pytest.raises(SceneError, match=re.escape(message)):
        apply_link(model, as_args(query))
    assert model.scene().to_dict() == before


def test_bokeh_keys_and_an_empty_link_leave_the_default_scene():
    model = ExplorerModel()
    before = model.scene().to_dict()
    assert not apply_link(model, {"bokeh-session-id": [b"x"]})
    assert model.scene().to_dict() == before


def test_contours_do_not_fit_in_a_link():
    scene = presets()["W=15.25"]
    own = [(c.nodes - c.centroid).tolist() for c in scene.initial_curves()]
    with_contours = Scene.from_dict({**scene.to_dict(), "shape": "contour", "contours": own})
    with pytest.raises(SceneError, match="share its downloaded JSON"):
        query_of(with_contours)
    assert search_of(with_contours) == ""


def test_the_page_starts_from_its_link_or_says_why_not():
    page = ExplorerPage(link=as_args({"kind": "drop", "W": "13", "Ca": "0.3", "dx0": "7.75"}))
    assert page._scene.to_dict() == Scene(kind="drop", W=13.0, Ca=0.3, dx0=7.75).to_dict()
    assert "drop(s), W = 13 R, Ca = 0.3, ΔX_init = 7.75 R" in page.scene_note.object
    assert not page.alert.visible
    page.worker.stop()
    bad = ExplorerPage(link=as_args({"W": "0.5"}))
    assert bad.alert.visible and "the link's scene" in bad.alert.object
    assert bad._scene.to_dict() == ExplorerModel().scene().to_dict()
    bad.worker.stop()


@pytest.mark.e2e
def test_a_url_reproduces_a_scene_and_follows_the_view(page):
    from explorer_browser import serve_explorer, wait_state

    link = urlencode({"kind": "drop", "W": "13", "Ca": "0.3", "dx0": "7.75"})
    note = "drop(s), W = 13 R, Ca = 0.3, ΔX_init = 7.75 R"
    with serve_explorer() as (base, _):
        page.goto(f"{base}/?{link}")
        page.get_by_text(note).first.wait_for(timeout=60_000)
        wait_state(page, "s.series > 3", timeout=60_000)  # it runs the link's scene
        page.locator("button", has_text="co-moving").first.click()
        page.wait_for_function("() => window.location.search.includes('streamlines=co-moving')",
                               timeout=30_000)
        shared = page.url
        assert parse_qs(urlparse(shared).query)["kind"] == ["drop"]
        other = page.context.new_page()  # the link, opened elsewhere: the same scene and view
        errors: list[str] = []
        other.on("pageerror", lambda e: errors.append(str(e)))
        other.goto(shared)
        other.get_by_text(note).first.wait_for(timeout=60_000)
        other.locator("button.bk-active", has_text="co-moving").first.wait_for(timeout=30_000)
        assert page.errors == [] and errors == []
