"""The server's line of page pieces (app/explorer/pieces.py): one piece at a time for all tabs,
the event loop free between two, and a line that survives pieces that never run."""
from __future__ import annotations

import asyncio
import time

import pytest

from pairflow.app.explorer import pieces
from pairflow.app.explorer.pieces import PieceGate

PIECE_S = 0.03  # a piece holds the loop this long (a real one: 55-290 ms)


class _LoopDoc:
    """A tab's document as the line uses it: its callbacks run on the loop's next turn."""

    def __init__(self, name):
        self.name = name
        self.add_next_tick_callback = asyncio.get_running_loop().call_soon


async def _open_tabs(submit, tabs=3, per_tab=4):
    """``tabs`` tabs each put ``per_tab`` pieces in as ExplorerPage.start does (each piece
    queues the next) while a ticker stands for everything else on the loop; returns the order
    of the pieces and how many ticks had run when each started."""
    loop = asyncio.get_running_loop()
    ticks = 0
    ran: list[tuple[str, int, int]] = []
    finished = asyncio.Event()

    async def ticker():
        nonlocal ticks
        while not finished.is_set():
            ticks += 1
            await asyncio.sleep(0.001)

    def piece(doc, i):
        ran.append((doc.name, i, ticks))
        time.sleep(PIECE_S)
        if i + 1 < per_tab:
            submit(doc, lambda: piece(doc, i + 1))
        elif len(ran) == tabs * per_tab:
            finished.set()

    tick_task = loop.create_task(ticker())
    await asyncio.sleep(0.005)
    for doc in [_LoopDoc(name) for name in "ABC"[:tabs]]:
        submit(doc, lambda doc=doc: piece(doc, 0))
    await asyncio.wait_for(finished.wait(), 30)
    await tick_task
    return ran


def test_tabs_pieces_run_one_at_a_time_in_turn_with_the_loop_free_between():
    gate = PieceGate()
    ran = asyncio.run(_open_tabs(gate.submit))
    assert len(ran) == 12
    # first come, first served: the tabs take turns
    assert [(tab, i) for tab, i, _ in ran] == [(t, i) for i in range(4) for t in "ABC"]
    # something else ran on the loop between every two pieces
    assert all(b[2] > a[2] for a, b in zip(ran, ran[1:], strict=False)), ran


def test_pieces_chained_on_the_next_tick_run_back_to_back_must_fail_twin():
    """What ExplorerPage did before the line: each tab scheduled its own next piece, so the
    pieces of tabs opening together ran in one turn of the loop with nothing between them."""
    def chained(doc, piece):
        doc.add_next_tick_callback(piece)

    ran = asyncio.run(_open_tabs(chained))
    assert len(ran) == 12
    assert not all(b[2] > a[2] for a, b in zip(ran, ran[1:], strict=False))


def test_the_rest_is_as_long_as_the_piece_only_while_another_tab_waits():
    gate = PieceGate(rest_min_s=0.02, rest_per_piece=1.0)
    a, b = object(), object()
    gate._line.append((a, None))
    assert gate.rest(a, 0.2) == 0.02  # only a's own next piece waits: a tab opening alone
    gate._line.append((b, None))
    assert gate.rest(a, 0.2) == 0.2
    assert gate.rest(a, 0.001) == 0.02


def test_a_piece_that_never_runs_or_cannot_be_scheduled_does_not_hold_the_line():
    async def scenario():
        gate = PieceGate(timeout_s=0.2)
        ran = []

        class Gone:  # a destroyed session's document drops its callbacks
            def add_next_tick_callback(self, _run):
                return None

        class Broken:
            def add_next_tick_callback(self, _run):
                raise RuntimeError("document already closed")

        gate.submit(Gone(), lambda: ran.append("x"))
        gate.submit(Broken(), lambda: ran.append("y"))
        gate.submit(_LoopDoc("z"), lambda: ran.append("z"))
        for _ in range(100):
            if ran:
                break
            await asyncio.sleep(0.02)
        return ran

    assert asyncio.run(scenario()) == ["z"]


def test_one_line_per_event_loop():
    async def scenario():
        done = asyncio.Event()
        pieces.submit(_LoopDoc("t"), done.set)
        await asyncio.wait_for(done.wait(), 5)
        return pieces._GATES[asyncio.get_running_loop()]

    first, second = asyncio.run(scenario()), asyncio.run(scenario())
    assert first is not second  # a loop's line never waits on another loop's


@pytest.mark.parametrize("kwargs", [dict(rest_min_s=-1.0), dict(rest_per_piece=float("nan")),
                                    dict(timeout_s=0.0)])
def test_bad_rests_are_refused_naming_the_value(kwargs):
    with pytest.raises(ValueError, match=repr(next(iter(kwargs.values())))):
        PieceGate(**kwargs)


# ---- the page builds' thread (app/explorer/page.py) ---------------------------------------------

class _FakeDoc:
    """A served document as far as _ServedPage uses it: callbacks for the loop are recorded."""

    def __init__(self):
        self.callbacks = []

    def add_next_tick_callback(self, fn):
        self.callbacks.append(fn)


def _wait(cond, seconds=10.0):
    deadline = time.monotonic() + seconds
    while not cond():
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_a_page_is_built_in_a_thread_that_sees_its_own_document():
    import threading

    import panel as pn

    from pairflow.app.explorer import page as page_module

    seen = []

    class Built:
        def stop(self):
            pass

    def build_for(doc):
        def build():
            seen.append((threading.current_thread().name, pn.state.curdoc is doc))
            return Built()
        return build

    docs = [_FakeDoc() for _ in range(3)]
    for doc in docs:
        page_module._ServedPage(pn.Column(), doc, build_for(doc)).start()
    _wait(lambda: all(d.callbacks for d in docs))
    assert seen == [("pairflow-page-build", True)] * 3


def test_a_bare_thread_does_not_see_the_sessions_document_must_fail_twin():
    """What the builds saw before: Panel's curdoc in a thread of their own is Bokeh's
    process-wide one (here none), not the session's."""
    import threading

    import panel as pn

    doc, seen = _FakeDoc(), []
    t = threading.Thread(target=lambda: seen.append(pn.state.curdoc is doc))
    t.start()
    t.join()
    assert seen == [False]


def test_a_build_that_raises_reports_in_its_tab(monkeypatch):
    import panel as pn

    from pairflow.app.explorer import page as page_module

    def broken():
        raise RuntimeError("no page <today>")

    monkeypatch.setattr(page_module, "in_document", lambda doc, fn: fn())
    doc, shell = _FakeDoc(), pn.Column(pn.pane.HTML(""))
    page_module._ServedPage(shell, doc, broken).start()
    _wait(lambda: doc.callbacks)
    assert len(doc.callbacks) == 1
    doc.callbacks[0]()  # what the loop runs: the message, as plain text, and no page
    assert shell[0].object == ("<b>The page could not be built: RuntimeError: "
                               "no page &lt;today&gt;</b>")
    assert len(shell) == 1
