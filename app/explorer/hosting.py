"""How ``pairflow serve`` hosts the explorer for many users: the server's options in one place.

:class:`Hosting` holds what a lab sets on the command line and turns it into ``pn.serve``'s
keywords (:meth:`Hosting.serve_kwargs`); the tests serve the explorer through the same method, so
what they check is what a lab runs.

- **Signed sessions.** A session id is a bearer secret: anyone who knows a tab's id could attach
  to it with ``bokeh.client`` and drive its run. With signing, Bokeh only accepts ids it signed
  itself (others get 403). It is on by default, with a key from ``$BOKEH_SECRET_KEY`` or, if that
  is unset, generated at start (sessions then do not outlive a restart, which they never do:
  a session lives in the server's memory). ``--no-sign-sessions`` is refused beyond loopback.
- **Empty session ids.** ``/?bokeh-session-id=`` is refused with a 403 before Bokeh sees it
  (:class:`_EmptySessionIdCheck`): unsigned, Bokeh raised on it inside its handler, a 500 with a
  traceback in the log; signed, it was a 403 saying only "Invalid token".
- **Message size.** A scene JSON is a few kB; contours make it at most about a MB. The websocket's
  message limit (:data:`MAX_MESSAGE_BYTES`) is above the page's upload limit
  (:data:`MAX_UPLOAD_BYTES`), which the page checks in the browser first, so that a large file
  gets a message instead of a closed connection.
- **Per-tab limits.** :attr:`Hosting.max_nodes` bounds the boundary nodes (N × particles) one tab
  may simulate; ``pairflow run`` and ``pairflow sweep`` keep the full range.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import os
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bokeh.server.auth_provider import AuthProvider
from tornado.web import HTTPError, RequestHandler

from .limits import MAX_TAB_NODES

__all__ = ["Hosting", "LOOPBACK", "MAX_MESSAGE_BYTES", "MAX_UPLOAD_BYTES", "HostingError",
           "SESSION_LIFETIME_MS", "quiet_closed_connections", "release_memory", "page_opened"]

LOOPBACK = frozenset({"localhost", "127.0.0.1", "::1"})
MAX_UPLOAD_BYTES = 2_000_000
"""A scene file larger than this is refused in the browser (a scene is a few kB, with contours
of 32 particles at N = 256 about 0.5 MB)."""
MAX_MESSAGE_BYTES = 4 * MAX_UPLOAD_BYTES
"""The websocket's message limit: an upload travels base64-encoded (4/3 of its size) inside a
JSON patch, so twice the upload limit with margin (Bokeh's default is 20 MB)."""
SESSION_LIFETIME_MS = 60_000
"""How long a session lives without a connection (Bokeh's default: 15 s, checked every 17 s).
A page's session is built when its HTML is served and waits for the page's websocket; one whose
websocket connects later than this is built a second time at the connection. Under load
(benchmarks/load.py, 30 tabs on 2 cores) websockets connected 20-120 s after their page, and
these rebuilds were half of the event loop's work (py-spy: ``create_session_if_needed`` under
``WSHandler._async_open``). A closed tab does not wait for it: its worker pauses and frees its
slot as the websocket closes (:mod:`.connection`); only the session's memory stays this long."""


_PREFIX = re.compile(r"(/[A-Za-z0-9._~-]+)+")


class HostingError(ValueError):
    """Options that cannot be served safely; the message says which and how to fix it."""


@dataclass(frozen=True)
class Hosting:
    """The server's options (``pairflow serve``); ``session_lifetime_ms`` None: Bokeh's
    default."""

    port: int = 5006
    address: str = "localhost"
    origins: tuple[str, ...] | None = None
    max_running: int | None = None
    sign_sessions: bool = True
    max_nodes: int = MAX_TAB_NODES
    session_lifetime_ms: int | None = SESSION_LIFETIME_MS
    prefix: str = ""
    """URL path the explorer is served under (``/lab/pairflow``): behind a reverse proxy that
    forwards that path unchanged (docs/explorer.md, "Behind a reverse proxy")."""
    use_xheaders: bool = False
    """Trust the proxy's ``X-Forwarded-*`` headers (the client's address and scheme)."""

    def __post_init__(self):
        prefix = self.prefix.rstrip("/")
        if prefix and (not _PREFIX.fullmatch(prefix)
                       or any(part in (".", "..") for part in prefix.split("/"))):
            raise HostingError(f"--prefix {self.prefix!r} must be a URL path such as "
                               "/lab/pairflow: '/'-separated parts of letters, digits and "
                               ". _ ~ - (not . or ..)")
        object.__setattr__(self, "prefix", prefix)
        if not self.sign_sessions and self.address not in LOOPBACK:
            raise HostingError(
                f"--no-sign-sessions with --address {self.address}: anyone who learns a tab's "
                "session id could take it over; sessions can be left unsigned only on loopback "
                "(localhost, 127.0.0.1, ::1)")
        if self.max_nodes < 64:
            raise HostingError(f"--max-nodes {self.max_nodes} is below 64, the smallest scene "
                               "(two particles at N = 32)")

    @property
    def websocket_origins(self) -> list[str]:
        """The origins given, or the two local names of the port."""
        if self.origins:
            return list(self.origins)
        return [f"localhost:{self.port}", f"127.0.0.1:{self.port}"]

    def secret_key(self) -> bytes | None:
        """``$BOKEH_SECRET_KEY``, else a key generated now (None when not signing)."""
        if not self.sign_sessions:
            return None
        from bokeh.util.token import generate_secret_key

        key = os.environ.get("BOKEH_SECRET_KEY") or generate_secret_key()
        return key.encode("utf-8")

    def serve_kwargs(self) -> dict[str, Any]:
        """The keywords of ``pn.serve`` for these options (a new key each call when generated)."""
        kw: dict[str, Any] = dict(
            port=self.port, address=self.address, websocket_origin=self.websocket_origins,
            title="pairflow", liveness=True,
            websocket_max_message_size=MAX_MESSAGE_BYTES,
        )
        if self.session_lifetime_ms is not None:
            kw.update(check_unused_sessions_milliseconds=max(self.session_lifetime_ms // 4, 100),
                      unused_session_lifetime_milliseconds=self.session_lifetime_ms)
        kw["auth_provider"] = _EmptySessionIdCheck()
        if self.sign_sessions:
            kw.update(sign_sessions=True, secret_key=self.secret_key(),
                      generate_session_ids=True)
        if self.prefix:
            # Bokeh routes /favicon.ico outside the prefix, where the page does not look for it
            kw.update(prefix=self.prefix, extra_patterns=[(r"/favicon.ico", _Favicon)])
        if self.use_xheaders:
            kw["use_xheaders"] = True
        return kw


EMPTY_SESSION_ID = ("empty bokeh-session-id: open the page without one (a new session is made) "
                    "or with the id of a session this server made")
"""The 403's reason for ``?bokeh-session-id=``."""


class _EmptySessionIdCheck(AuthProvider):
    """No login (every request is Bokeh's ``"default_user"``, as without a provider); its one job
    is to refuse an empty ``bokeh-session-id``. Bokeh and Panel ask the provider for the user
    before they read the id, so this is the one hook that runs before Bokeh's
    ``create_session_if_needed`` raises on it (``ProtocolError``: a 500 and a traceback when
    sessions are unsigned). An ``HTTPError`` is answered and logged on one line, as Bokeh's own
    403 for an id it did not sign is."""

    @property
    def get_user(self):
        return _user

    @property
    def login_url(self) -> str:
        # never used: get_user always gives a user or refuses; Bokeh requires one with get_user
        return "/"


def _user(handler: RequestHandler) -> str:
    if handler.get_argument("bokeh-session-id", None) == "":
        raise HTTPError(403, reason=EMPTY_SESSION_ID)
    return "default_user"


class _Favicon(RequestHandler):
    """Panel's favicon, at ``<prefix>/favicon.ico``."""

    def get(self) -> None:
        from panel.io.resources import DIST_DIR

        self.set_header("Content-Type", "image/x-icon")
        self.write((Path(DIST_DIR) / "images" / "favicon.ico").read_bytes())


class _ClosedConnectionFilter(logging.Filter):
    """Drops Bokeh's "Failed sending message as connection was closed": a message that was
    already on its way when a tab closed. The worker logs one line for the lost session instead
    (:mod:`.connection`); a dropped tab wrote 3168 of these before."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Failed sending message as connection was closed")


class _DetachedConnectionFilter(logging.Filter):
    """Drops the errors of a connection whose session Bokeh already detached (its ``assert
    self._session is not None``): "error handling message" for a message of a tab that closed
    while the message waited for its document's lock, and Tornado's "Uncaught exception GET
    /ws" when such a websocket then closes. Seen when tabs close under load; any other error is
    logged as before."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info
        if not exc or exc[0] is not AssertionError or exc[2] is None:
            return True
        tb = exc[2]
        while tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code
        detached = code.co_name == "session" and code.co_filename.replace("\\", "/").endswith(
            "bokeh/server/connection.py")
        return not detached


def _closed_socket(context: dict) -> bool:
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    return isinstance(context.get("exception"), (WebSocketClosedError, StreamClosedError))


def quiet_closed_connections(asyncio_loop) -> None:
    """On the server's loop: no log line per message lost to a closed websocket (sent to it, or
    received from it after it closed). Tornado's unawaited write of a closed socket ends as
    "Task exception was never retrieved" with two tracebacks; every other exception goes to the
    loop's default handler as before."""
    # Bokeh's websocket handler, and Panel's (from 1.9.5 it awaits its own writes and logs each
    # that fails: 25 442 lines in a 5-minute, 30-tab load run with Panel 1.9.6)
    for name in ("bokeh.server.views.ws", "panel.io.document"):
        logging.getLogger(name).addFilter(_ClosedConnectionFilter())
    for name in ("bokeh.server.protocol_handler", "tornado.application"):  # message, close
        logging.getLogger(name).addFilter(_DetachedConnectionFilter())

    def handler(loop, context):
        if not _closed_socket(context):
            loop.default_exception_handler(context)

    asyncio_loop.set_exception_handler(handler)


TRIM_INTERVAL = 5.0
"""Seconds between two heap trims (:func:`release_memory`): a burst of closing tabs trims once."""
_trim_lock = threading.Lock()
_trim_due: threading.Timer | None = None  # the trim that will run, if one is scheduled
_open_pages = 0  # explorer pages built and not yet stopped (page_opened, release_memory)


def page_opened() -> None:
    """Count a new explorer page (:func:`release_memory` counts it out when it stops)."""
    global _open_pages
    with _trim_lock:
        _open_pages += 1


def _trim_now() -> None:
    """The trim: glibc's ``malloc_trim``, and before it a full garbage collection if no page is
    open. A full collection holds the GIL, and with 30 tabs open it took 0.25–1.33 s, during
    which the event loop (``/liveness``, every tab's frames) and the workers stood still
    (benchmarks/load.py with the collector's callbacks timed, 2026-12-25: 11 of the 28 full
    collections over 0.2 s were the trims', a trim up to 1.8 s). With tabs open
    the collector's own runs take the closed sessions' cycles; once none is open the explicit
    collection costs nobody, and the RSS after close needs it."""
    global _trim_due
    with _trim_lock:
        _trim_due = None
        idle = _open_pages == 0
    if idle:
        gc.collect()
    name = ctypes.util.find_library("c")
    if name is None:
        return
    try:
        trim = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # not glibc
        return
    trim(0)


def release_memory() -> None:
    """Give the memory of ended sessions back to the system, :data:`TRIM_INTERVAL` s from now
    (once for a burst), in a thread of its own. glibc keeps freed memory in the arena of the
    thread that used it (each session's worker had one). Measured (benchmarks/load.py, 6
    sessions, 90 s after the last tab): 383 MB without the trim, 326 MB with it (baseline
    239). Called when a page stops: it is counted out of :func:`page_opened`'s pages."""
    global _trim_due, _open_pages
    with _trim_lock:
        _open_pages = max(0, _open_pages - 1)
        if _trim_due is not None:
            return
        _trim_due = threading.Timer(TRIM_INTERVAL, _trim_now)
        _trim_due.daemon = True
        _trim_due.start()
