"""Fast-forward reaches the paper's W = 6 value in the page (issue 16), marked ``stress``: the
7000 τc of the paper's Fig. 15 (c) took 157 s here (draft accuracy).

    python -m pytest -m stress -n 0 tests/stress/test_fast_forward.py
"""
from __future__ import annotations

import pytest
from explorer_browser import serve_explorer, wait_state
from test_explorer import NOW_JS

from pairflow.solver.paper import paper_reference, presets

pytestmark = [pytest.mark.stress, pytest.mark.e2e]


def test_fast_forward_reaches_the_papers_w6_value(page):
    ref = paper_reference(presets()["W=6"])
    assert ref is not None and ref.t == 7000.0
    with serve_explorer() as (base, _):
        page.goto(f"{base}/")
        wait_state(page, "s.series > 1", timeout=60_000)
        page.locator("select").first.select_option("W=6")
        page.get_by_text("ΔX_init = 10 R").first.wait_for(timeout=30_000)
        page.locator("button", has_text="Fast-forward").first.click()
        page.get_by_text("reached t_end = 7000 τc").first.wait_for(timeout=900_000)
        t, dx = page.evaluate(NOW_JS)
        assert t == pytest.approx(7000.0)
        assert dx == pytest.approx(ref.delta_x, abs=0.1)  # 10 - 1.4 = 8.6; ours 8.644
        assert page.errors == []
