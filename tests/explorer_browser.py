"""What the explorer's browser tests share: the explorer served in the test's process the way
``pairflow serve`` serves it, and the page's state read from Bokeh's models."""
from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import panel as pn
from conftest import find_free_port, wait_for_liveness

from pairflow.app.explorer import create_app
from pairflow.app.explorer.hosting import Hosting
from pairflow.app.explorer.slots import SLOTS
from pairflow.app.explorer.worker import live_workers, warm_up


@contextlib.contextmanager
def serve_explorer(factory=create_app, max_running: int = 2,
                   **hosting) -> Iterator[tuple[str, Hosting]]:
    """Serve ``factory`` at ``/`` with ``pn.serve``'s keywords of :class:`Hosting` (what
    ``pairflow serve`` passes), ``max_running`` slots; -> (base URL with the hosting's prefix,
    the hosting). Workers left
    over are stopped after: stopping a server destroys no session."""
    warm_up()
    limit, existing = SLOTS.limit, set(live_workers())
    SLOTS.configure(max_running)
    port = find_free_port()
    host = Hosting(port=port, address="127.0.0.1", max_running=max_running, **hosting)
    server = pn.serve({"/": factory}, threaded=True, show=False, verbose=False,
                      **host.serve_kwargs())
    base = f"http://127.0.0.1:{port}{host.prefix}"  # the prefix, if any, included
    try:
        wait_for_liveness(f"{base}/liveness")
        yield base, host
    finally:
        server.stop()
        server.join(timeout=10)
        pn.state.kill_all_servers()
        for w in set(live_workers()) - existing:
            w.stop()
        SLOTS.configure(limit)


STATE_JS = """
() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || docs.length === 0) return null;
  const col = (src, n) => (src.data instanceof Map ? src.data.get(n) : src.data[n]);
  const has = (src, n) => (src.data instanceof Map ? src.data.has(n) : n in src.data);
  const out = {series: null, lines: null, particles: null};
  for (const m of docs[0].all_models) {
    const k = m.constructor.__name__;
    if (k === "ColumnDataSource" && has(m, "nu_err")) out.series = col(m, "t").length;
    if (k === "ColumnDataSource" && has(m, "color") && has(m, "xs"))
      out.particles = col(m, "xs").length;
    if (k === "ContourRenderer") out.lines = (col(m.line_renderer.data_source, "xs") || []).length;
  }
  return out;
}
"""


def pause(page, timeout: float = 30.0) -> None:
    """Click Pause and wait until one more of the server's workers has stopped running: on a
    loaded machine the click can wait behind frame deliveries on the server's event loop for
    several seconds (the workers of every session live in this process)."""
    running = sum(w.running for w in live_workers())
    click(page, "Pause")
    deadline = time.monotonic() + timeout
    while running and sum(w.running for w in live_workers()) >= running:
        if time.monotonic() > deadline:
            raise AssertionError(f"no worker took the Pause within {timeout} s")
        time.sleep(0.1)


def series_after_pause(page, quiet: float = 1.0, timeout: float = 15.0) -> int:
    """The ΔX(t) series length once it has stopped changing for ``quiet`` seconds: a frame
    already in flight when the worker paused may land a little later on a loaded machine."""
    last, since = page.evaluate(STATE_JS)["series"], time.monotonic()
    deadline = since + timeout
    while time.monotonic() < deadline:
        time.sleep(0.1)
        now = page.evaluate(STATE_JS)["series"]
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return last
    raise AssertionError(f"the series kept growing for {timeout} s after Pause")


def wait_state(page, cond: str, timeout=30_000):
    page.wait_for_function(f"(js) => {{ const s = eval(js)(); return s !== null && ({cond}); }}",
                           arg=STATE_JS, timeout=timeout)
    return page.evaluate(STATE_JS)


def click(page, label: str):
    page.locator("button", has_text=label).first.click()


