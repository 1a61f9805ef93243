"""Frames paced by the tab (app/explorer/pacing.py): a worker sends a frame only while fewer than
IN_FLIGHT of its frames wait to be applied, and the points of the frames it held back arrive
in the next one. The echo itself, from a real browser, is checked in test_explorer.py."""
from __future__ import annotations

import numpy as np
import pytest
from explorer_pages import SMALL

from pairflow.app.explorer.pacing import ACK_TIMEOUT, IN_FLIGHT, FramePacer, Pacing
from pairflow.app.explorer.slots import RunSlots
from pairflow.app.explorer.worker import Worker
from pairflow.solver.scene import Scene


def tab_applies(pacer: FramePacer) -> None:
    """What the page's CustomJS does once the tab has applied the carrier's last change."""
    pacer.echo.tags = [pacer.carrier.tags[0]]


def run_rounds(pacer: FramePacer | None, rounds: int, echo_after: int | None = None):
    """A synchronous worker whose document runs each scheduled delivery at once and whose tab
    applies nothing (or, from round ``echo_after`` on, everything); -> the delivered frames."""
    frames = []
    worker = Worker(Scene(**SMALL), frames.append, schedule=lambda fn: fn(),
                    slots=RunSlots(1), field_mode=None, pacer=pacer)
    worker.run()
    for i in range(rounds):
        if pacer is not None and echo_after is not None and i >= echo_after:
            tab_applies(pacer)
        worker.process(max_steps=1)
    return worker, frames


def test_a_tab_that_applies_nothing_gets_at_most_in_flight_frames_and_then_all_points():
    pacer = FramePacer()
    worker, frames = run_rounds(pacer, rounds=12)
    assert len(frames) <= IN_FLIGHT
    assert pacer.counts == (len(frames), 0)
    assert worker.state.n_steps >= 10  # the worker kept stepping meanwhile
    # the tab catches up: the next frame carries every point held back
    tab_applies(pacer)
    worker.process(max_steps=1)
    assert pacer.counts[1] == IN_FLIGHT
    t = np.concatenate([f.points["t"] for f in frames if f.points])
    assert len(frames) == IN_FLIGHT + 1
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(worker.sim.state.t)


def test_must_fail_twin_without_a_pacer_every_round_sends_a_frame():
    _, frames = run_rounds(None, rounds=12)
    assert len(frames) > IN_FLIGHT  # the bound above is the pacer's doing


def test_a_tab_that_applies_every_frame_gets_one_a_round():
    pacer = FramePacer()
    _, frames = run_rounds(pacer, rounds=12, echo_after=0)
    assert len(frames) >= 12 and pacer.counts[1] >= 11


def test_an_echo_that_never_comes_delays_the_next_frame_by_the_timeout_only():
    now = [0.0]
    pacer = FramePacer()
    pacing = Pacing(pacer, clock=lambda: now[0])
    for _ in range(IN_FLIGHT):
        assert pacing.ready()
        pacing.delivered()
    assert not pacing.ready()
    now[0] = ACK_TIMEOUT * 0.9
    assert not pacing.ready()
    now[0] = ACK_TIMEOUT * 1.1
    assert pacing.ready()
    # one frame per timeout, not IN_FLIGHT at once: the next waits a full timeout again
    pacing.published()
    pacing.delivered()
    assert not pacing.ready()
    now[0] = ACK_TIMEOUT * 2.0
    assert not pacing.ready()
    now[0] = ACK_TIMEOUT * 2.2
    assert pacing.ready()


def test_a_frame_on_its_way_to_the_document_counts_as_unapplied():
    """The worker thread may look again between the document's take of a frame and its
    drawing: the frame handed over counts from then on."""
    pacer = FramePacer()
    pacing = Pacing(pacer)
    for _ in range(IN_FLIGHT - 1):
        pacing.published()
        pacing.delivered()
    pacing.published()  # handed over, not drawn yet
    assert not pacing.ready()
    pacing.delivered()
    assert not pacing.ready()
    tab_applies(pacer)  # the tab applies everything so far
    assert pacing.ready()
    pacing.published()
    pacing.dropped()  # the session went before the document drew it
    assert pacing.ready()


@pytest.mark.parametrize("echo", [["x"], [], [10 ** 6], None])
def test_an_echo_the_server_never_sent_is_ignored(echo):
    pacer = FramePacer()
    pacer.sent()
    pacer._on_echo("tags", [0], echo)
    assert pacer.counts == (1, 0)
