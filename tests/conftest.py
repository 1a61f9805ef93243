"""Shared fixtures: free ports, apps served inside pytest, Debian's chromium via Playwright."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator

import numpy as np
import pytest

CHROMIUM = "/usr/bin/chromium"
# Flags that work on these machines (docs/explorer.md): no sandbox as root, no GPU, and nothing
# that tries to reach the network.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


def find_free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_liveness(url: str, timeout: float = 30.0, process=None) -> None:
    """Poll ``url`` until it answers 200, or fail after ``timeout`` seconds (or as soon as the
    server's ``process``, if given, has exited)."""
    deadline = time.monotonic() + timeout
    last: Exception | None = None
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            err = process.stderr.read() if process.stderr else ""
            pytest.fail(f"server exited with status {process.returncode} before {url} answered:"
                        f"\n{err}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError) as e:
            last = e
        time.sleep(0.1)
    pytest.fail(f"server did not answer {url} within {timeout} s (last error: {last})")


def assert_subprocess_serves(cmd: list[str], port: int, path: str = "/", cwd=None,
                             env=None, check: Callable | None = None) -> int | str:
    """Start the server command ``cmd`` (listening on ``port``), wait for ``/liveness``, check
    that ``path`` answers 200 with a Bokeh page (and ``check(process)`` if given), and stop the
    server whatever happened (SIGTERM, then SIGKILL after 10 s); -> its exit status, or
    ``"killed"``."""
    import subprocess

    url = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_liveness(f"{url}/liveness", timeout=60, process=proc)
        with urllib.request.urlopen(f"{url}{path}", timeout=60) as r:
            assert r.status == 200
            assert "bokeh" in r.read().decode().lower()
        if check is not None:
            check(proc)
    finally:
        proc.terminate()
        try:
            status: int | str = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            status = "killed"
    return status


def interleaved(idx):
    """The rows (or columns) ``2i, 2i + 1`` of points ``idx`` in a matrix whose rows and
    columns interleave the two components (the dense blocks' layout)."""
    return np.stack([2 * np.asarray(idx), 2 * np.asarray(idx) + 1], axis=1).ravel()


@pytest.fixture
def free_port() -> int:
    return find_free_port()


@pytest.fixture
def serve_app() -> Iterator[Callable[[Callable], str]]:
    """``serve_app(factory)`` serves ``factory`` at ``/`` on a free port in a thread; -> its URL.

    The servers are stopped after the test.
    """
    import panel as pn

    servers = []

    def serve(factory: Callable) -> str:
        port = find_free_port()
        server = pn.serve(
            {"/": factory},
            port=port,
            address="127.0.0.1",
            threaded=True,
            show=False,
            verbose=False,
            websocket_origin=[f"127.0.0.1:{port}"],
            liveness=True,
        )
        servers.append(server)
        base = f"http://127.0.0.1:{port}"
        wait_for_liveness(f"{base}/liveness")
        return f"{base}/"

    yield serve
    for server in servers:
        server.stop()
        # stop() only schedules the shutdown; a second stop() (kill_all_servers) while it runs
        # raises "Thread already stopping"
        server.join(timeout=10)
    pn.state.kill_all_servers()


BROWSER_GROUP = "browser"
"""The xdist group of every test that drives chromium: they run one after another in one
process. Two browsers, two servers and their workers at once on a 2-core CI machine starved each
other until pages missed their 15-30 s waits (5 failures in one CI run)."""


def pytest_configure(config: pytest.Config) -> None:
    """With two or more xdist workers (the README's test command), compile Numba's kernels into
    its cache first, in the two parts of ``tests/precompile.py`` side by side, so that no worker
    and no subprocess of a test compiles them again (on an empty cache: 757 s for the suite,
    against 546 s with a full one). A part that fails says so here, and the tests then compile
    on first use, as they would without it. Not for ``-n 0`` or a worker: a single test should
    not wait for the whole set."""
    if hasattr(config, "workerinput") or not (getattr(config.option, "numprocesses", 0) or 0) > 1:
        return
    here = os.path.dirname(os.path.abspath(__file__))
    t0 = time.perf_counter()
    procs = {part: subprocess.Popen([sys.executable, os.path.join(here, "precompile.py"), part],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for part in ("blocks", "sums")}
    failed = []
    for part, proc in procs.items():
        _, err = proc.communicate()
        if proc.returncode != 0:
            failed.append(f"{part} (exit {proc.returncode}): {err.strip().splitlines()[-1:]}")
    line = f"precompiled Numba's kernels in {time.perf_counter() - t0:.0f} s"
    sys.stderr.write(line + (": failed " + "; ".join(failed) if failed else "") + "\n")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """For ``--dist loadgroup`` (addopts): browser tests in :data:`BROWSER_GROUP`, every other
    test in its file's group (so that a module fixture is built in one process); the browser
    tests first, file by file, so that the longest group starts at once and a module's fixtures
    are built once."""
    def in_browser(item: pytest.Item) -> bool:
        names = getattr(item, "fixturenames", ())
        return "browser" in names or "chromium_executable" in names

    browser = {item.nodeid for item in items if in_browser(item)}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(
            BROWSER_GROUP if item.nodeid in browser else item.nodeid.split("::")[0]))
    items.sort(key=lambda item: item.nodeid not in browser)  # stable: file order kept


@pytest.fixture(scope="session")
def chromium_executable() -> str:
    """Debian's chromium; a missing one fails the test: it is part of the setup, not optional."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(
            f"{CHROMIUM} is missing: the browser tests use Debian's chromium. Install it with "
            "`apt-get update && apt-get install -y chromium` (never `playwright install`).",
            pytrace=False,
        )
    return CHROMIUM


@pytest.fixture(scope="module")
def browser(chromium_executable):
    """A headless chromium driven by Playwright, shared by one module's tests (and gone after it,
    so that Playwright's event loop never meets other modules' tests)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=chromium_executable, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A fresh page that records console errors and uncaught page errors in ``page.errors``."""
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    p = context.new_page()
    p.errors = []
    p.on("console", lambda m: p.errors.append(f"console: {m.text}") if m.type == "error" else None)
    p.on("pageerror", lambda e: p.errors.append(f"pageerror: {e}"))
    yield p
    context.close()
