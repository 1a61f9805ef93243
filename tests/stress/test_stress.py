"""Numerical-stability stress suite (issue 5, item 4).

Every case must end "finished" (t_end reached, errors inside the Simulation's tolerances) or
"stopped" (a named SimulationStopped that kept its last good state) — never "failed" (blew up,
hung, crashed, or finished with errors outside tolerance without saying so). The cases, the runner
and the classifier are in ``outcomes.py`` (shared with ``benchmarks/stress.py``).

- the fast subset (``outcomes.quick_cases()`` and a few random scenes) runs by default (CI);
- the full set is marked ``stress``: ``python -m pytest -m stress -n 0 tests/stress``.
"""
from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

sys.path.insert(0, str(Path(__file__).resolve().parent))

import outcomes as O  # noqa: E402

from pairflow.solver import simulation as S  # noqa: E402
from pairflow.solver.curve import Curve  # noqa: E402
from pairflow.solver.scene import Scene  # noqa: E402

ALL = O.cases()
QUICK = [c for c in ALL if c.quick_t_end is not None]


def _check(rec: dict) -> None:
    if rec.get("warnings"):  # shown in pytest's summary, with the scene to reproduce it
        warnings.warn(f"{rec.get('case', '')} ({rec['outcome']}): {rec['warnings']}; scene "
                      f"{json.dumps(rec['scene'])}", stacklevel=2)
    assert rec["outcome"] in O.OUTCOMES
    assert rec["outcome"] != "failed", (
        f"{rec.get('case', '')}: {rec['reason']}\n"
        + json.dumps({k: v for k, v in rec.items() if k != "traceback"}, indent=1, default=str)
        + ("\n" + rec["traceback"] if "traceback" in rec else ""))


@pytest.mark.parametrize("case", QUICK, ids=[c.name for c in QUICK])
def test_quick(case):
    _check(O.run_case(case, quick=True))


@pytest.mark.stress
@pytest.mark.parametrize("case", ALL, ids=[c.name for c in ALL])
def test_full(case):
    _check(O.run_case(case))


_RANDOM = dict(deadline=None, derandomize=True, database=None,
               suppress_health_check=list(HealthCheck))


@settings(max_examples=3, **_RANDOM)
@given(O.random_scenes())
def test_random_quick(scene):
    _check(O.run_scene(scene, cap_s=O.QUICK_CAP_S))


@pytest.mark.stress
@settings(max_examples=20, **_RANDOM)
@given(O.random_scenes())
def test_random_full(scene):
    _check(O.run_scene(scene))


# --- the suite's own limits and classifier ------------------------------------------------------


def test_limits_are_the_scenes_own():
    """narrowest_W / smallest_dx0 sit on the edge Scene enforces."""
    kw = dict(kind="vesicle", N=32, dx0=4.5)
    w = O.narrowest_W(**kw)
    Scene(**kw, W=w)
    with pytest.raises(O.SceneError):
        Scene(**kw, W=w * (1 - 1e-6))
    d = O.smallest_dx0(kind="vesicle", N=32, W=6.0)
    Scene(kind="vesicle", N=32, W=6.0, dx0=d)
    with pytest.raises(O.SceneError):
        Scene(kind="vesicle", N=32, W=6.0, dx0=d * (1 - 1e-6))


def _sim(**kw):
    sc = Scene(**{**dict(kind="vesicle", N=16, W=6.0, dx0=4.5, Ca=1.0, t_end=0.01,
                         output_dt=0.01), **kw})
    sim = S.Simulation(sc)
    sim.advance(0.01)
    return sim


def test_classifier_finished_and_failures():
    sim = _sim()
    assert O.classify(sim, 0.01) == ("finished", "")
    assert O.classify(sim, 0.02)[0] == "failed"  # short of t_end without a stop
    assert O.classify(sim, 0.02, hung=True)[1].startswith("hung")
    assert O.classify(sim, 0.01, error=RuntimeError("boom"))[1].startswith("crashed")
    # a state with errors outside tolerance and no stop: failed, not finished
    sim.state.curves[0] = Curve(sim.state.curves[0].nodes * 1.1)
    outcome, reason = O.classify(sim, 0.01)
    assert outcome == "failed" and "area error" in reason
    sim = _sim()

    class NaNCurve:  # Curve itself refuses non-finite nodes
        nodes = np.full((16, 2), np.nan)
        area = perimeter = np.nan

    sim.state.curves[1] = NaNCurve()
    assert O.classify(sim, 0.01) == ("failed", "non-finite state kept")


def test_classifier_stopped():
    sim = _sim(dt=1.0, Ca=10.0, N=32)
    assert not sim.step()  # a fixed step of 1 τc at Ca = 10 is refused (area error)
    assert O.classify(sim, 1.0) == ("stopped", sim.stopped.reason)
    sim.stopped.hint = ""
    assert O.classify(sim, 1.0)[0] == "failed"
