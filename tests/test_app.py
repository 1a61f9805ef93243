"""The kernels preview page (app.preview) and the ``pairflow`` command: unit tests, and end-to-end
ones in chromium. The explorer that ``pairflow serve`` shows is tested in test_explorer.py."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import panel as pn
import pytest
from bokeh.models import ContourRenderer
from conftest import assert_subprocess_serves

from pairflow.app import cli
from pairflow.app.preview import (
    WALL_DRAWN,
    PreviewModel,
    create_app,
    cross_channel_grid,
    stream_levels,
)

ROOT = Path(__file__).resolve().parents[1]


def contour_renderer(app) -> ContourRenderer:
    """The streamlines' renderer in a page built by :func:`create_app`."""
    (pane,) = app.select(pn.pane.Bokeh)
    return pane.object.select_one({"type": ContourRenderer})


def line_points(renderer: ContourRenderer) -> int:
    return sum(len(x) for x in renderer.line_renderer.data_source.data["xs"])


@pytest.fixture(scope="module")
def model_and_app():
    model = PreviewModel()
    return model, create_app(model)


def test_create_app_draws_streamlines(model_and_app):
    _, app = model_and_app
    renderer = contour_renderer(app)
    data = renderer.line_renderer.data_source.data
    assert len(data["xs"]) == len(data["ys"]) > 0
    assert line_points(renderer) > 100
    assert len(renderer.fill_renderer.data_source.data["xs"]) > 0


def test_streamlines_stay_in_the_channel(model_and_app):
    model, app = model_and_app
    ys = np.concatenate([np.asarray(y, dtype=float) for y in
                         contour_renderer(app).line_renderer.data_source.data["ys"]])
    ys = ys[np.isfinite(ys)]
    assert np.all(np.abs(ys) <= 0.5 * model.W + 1e-9)


def test_changing_W_updates_the_figure(model_and_app):
    model, app = model_and_app
    renderer = contour_renderer(app)
    (pane,) = app.select(pn.pane.Bokeh)
    before = [np.array(x, dtype=float) for x in renderer.line_renderer.data_source.data["xs"]]
    W0 = model.W
    try:
        model.W = W0 + 2.0
        after = renderer.line_renderer.data_source.data["xs"]
        assert line_points(renderer) > 100
        changed = len(after) != len(before) or any(
            a.shape != b.shape or not np.allclose(a, b, equal_nan=True)
            for a, b in zip((np.asarray(x, dtype=float) for x in after), before)
        )
        assert changed
        assert pane.object.y_range.end > 0.5 * (W0 + 2.0)
    finally:
        model.W = W0


def test_induced_flow_carries_no_net_flux(model_and_app):
    # A point force between walls drives no net flux (channel_green.md §3): ψ, integrated from the
    # bottom wall, comes back to 0 on the top wall, up to the quadrature across the particle.
    model, _ = model_and_app
    for particle in ("drop", "vesicle"):
        flow = PreviewModel(W=model.W, N=model.N, particle=particle).flow()
        assert np.max(np.abs(flow.psi)) > 0
        assert flow.wall_flux < 5e-3, particle


def test_stream_levels_avoid_zero_and_cover_the_field():
    psi = np.linspace(-3.0, 2.0, 50)
    levels = stream_levels(psi, n=5)
    assert len(levels) == 12
    assert np.all(np.diff(levels) > 0)
    assert not np.any(levels == 0.0)
    assert levels[0] < psi.min() and levels[-1] > psi.max()


def test_cross_channel_grid_spans_the_channel_and_refines_the_particle():
    model = PreviewModel()
    curve = model.curve()
    x2 = cross_channel_grid(curve, model.W, 81)
    assert x2[0] == -0.5 * model.W and x2[-1] == 0.5 * model.W
    assert np.all(np.diff(x2) > 0)
    in_band = np.abs(x2) <= np.abs(curve.nodes[:, 1]).max()
    assert np.diff(x2)[in_band[:-1]].max() < 0.5 * np.diff(x2).max()


# --- the command line ------------------------------------------------------------------------


def test_serve_rejects_an_unknown_option(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--no-such-option"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --no-such-option" in capsys.readouterr().err


def test_a_command_is_required(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2
    assert "required" in capsys.readouterr().err


def test_serve_defaults_and_options(monkeypatch):
    import os

    from pairflow.app.explorer import create_app as explorer
    from pairflow.app.explorer.slots import SLOTS

    calls = []
    monkeypatch.setattr(pn, "serve", lambda panels, **kw: calls.append((panels, kw)))
    monkeypatch.setattr(SLOTS, "limit", SLOTS.limit)  # restored after the test
    assert cli.main(["serve"]) == 0
    panels, kw = calls[-1]
    assert panels == {"/": explorer}
    assert SLOTS.limit == (os.cpu_count() or 1)
    assert kw["port"] == 5006 and kw["address"] == "localhost"
    assert kw["show"] is False and kw["liveness"] is True
    assert kw["websocket_origin"] == ["localhost:5006", "127.0.0.1:5006"]

    cli.main(["serve", "--port", "8000", "--address", "0.0.0.0", "--show",
              "--allow-websocket-origin", "a.example:80", "--allow-websocket-origin", "b:1"])
    _, kw = calls[-1]
    assert kw["port"] == 8000 and kw["address"] == "0.0.0.0" and kw["show"] is True
    assert kw["websocket_origin"] == ["a.example:80", "b:1"]

    cli.main(["serve", "--max-running", "3"])
    assert SLOTS.limit == 3


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_serve_refuses_a_bad_max_running(value, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--max-running", value])
    assert exc.value.code == 2
    assert "--max-running" in capsys.readouterr().err


def test_python_m_pairflow_serve_answers(free_port):
    """The real command, in a subprocess: /liveness answers and / serves a Bokeh page."""
    assert_subprocess_serves([sys.executable, "-m", "pairflow", "serve", "--port", str(free_port),
                              "--address", "127.0.0.1"], free_port, cwd=ROOT)


# --- end to end: served by Panel, rendered by Debian's chromium --------------------------------

# Reads the streamlines' renderer and the plot's x2 range out of the page's Bokeh document.
PAGE_STATE_JS = """
() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || docs.length === 0) return null;
  const col = (src, name) => (src.data instanceof Map ? src.data.get(name) : src.data[name]);
  let points = null, y_end = null;
  for (const m of docs[0].all_models) {
    const kind = m.constructor.__name__;
    if (kind === "ContourRenderer") {
      const xs = col(m.line_renderer.data_source, "xs") || [];
      points = 0;
      for (const x of xs) points += x.length;
    } else if (kind === "Figure" || kind === "Plot") {
      y_end = m.y_range.end;
    }
  }
  return points === null ? null : {points: points, y_end: y_end};
}
"""


@pytest.mark.e2e
def test_served_page_shows_streamlines(serve_app, page):
    create_app()  # compile the kernels before the page asks for them
    url = serve_app(create_app)
    page.goto(url)
    page.wait_for_function(
        "(js) => { const s = eval(js)(); return s !== null && s.points > 0; }",
        arg=PAGE_STATE_JS,
        timeout=60_000,
    )
    state = page.evaluate(PAGE_STATE_JS)
    assert state["points"] > 100
    W0 = PreviewModel().W
    assert state["y_end"] == pytest.approx((0.5 + WALL_DRAWN) * W0)
    page.wait_for_selector(".bk-Canvas, canvas", state="attached", timeout=10_000)

    # A change made in the browser reaches the server and comes back as new data: one step of
    # the W slider with the keyboard.
    handle = page.locator(".noUi-handle").first
    handle.focus()
    handle.press("ArrowRight")
    page.wait_for_function(
        "([js, y0]) => { const s = eval(js)(); return s !== null && s.y_end > y0 + 1e-9; }",
        arg=[PAGE_STATE_JS, state["y_end"]],
        timeout=60_000,
    )
    assert page.evaluate(PAGE_STATE_JS)["points"] > 100
    assert page.errors == []
