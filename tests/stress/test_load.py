"""The explorer under many browser sessions at once (issue 15, item 7), marked ``stress``:

    python -m pytest -m stress -n 0 tests/stress/test_load.py

A shorter run of ``benchmarks/load.py`` (12 sessions for 2 minutes against ``pairflow serve
--max-running 2``; the benchmark's default is 30 sessions for 5 minutes), asserting what its
``load.json`` must show: no server error, no user whose page failed or timed out, and threads
back at the baseline once every tab has closed, with RSS back within 60 MB of it
(``RSS_AFTER_CLOSE_MB``).

How fast ``/liveness`` answers is a speed, which this project measures in benchmarks and never
asserts in a test: ``load.json``'s ``liveness_max_s`` and ``liveness_s`` (the README's "Under
load").

It failed on 2026-12-23 at 12 sessions: three or four users' uploads timed out, waiting 30 s for
the page's file input to be there at all. That input is a JavaScript component which browsers
starved on the server's cores render long after the figures (0.3 s after them on an idle
machine; a median 59 s in the 30-session benchmark): the users now give it the first frame's
120 s and the benchmark records the wait (``file_input_s``). With that, and the frames paced by
the tab (``app/explorer/pacing.py``), it passed (239 s, 2026-12-24). Since 2026-12-23 a user
waits for the refusal of the file just chosen (``load.REFUSALS``): before, any "Not applied"
message on the page, the last upload's included, passed the wait.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.stress, pytest.mark.e2e]

RSS_AFTER_CLOSE_MB = 60.0
"""How far above its baseline the server's RSS may stay once every tab has closed. With
Python's own allocator this run ended 89 MB over it (332 against 243 MB, 2026-12-24) and the
bound was 150; since ``pairflow serve`` runs with the C library's (``app.cli.SERVER_ALLOCATOR``)
the 30-session benchmark ends 26–31 MB over it."""


def _load_benchmark():
    spec = importlib.util.spec_from_file_location("load_benchmark", ROOT / "benchmarks" / "load.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_many_sessions_open_reload_upload_and_close(tmp_path, chromium_executable):
    out = tmp_path / "load.json"
    assert _load_benchmark().main(["--sessions", "12", "--minutes", "2", "--out", str(out),
                                   "--no-plot"]) == 0
    r = json.loads(out.read_text())
    assert r["tabs_opened"] >= 12 and r["first_frame_s"]["count"] >= 12
    assert r["server_error_count"] == 0, r["server_errors"]
    assert r["user_failures"] == [] and r["page_errors"] == []
    after = r["after_close"]
    assert after["threads"] <= after["baseline_threads"], after
    assert after["rss_mb"] < after["baseline_rss_mb"] + RSS_AFTER_CLOSE_MB, after
