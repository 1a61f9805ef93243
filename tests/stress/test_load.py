"""The explorer under many browser sessions at once (issue 15, item 7), marked ``stress``:

    python -m pytest -m stress tests/stress/test_load.py

A shorter run of ``benchmarks/load.py`` (12 sessions for 2 minutes against ``pairflow serve
--max-running 2``; the benchmark's default is 30 sessions for 5 minutes), asserting what its
``load.json`` must show: no server error, ``/liveness`` always under 1 s, no user whose page
failed, and threads back at the baseline once every tab has closed, with RSS back within
150 MB of it (Python keeps some freed memory; six rounds of 16 tabs held at 333–340 MB).

It fails today on ``/liveness`` (the README's "Under load"): these are issue 15's targets, not
what this host reaches.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.stress, pytest.mark.e2e]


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
    assert r["liveness_max_s"] < 1.0, r["liveness_s"]
    after = r["after_close"]
    assert after["threads"] <= after["baseline_threads"], after
    assert after["rss_mb"] < after["baseline_rss_mb"] + 150.0, after
