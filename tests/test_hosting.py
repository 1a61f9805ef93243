"""The explorer hosted for a lab (issue 15), end to end in Debian's chromium: signed sessions, Step
inside the run cap, a lost connection shown and its slot freed, the upload size limit, and the
messages for values a widget or a file should never have sent."""
from __future__ import annotations

import json
import logging
import time
import urllib.error
import urllib.request

import panel as pn
import pytest
from explorer_browser import STATE_JS, click, serve_explorer, wait_state

from pairflow.app.explorer import create_app
from pairflow.app.explorer.connection import LOST_TEXT
from pairflow.app.explorer.hosting import MAX_UPLOAD_BYTES
from pairflow.app.explorer.slots import SLOTS
from pairflow.app.explorer.worker import live_workers
from pairflow.solver.scene import Scene

pytestmark = pytest.mark.e2e


def status_code(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_a_chosen_or_empty_session_id_is_refused_and_the_page_loads(page):
    with serve_explorer() as (base, host):
        assert host.sign_sessions
        response = page.goto(f"{base}/?bokeh-session-id=victims-session")
        assert response is not None and response.status == 403
        assert status_code(f"{base}/?bokeh-session-id=") == 403  # was a 500 unsigned
        page.errors.clear()  # the 403's own console line
        response = page.goto(f"{base}/")
        assert response is not None and response.status == 200
        wait_state(page, "s.series > 3", timeout=60_000)
        assert page.errors == []


def http_get(url: str) -> tuple[int, str]:
    """The status and body of a GET, an error status included."""
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode("utf-8", "replace")


@pytest.mark.parametrize("sign", [True, False], ids=["signed", "unsigned"])
def test_an_empty_session_id_is_refused_without_a_traceback(sign, caplog):
    """``/?bokeh-session-id=`` is refused with a 403 that says why, signed or not (unsigned,
    Bokeh raised "Session ID must not be empty" inside its handler: a 500 and a traceback in
    the log), and the page still loads without an id."""
    # the levels set: importing distributed (an earlier test's Dask) sets tornado's to ERROR+
    with caplog.at_level(logging.WARNING), caplog.at_level(logging.WARNING, logger="tornado"), \
            caplog.at_level(logging.WARNING, logger="tornado.application"), \
            serve_explorer(sign_sessions=sign) as (base, host):
        assert host.sign_sessions is sign
        status, body = http_get(f"{base}/?bokeh-session-id=")
        assert status == 403 and "empty bokeh-session-id" in body
        assert http_get(f"{base}/")[0] == 200
    tracebacks = [r.getMessage() for r in caplog.records if r.exc_info]
    assert tracebacks == []


def test_step_waits_for_the_slot_that_another_tab_holds(browser):
    with serve_explorer(max_running=1) as (base, _):
        tabs = []
        for _ in range(2):
            ctx = browser.new_context(viewport={"width": 1400, "height": 900})
            tabs.append((ctx, ctx.new_page()))
        a, b = tabs[0][1], tabs[1][1]
        # A runs in the only slot, and far past the default 120 τc: reaching its end would
        # pause it and free the slot under B's waiting Step (it did on a loaded machine); at
        # 2 τc/s, which holds the slot as well as full speed does without taking a core from
        # the other tests; with no streamlines, which this test does not look at
        a.goto(f"{base}/?t_end=100000&streamlines=none&speed=2")
        wait_state(a, "s.series > 3", timeout=60_000)
        b.goto(f"{base}/?streamlines=none")
        b.get_by_text("number 1 in line").first.wait_for(timeout=30_000)  # B's autorun waits
        click(b, "Pause")
        b.get_by_text("paused", exact=True).first.wait_for(timeout=30_000)
        click(b, "Step")
        b.get_by_text("Step waits, number 1 in line").first.wait_for(timeout=30_000)
        time.sleep(1.0)
        assert b.evaluate(STATE_JS)["series"] == 0  # no step was taken outside the cap
        click(a, "Pause")
        wait_state(b, "s.series >= 1", timeout=30_000)  # the step ran once the slot was free
        assert SLOTS.running == 0
        for ctx, _ in tabs:
            ctx.close()


def test_a_lost_connection_covers_the_page_and_frees_the_slot(page):
    docs = []

    def factory():
        docs.append(pn.state.curdoc)
        return create_app()

    with serve_explorer(factory, max_running=1) as (base, _):
        page.goto(f"{base}/?streamlines=none&speed=2")  # neither is checked; both cost CPU
        wait_state(page, "s.series > 3", timeout=60_000)
        assert SLOTS.running == 1
        doc = docs[-1]
        session = doc.session_context._session

        def close_sockets():  # what a server restart or an oversized message does
            for connection in list(session._subscribed_connections):
                connection._socket.close()

        doc.add_next_tick_callback(close_sockets)
        page.get_by_text(LOST_TEXT).first.wait_for(timeout=15_000)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and SLOTS.running:
            time.sleep(0.1)
        assert SLOTS.running == 0  # released at once, not when Bokeh expires the session
        worker = next(w for w in live_workers() if w.disconnected)
        assert not worker.running and worker.sim.state.t > 0  # paused, its run kept


def test_an_oversized_upload_is_refused_in_the_page_and_the_tab_stays_connected(page, tmp_path):
    with serve_explorer() as (base, _):
        page.goto(f"{base}/?streamlines=none&speed=2")  # neither is checked; both cost CPU
        wait_state(page, "s.series > 3", timeout=60_000)
        big = tmp_path / "big.json"
        big.write_text(json.dumps({"W": 8.0, "padding": "x" * (MAX_UPLOAD_BYTES + 10)}))
        page.locator("input[type=file]").set_input_files(str(big))
        page.get_by_text("a scene file may have at most 2 MB").first.wait_for(timeout=15_000)
        # the connection is alive: a good file is applied afterwards
        good = tmp_path / "good.json"
        good.write_text(Scene(W=9.0, dx0=6.0).to_json())
        page.locator("input[type=file]").set_input_files(str(good))
        page.get_by_text("W = 9 R").first.wait_for(timeout=15_000)
        assert page.get_by_text(LOST_TEXT).count() == 0
        assert page.errors == []


def test_bad_values_get_the_pages_message_as_plain_text(page, tmp_path):
    with serve_explorer() as (base, _):
        page.goto(f"{base}/?streamlines=none&speed=2")  # neither is checked; both cost CPU
        wait_state(page, "s.series > 3", timeout=60_000)
        box = page.locator("text=Channel width W").locator("xpath=..").locator("input").first
        box.fill("1e308")
        box.press("Enter")
        page.get_by_text("Not applied — W=1e+308 must lie in (0, 10000]").first.wait_for(
            timeout=15_000)
        link = tmp_path / "link.json"
        link.write_text('{"[x](http://evil.example/)": 1}')
        page.locator("input[type=file]").set_input_files(str(link))
        page.get_by_text("unknown scene key '[x](http://evil.example/)'").first.wait_for(
            timeout=15_000)
        assert page.locator("a[href*='evil.example']").count() == 0
        deep = tmp_path / "deep.json"
        deep.write_text("[" * 100_000 + "]" * 100_000)
        page.locator("input[type=file]").set_input_files(str(deep))
        page.get_by_text("nested too deeply").first.wait_for(timeout=15_000)
        assert page.errors == []


def test_under_a_path_prefix_behind_a_reverse_proxy(page):
    """``pairflow serve --prefix /lab/pairflow`` behind a proxy that forwards that path (and its
    websocket) unchanged: the page loads from the proxy's port, runs, and nothing is served at
    the root; a prefix that is not a URL path is refused by name."""
    from conftest import find_free_port
    from reverse_proxy import reverse_proxy

    from pairflow.app.explorer.hosting import Hosting, HostingError

    with pytest.raises(HostingError, match="--prefix 'lab pairflow' must be a URL path"):
        Hosting(prefix="lab pairflow")
    assert Hosting(prefix="/lab/pairflow/").serve_kwargs()["prefix"] == "/lab/pairflow"
    proxy = find_free_port()
    origins = (f"127.0.0.1:{proxy}",)
    with serve_explorer(prefix="/lab/pairflow", origins=origins) as (base, host):
        root = base.removesuffix("/lab/pairflow")
        upstream = root.removeprefix("http://")
        assert status_code(f"{root}/") == 404 and status_code(f"{base}/liveness") == 200
        with reverse_proxy(proxy, upstream, (r"/lab/pairflow/ws",)):
            page.goto(f"http://127.0.0.1:{proxy}/lab/pairflow/")
            wait_state(page, "s.series > 3", timeout=60_000)
            assert page.errors == []



def test_the_page_is_built_off_the_event_loop_while_liveness_answers(page, monkeypatch):
    """Issue 15, item 4: the GET of a new tab builds no page (its document holds only the note
    "Building the explorer…"); the page's objects are built in a thread once the tab has loaded,
    and ``/liveness`` answers while that build is still going on (here the build waits until it
    has). Before, the whole page was built inside the GET, on the server's event loop."""
    import threading

    from pairflow.app.explorer import page as page_module

    answered = threading.Event()
    builders: list[str] = []
    original = page_module.ExplorerPage.__init__

    def waiting_init(self, *args, **kwargs):
        if kwargs.get("doc") is not None:  # a served tab's page (not one built without a server)
            builders.append(threading.current_thread().name)
            answered.wait(30)
        original(self, *args, **kwargs)

    monkeypatch.setattr(page_module.ExplorerPage, "__init__", waiting_init)
    with serve_explorer() as (base, _):
        with urllib.request.urlopen(f"{base}/", timeout=30) as r:  # no browser: never loads
            assert r.status == 200
        assert builders == []  # the GET built no page
        page.goto(f"{base}/")
        deadline = time.monotonic() + 30
        while not builders:
            assert time.monotonic() < deadline, "the page's build never started"
            time.sleep(0.05)
        assert status_code(f"{base}/liveness") == 200  # while the build waits for it
        answered.set()
        wait_state(page, "s.series > 1", timeout=60_000)
        assert page.get_by_text("Load a scene").count() == 1
    assert builders == ["pairflow-page-build"]
    assert page.errors == []
