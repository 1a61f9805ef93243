"""Whether a session's browser tab is still connected, on both ends of the websocket.

- Server side, :func:`session_connected` tells the session's worker that its tab has gone (closed,
  reloaded, or the network dropped), so that it pauses and gives back its run slot at once.
  Bokeh destroys a session only when it has had no connection for its unused-session lifetime
  (Bokeh's default 15 s, checked every 17 s; 60 s here, :mod:`.hosting`): until then a closed
  tab held its slot and every frame sent to it failed with a logged "Failed sending message".
- Browser side, :func:`watch_connection` shows a banner that covers the page when the websocket
  closes (a server restart, an upload beyond the websocket's message limit, a network cut): the
  page otherwise kept showing "running" and silently dropped every click.
"""
from __future__ import annotations

from bokeh.models import CustomJS

__all__ = ["session_connected", "watch_connection", "in_document", "LOST_TEXT"]

LOST_TEXT = "Connection to the pairflow server lost — reload the page to start again."

_BANNER_JS = """
if (document.getElementById('pairflow-connection-lost') === null) {
  const cover = document.createElement('div');
  cover.id = 'pairflow-connection-lost';
  cover.setAttribute('role', 'alert');
  cover.style.cssText = 'position:fixed;inset:0;z-index:100000;background:rgba(255,255,255,0.75);'
    + 'display:flex;align-items:flex-start;justify-content:center;';
  const box = document.createElement('div');
  box.style.cssText = 'margin-top:80px;padding:16px 24px;background:#b03a2e;color:white;'
    + 'font:16px sans-serif;border-radius:6px;box-shadow:0 2px 12px rgba(0,0,0,0.3);';
  box.textContent = text + ' ';
  const reload = document.createElement('button');
  reload.textContent = 'Reload';
  reload.style.cssText = 'margin-left:12px;font:inherit;';
  reload.onclick = () => window.location.reload();
  box.appendChild(reload);
  cover.appendChild(box);
  document.body.appendChild(cover);
}
"""


def session_connected(doc) -> bool:
    """True while ``doc``'s session has an open websocket (True outside a Bokeh server).

    Reads Bokeh's ``ServerSession`` book-keeping (``_session``, ``_subscribed_connections``):
    Bokeh has no public hook for a closing connection, and a socket that is closing still counts
    as subscribed until its ``on_close`` has run."""
    context = getattr(doc, "session_context", None)
    session = getattr(context, "_session", None)
    if session is None:
        return True
    if getattr(session, "destroyed", False):
        return False
    for connection in list(getattr(session, "_subscribed_connections", ())):
        socket = getattr(connection, "_socket", None)
        protocol = getattr(socket, "ws_connection", None)
        if protocol is not None and not protocol.is_closing():
            return True
    return False


def watch_connection(doc) -> None:
    """Show :data:`LOST_TEXT` over the page when its websocket closes (Bokeh's
    ``connection_lost`` document event, raised in the browser)."""
    doc.js_on_event("connection_lost", CustomJS(args={"text": LOST_TEXT}, code=_BANNER_JS))


def in_document(doc, fn) -> None:
    """Run ``fn`` in ``doc``'s session context with the document held (``None``: just run it),
    or not at all once its tab has gone (a patch would only fail to send). Held, its changes go
    to the tab in one message and are safe without the document lock: Panel runs a button's
    ``on_click`` without that lock (``async_execute``), and a handler that set a Bokeh property
    there raised "_pending_writes should be non-None" unless a frame's hold happened to be open
    (the tour's browser test, 1 run in 3 on a loaded machine). Workers' frames come through it
    too (the page's and the phase view's ``_schedule``)."""
    if doc is None:
        fn()
        return
    if not session_connected(doc):
        return
    import panel as pn
    from panel.io.state import set_curdoc
    with set_curdoc(doc), pn.io.hold(doc):
        fn()
