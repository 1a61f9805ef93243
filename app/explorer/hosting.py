"""How ``pairflow serve`` hosts the explorer for many users: the server's options in one place.

:class:`Hosting` holds what a lab sets on the command line and turns it into ``pn.serve``'s
keywords (:meth:`Hosting.serve_kwargs`); the tests serve the explorer through the same method, so
what they check is what a lab runs.

- **Signed sessions.** A session id is a bearer secret: anyone who knows a tab's id could attach
  to it with ``bokeh.client`` and drive its run. With signing, Bokeh only accepts ids it signed
  itself (others get 403). It is on by default, with a key from ``$BOKEH_SECRET_KEY`` or, if that
  is unset, generated at start (sessions then do not outlive a restart, which they never do:
  a session lives in the server's memory). ``--no-sign-sessions`` is refused beyond loopback.
- **Message size.** A scene JSON is a few kB; contours make it at most about a MB. The websocket's
  message limit (:data:`MAX_MESSAGE_BYTES`) is above the page's upload limit
  (:data:`MAX_UPLOAD_BYTES`), which the page checks in the browser first, so that a large file
  gets a message instead of a closed connection.
- **Per-tab limits.** :attr:`Hosting.max_nodes` bounds the boundary nodes (N × particles) one tab
  may simulate; ``pairflow run`` and ``pairflow sweep`` keep the full range.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

__all__ = ["Hosting", "LOOPBACK", "MAX_MESSAGE_BYTES", "MAX_UPLOAD_BYTES", "MAX_NODES",
           "HostingError", "step_memory_bytes"]

LOOPBACK = frozenset({"localhost", "127.0.0.1", "::1"})
MAX_UPLOAD_BYTES = 2_000_000
"""A scene file larger than this is refused in the browser (a scene is a few kB, with contours
of 32 particles at N = 256 about 0.5 MB)."""
MAX_MESSAGE_BYTES = 4 * MAX_UPLOAD_BYTES
"""The websocket's message limit: an upload travels base64-encoded (4/3 of its size) inside a
JSON patch, so twice the upload limit with margin (Bokeh's default is 20 MB)."""
MAX_NODES = 1024
"""Boundary nodes (N × particles) a tab may simulate. One step's memory grows as the square of
the nodes (dense blocks of the implicit solve): measured 200 MB for 2 × 512 and 1.9 GB for
2 × 2048 (issue 15). 1024 covers every accuracy preset with up to 32 particles at N = 32, or a
pair at N = 512."""
STEP_BYTES_PER_NODE2 = 190.0
"""Bytes of one step's working memory per (node count)²: the 2 × 512 measurement above, the
largest per node² of the three measured (2 × 1024: 135, 2 × 2048: 113)."""
class HostingError(ValueError):
    """Options that cannot be served safely; the message says which and how to fix it."""


@dataclass(frozen=True)
class Hosting:
    """The server's options (``pairflow serve``). ``sign_sessions`` None: on."""

    port: int = 5006
    address: str = "localhost"
    origins: tuple[str, ...] | None = None
    max_running: int | None = None
    sign_sessions: bool | None = None
    max_nodes: int = MAX_NODES
    session_lifetime_ms: int | None = None
    """How long a session without a connection lives (None: Bokeh's 15 s, checked every 17 s).
    The worker already pauses and frees its slot the moment its tab's websocket closes
    (:mod:`.connection`); this only bounds how long the session's memory stays. Shorter is
    risky on a loaded host: a page whose websocket connects later than this gets its session
    rebuilt outside the page render, with stylesheet links to the CDN."""

    def __post_init__(self):
        if self.sign_sessions is False and self.address not in LOOPBACK:
            raise HostingError(
                f"--no-sign-sessions with --address {self.address}: anyone who learns a tab's "
                "session id could take it over; sessions can be left unsigned only on loopback "
                "(localhost, 127.0.0.1, ::1)")
        if self.max_nodes < 64:
            raise HostingError(f"--max-nodes {self.max_nodes} is below 64, the smallest scene "
                               "(two particles at N = 32)")

    @property
    def signed(self) -> bool:
        return self.sign_sessions is not False

    @property
    def websocket_origins(self) -> list[str]:
        """The origins given, or the two local names of the port."""
        if self.origins:
            return list(self.origins)
        return [f"localhost:{self.port}", f"127.0.0.1:{self.port}"]

    def secret_key(self) -> bytes | None:
        """``$BOKEH_SECRET_KEY``, else a key generated now (None when not signing)."""
        if not self.signed:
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
            kw.update(check_unused_sessions_milliseconds=max(self.session_lifetime_ms // 25, 100),
                      unused_session_lifetime_milliseconds=self.session_lifetime_ms)
        if self.signed:
            kw.update(sign_sessions=True, secret_key=self.secret_key(),
                      generate_session_ids=True)
        return kw


def step_memory_bytes(nodes: int) -> float:
    """About how much memory one step of ``nodes`` boundary nodes needs
    (:data:`STEP_BYTES_PER_NODE2`)."""
    return STEP_BYTES_PER_NODE2 * float(nodes) ** 2
