"""One page part in flight for the whole server (app/explorer/building.py)."""
from __future__ import annotations

from types import SimpleNamespace

from pairflow.app.explorer.building import BuildQueue


class FakeDoc:
    """A document whose next-tick callbacks wait in a list (the event loop's ready queue)."""

    def __init__(self, name: str, ready: list):
        self.name, self._ready = name, ready
        self.session_context = SimpleNamespace(_session=None)  # connected, as outside a server

    def add_next_tick_callback(self, fn):
        self._ready.append(fn)

    def close(self):
        self.session_context = SimpleNamespace(_session=SimpleNamespace(destroyed=True))


def test_tabs_take_turns_with_one_part_ready_at_a_time():
    """Three tabs of three parts: the loop never holds more than one part's callback, the tabs'
    parts interleave (a tab re-queues its next part behind the others), a failing part does not
    stop the queue, a closed tab's parts are dropped, and a part in flight for a destroyed
    session (Bokeh drops its callback) does not hold the queue up. The twin: tabs scheduling
    their own next parts, as before, keep one callback per tab ready."""
    ready: list = []
    builds = BuildQueue()
    done: list[str] = []
    docs = {n: FakeDoc(n, ready) for n in "abc"}

    def part(doc, i):
        def fn():
            done.append(f"{doc.name}{i}")
            if doc.name == "b" and i == 0:
                raise RuntimeError("a broken part")
            if i < 2:
                builds.add(doc, part(doc, i + 1))
        return fn

    for d in docs.values():
        builds.add(d, part(d, 0))
    most = 0
    while ready:
        most = max(most, len(ready))
        ready.pop(0)()
        if done == ["a0", "b0", "c0"]:
            docs["c"].close()  # c's tab goes away with c1 queued
    assert most == 1
    assert done == ["a0", "b0", "c0", "a1", "a2"]  # b stopped at its broken part, c closed
    assert builds.waiting == 0

    d = FakeDoc("d", ready)
    builds.add(d, part(d, 0))
    builds.add(FakeDoc("e", ready), lambda: done.append("e0"))
    ready.clear()  # d's session destroyed: Bokeh drops its pending callback
    builds.discard(d)
    assert len(ready) == 1
    ready.pop(0)()
    assert done[-1] == "e0" and builds.waiting == 0

    own: list = []  # the twin
    for n in "xyz":
        FakeDoc(n, own).add_next_tick_callback(lambda: None)
    assert len(own) == 3
