"""The notebook example (docs/explorer.ipynb) runs: executed by nbclient in a fresh kernel of
this environment, its page plays a run on the kernel's event loop and reports it."""
from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest

from pairflow.solver.scene import SceneError

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "explorer.ipynb"


def test_the_notebook_example_plays_a_run():
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3").execute()
    last = [o for o in nb.cells[-1].outputs if o.get("name") == "stdout"]
    assert last, f"the last cell printed nothing: {nb.cells[-1].outputs}"
    report = json.loads(last[-1]["text"].strip().splitlines()[-1])
    assert report["kind"] == "drop" and report["W"] == 13.0
    assert report["t"] > 0.01 and report["points"] > 3  # it ran while the kernel awaited
    # the await came back while the run went on: before KernelRounds, the rounds (140 ms each,
    # over their 100 ms period) held the loop until the run reached t_end, 330 s later
    assert report["t"] < report["t_end"]
    assert abs(report["delta_x"] - 7.75) < 0.5
    shown = [o for o in nb.cells[3].outputs if o.output_type in ("display_data",
                                                                  "execute_result")]
    assert shown and any("application/vnd.holoviews_load.v0+json" in o.data
                         or "text/html" in o.data for o in shown)


def test_explore_takes_a_scene_in_every_form_and_refuses_a_bad_one():
    import pairflow
    from pairflow.solver.scene import Scene

    base = Scene(kind="drop", W=13.0, Ca=0.3, dx0=7.75)
    for form in (base, base.to_dict(), base.to_json()):
        page = pairflow.explore(form, n_particles=2)
        assert page.worker.scene.to_dict() == base.to_dict()
        page.stop()
    page = pairflow.explore()  # the explorer's default scene
    assert page.worker.scene.W == 15.25
    page.stop()
    with pytest.raises(SceneError, match="W=0.5"):
        pairflow.explore(W=0.5)
    with pytest.raises(SceneError, match="expected a Scene"):
        pairflow.explore(42)


SLOW_ROUNDS = 5


def _rounds_and_ticks(start_rounds) -> list[str]:
    """The order in which rounds of work and a task that wakes every 10 ms ran on one event loop.
    The first ``SLOW_ROUNDS`` rounds overrun their 100 ms period (150 ms each), the later ones
    take no time (so that a driver that starves the loop during the slow ones still ends)."""
    events: list[str] = []

    def work() -> None:
        events.append("round")
        if events.count("round") <= SLOW_ROUNDS:
            time.sleep(0.15)

    async def main() -> None:
        async def ticker() -> None:
            while True:
                events.append("tick")
                await asyncio.sleep(0.01)

        tick = asyncio.get_running_loop().create_task(ticker())
        rounds = start_rounds(work)
        while events.count("round") <= SLOW_ROUNDS:
            await asyncio.sleep(0.05)
        rounds.stop()
        tick.cancel()

    asyncio.run(main())
    return events


def _slow_rounds_without_a_tick_after(events: list[str]) -> int:
    """How many of the slow rounds were followed by the next round with no tick between."""
    rounds = [i for i, e in enumerate(events) if e == "round"][:SLOW_ROUNDS + 1]
    return sum("tick" not in events[a:b] for a, b in zip(rounds, rounds[1:], strict=False))


def test_kernel_rounds_leave_the_loop_free_after_a_round_that_overruns():
    from pairflow.app.explorer.notebook import KernelRounds

    events = _rounds_and_ticks(lambda work: KernelRounds(work, period_ms=100, idle_ms=50))
    assert events.count("round") > SLOW_ROUNDS
    assert _slow_rounds_without_a_tick_after(events) == 0


def test_panels_periodic_callback_starves_the_loop_when_a_round_overruns_must_fail_twin():
    """Why the notebook has KernelRounds: Panel's periodic callback starts the next round at once
    when one overran its period, so nothing else ran between rounds."""
    import panel as pn

    events = _rounds_and_ticks(lambda work: pn.state.add_periodic_callback(work, period=100))
    assert events.count("round") > SLOW_ROUNDS
    assert _slow_rounds_without_a_tick_after(events) == SLOW_ROUNDS


def test_kernel_rounds_refuse_a_period_or_idle_time_that_never_waits():
    from pairflow.app.explorer.notebook import KernelRounds

    with pytest.raises(ValueError, match="idle_ms=0"):
        KernelRounds(lambda: None, period_ms=100, idle_ms=0)
    with pytest.raises(ValueError, match="period_ms=-5"):
        KernelRounds(lambda: None, period_ms=-5)
