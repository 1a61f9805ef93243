"""A minimal reverse proxy for the browser tests: HTTP and websockets on one port, forwarded
unchanged (path, query, cookies, the websocket's subprotocols) to a server on another, the way
a lab's nginx ``location /lab/pairflow/ { proxy_pass http://127.0.0.1:5006; ... }`` does
(docs/explorer.md, "Behind a reverse proxy"). Runs its own event loop in a thread."""
from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Iterator

from tornado.httpclient import AsyncHTTPClient, HTTPRequest
from tornado.httpserver import HTTPServer
from tornado.web import Application, RequestHandler
from tornado.websocket import WebSocketClosedError, WebSocketHandler, websocket_connect

_HOP = {"connection", "keep-alive", "transfer-encoding", "content-length", "content-encoding",
        "upgrade", "host"}


def _handlers(upstream: str):
    class Http(RequestHandler):
        async def get(self, path):
            headers = {k: v for k, v in self.request.headers.get_all() if k.lower() not in _HOP}
            headers["X-Forwarded-Host"] = self.request.host
            resp = await AsyncHTTPClient().fetch(
                HTTPRequest(f"http://{upstream}{self.request.uri}", headers=headers,
                            follow_redirects=False, decompress_response=True),
                raise_error=False)
            self.set_status(resp.code)
            for k, v in resp.headers.get_all():
                if k.lower() not in _HOP:
                    self.add_header(k, v)
            if resp.body:
                self.write(resp.body)

    class Socket(WebSocketHandler):
        up = None

        def check_origin(self, origin):
            return True  # the upstream server checks it

        def select_subprotocol(self, subprotocols):
            self._protocols = list(subprotocols)
            return subprotocols[0] if subprotocols else None

        async def open(self, *args):
            headers = {k: v for k, v in self.request.headers.get_all()
                       if k.lower() in ("origin", "cookie", "user-agent")}
            self.up = await websocket_connect(
                HTTPRequest(f"ws://{upstream}{self.request.uri}", headers=headers),
                subprotocols=self._protocols, max_message_size=64 * 2**20)
            asyncio.ensure_future(self._pump())

        async def _pump(self):
            while True:
                msg = await self.up.read_message()
                if msg is None:
                    self.close()
                    return
                try:
                    await self.write_message(msg, binary=isinstance(msg, bytes))
                except WebSocketClosedError:
                    return

        async def on_message(self, message):
            if self.up is not None:
                await self.up.write_message(message, binary=isinstance(message, bytes))

        def on_close(self):
            if self.up is not None:
                self.up.close()

    return Http, Socket


@contextlib.contextmanager
def reverse_proxy(port: int, upstream: str, ws_paths: tuple[str, ...]) -> Iterator[None]:
    """Forward ``127.0.0.1:port`` to ``upstream`` (host:port); paths in ``ws_paths`` (regexes)
    are websockets."""
    Http, Socket = _handlers(upstream)
    ready = threading.Event()
    box: dict = {}

    def serve():
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        app = Application([*[(p, Socket) for p in ws_paths], (r"(.*)", Http)],
                          websocket_max_message_size=64 * 2**20)
        server = HTTPServer(app)
        server.listen(port, address="127.0.0.1")
        box.update(loop=loop, server=server)
        ready.set()
        loop.run_forever()
        server.stop()
        loop.close()

    thread = threading.Thread(target=serve, daemon=True, name="reverse-proxy")
    thread.start()
    ready.wait(10)
    try:
        yield
    finally:
        box["loop"].call_soon_threadsafe(box["loop"].stop)
        thread.join(10)
