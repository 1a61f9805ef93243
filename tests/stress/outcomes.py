"""The stress suite's one home: its cases, the runner, and the classifier of outcomes.

Imported by the pytest cases (``tests/stress/test_stress.py``) and by the benchmark
(``benchmarks/stress.py``), so both judge a run the same way.

Every run ends in exactly one of

- ``"finished"``: reached its ``t_end`` with a finite state, and the relative area error (and, for
  vesicles, perimeter error) of the final state and of every history row inside the Simulation's
  health tolerances (``solver.simulation.AREA_TOL``, ``PERIMETER_TOL``);
- ``"stopped"``: the Simulation stopped itself with a :class:`SimulationStopped` that has a
  non-empty reason and hint, and kept its last good state: finite, its errors inside the
  tolerances, and its time equal to the last history row's time (and not after the stop's
  time, which is that of the refused state);
- ``"failed"``: anything else — an exception other than ``SimulationStopped`` (a ``SceneError``
  when the *scene* is built is a bad case, not a run; the cases below are built valid), a
  non-finite state, errors outside tolerance without a stop, a malformed stop, or a wall time over
  the per-case cap before ``t_end`` (hung; checked between steps, no signals).
"""
from __future__ import annotations

import math
import time
import traceback
import warnings
from dataclasses import dataclass, field

import numpy as np

from pairflow.solver import simulation as S
from pairflow.solver.scene import Scene, SceneError

OUTCOMES = ("finished", "stopped", "failed")
FULL_CAP_S = 60.0
"""Per-case wall-time cap of the full set (a run still short of t_end past it has hung)."""
QUICK_CAP_S = 300.0
"""Cap of the quick subset, which runs in the default suite: a hang detector, not a speed check,
so far above the slowest case (29 s on a fresh Numba cache, compile included, one process; 0.7 s
under the 30 s this cap was, a near-miss on a loaded CI machine)."""
LONG_CAP_S = 600.0
"""Cap of the 10⁴ τc run."""


# --- limits the scene itself states -------------------------------------------------------------


def _valid(**kw) -> bool:
    try:
        Scene(**kw)
    except SceneError:
        return False
    return True


def _bisect_lowest(name: str, lo: float, hi: float, rtol: float = 1e-9, **kw) -> float:
    """Smallest valid value of ``name`` in ``(lo, hi]`` (valid at hi, invalid at lo), to rtol;
    returns a value Scene accepts."""
    if not _valid(**{**kw, name: hi}):
        raise SceneError(f"{name}={hi!r} is not valid for {kw}")
    if _valid(**{**kw, name: lo}):
        return lo
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if _valid(**{**kw, name: mid}):
            hi = mid
        else:
            lo = mid
    return hi


def narrowest_W(**kw) -> float:
    """The narrowest channel Scene accepts for these particles (bisection on ``W``)."""
    return _bisect_lowest("W", 1e-3, 100.0, **kw)


def smallest_dx0(**kw) -> float:
    """The smallest ``dx0`` Scene accepts (near contact: a gap of 2 ds)."""
    return _bisect_lowest("dx0", 1e-3, 50.0, **kw)


# --- the classifier -----------------------------------------------------------------------------


def _rel_errors(sim) -> tuple[float, float]:
    st = sim.state
    area = np.array([c.area for c in st.curves])
    per = np.array([c.perimeter for c in st.curves])
    a = float(np.max(np.abs(area - sim.area0) / sim.area0))
    p = float(np.max(np.abs(per - sim.perimeter0) / sim.perimeter0))
    return a, p


def classify(sim, t_end: float, *, error: BaseException | None = None,
             hung: bool = False) -> tuple[str, str]:
    """``(outcome, reason)`` of a run of ``sim`` towards ``t_end``.

    ``error`` is an exception the run raised (anything but a scene refused at construction);
    ``hung`` says the wall-time cap was passed before ``t_end``.
    """
    if error is not None:
        return "failed", f"crashed: {type(error).__name__}: {error}"
    if sim is None:
        return "failed", "no simulation"
    st = sim.state
    if not all(np.all(np.isfinite(c.nodes)) for c in st.curves):
        return "failed", "non-finite state kept"
    h = sim.history.as_arrays()
    vesicle = sim.kind.name == "vesicle"
    area_err, per_err = _rel_errors(sim)
    hist_area = float(np.nanmax(h["area_err"]))
    hist_per = float(np.nanmax(h["perimeter_err"])) if vesicle else 0.0
    bad_err = []
    if not area_err <= S.AREA_TOL:
        bad_err.append(f"area error {area_err:.3g} > {S.AREA_TOL:g}")
    if vesicle and not per_err <= S.PERIMETER_TOL:
        bad_err.append(f"perimeter error {per_err:.3g} > {S.PERIMETER_TOL:g}")
    if not hist_area <= S.AREA_TOL:
        bad_err.append(f"history area error {hist_area:.3g} > {S.AREA_TOL:g}")
    if not hist_per <= S.PERIMETER_TOL:
        bad_err.append(f"history perimeter error {hist_per:.3g} > {S.PERIMETER_TOL:g}")
    if not np.all(np.isfinite(h["t"])) or (len(h["t"]) > 1 and not np.all(np.diff(h["t"]) > 0)):
        return "failed", "history times not finite and increasing"
    stop = sim.stopped
    if stop is not None:
        if not isinstance(stop, S.SimulationStopped):
            return "failed", f"stopped holds a {type(stop).__name__}"
        if not (isinstance(stop.reason, str) and stop.reason.strip()):
            return "failed", "stop without a reason"
        if not (isinstance(stop.hint, str) and stop.hint.strip()):
            return "failed", f"stop {stop.reason!r} without a hint"
        # the stop's own time is that of the state it refused (>= the last good one)
        if st.t != h["t"][-1] or not stop.t >= st.t:
            return "failed", (f"stop {stop.reason!r}: last good state t = {st.t!r}, last history "
                              f"row t = {float(h['t'][-1])!r}, stop t = {stop.t!r}")
        if bad_err:
            return "failed", f"stop {stop.reason!r} kept a bad state: " + "; ".join(bad_err)
        return "stopped", stop.reason
    if hung:
        return "failed", f"hung: t = {st.t:.6g} < t_end = {t_end:g} at the wall-time cap"
    if st.t < t_end - S.T_EPS:
        return "failed", f"ended at t = {st.t:.6g} < t_end = {t_end:g} without a stop"
    if bad_err:
        return "failed", "finished silently with " + "; ".join(bad_err)
    return "finished", ""


# --- the runner ---------------------------------------------------------------------------------


def _run(scene, t_end, cap_s, t0):
    sim, error, hung, steps = None, None, False, 0
    try:
        sim = S.Simulation(scene)
        while sim.state.t < t_end - S.T_EPS:
            if not sim.step(max_dt=t_end - sim.state.t):
                break
            steps += 1
            if time.perf_counter() - t0 > cap_s and sim.state.t < t_end - S.T_EPS:
                hung = True
                break
    except Exception as exc:  # noqa: BLE001 - every exception is an outcome here
        error = exc
    return sim, error, hung, steps


def run_scene(scene: Scene, t_end: float | None = None, cap_s: float = FULL_CAP_S) -> dict:
    """Run ``scene`` to ``t_end`` (scene's by default) one ``sim.step()`` at a time, checking the
    wall time between steps; -> a JSON-ready record with the outcome."""
    t_end = scene.t_end if t_end is None else t_end
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim, error, hung, steps = _run(scene, t_end, cap_s, t0)
    wall = time.perf_counter() - t0
    outcome, reason = classify(sim, t_end, error=error, hung=hung)
    rec = dict(outcome=outcome, reason=reason, t_end=t_end, wall_s=round(wall, 3), steps=steps,
               scene=scene.to_dict())
    if caught:  # recorded, not judged: e.g. scipy's LinAlgWarning on an ill-conditioned solve
        msgs = sorted({f"{w.category.__name__}: {w.message}"[:200] for w in caught})
        rec["warnings"] = {"count": len(caught), "distinct": msgs[:5]}
    if error is not None:
        rec["traceback"] = "".join(traceback.format_exception(error))[-4000:]
    if sim is not None:
        h = sim.history.as_arrays()
        a, p = _rel_errors(sim) if all(np.all(np.isfinite(c.nodes))
                                       for c in sim.state.curves) else (math.nan, math.nan)
        rec.update(t=float(sim.state.t), area_err=a, perimeter_err=p,
                   max_area_err=float(np.nanmax(h["area_err"])),
                   max_perimeter_err=float(np.nanmax(h["perimeter_err"])),
                   dt_last=float(h["dt"][-1]), dt_min_seen=float(np.nanmin(h["dt"])),
                   rejected=int(sim.rejected))
        if sim.stopped is not None:
            rec.update(stop_detail=sim.stopped.detail, stop_hint=sim.stopped.hint)
    return rec


# --- the cases ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """A named scene. ``quick_t_end`` not None puts it in the CI subset (run to that time)."""

    name: str
    scene: dict
    t_end: float
    quick_t_end: float | None = None
    cap_s: float = FULL_CAP_S
    note: str = ""
    tags: tuple = field(default=())

    def build(self) -> Scene:
        return Scene(**{**self.scene, "t_end": self.t_end, "output_dt": self.t_end})


VES = dict(kind="vesicle", nu=0.65, n_particles=2, dx0=4.5, N=32, W=6.0, Ca=10.0)
DROP = dict(kind="drop", nu=0.65, n_particles=2, dx0=4.5, N=32, W=6.0, Ca=0.3)


def _t_for_ca(Ca: float, t: float = 1.0) -> float:
    """Short runs at high Ca: the shear time is 1/Ca τc; keep ~40 of them (at most t)."""
    return min(t, 40.0 / Ca)


def cases() -> list[Case]:
    out: list[Case] = []
    add = out.append
    # Ca from 0.1 to 2000 (vesicle pair; drops at low Ca)
    for Ca in (0.1, 1.0, 10.0, 100.0, 1000.0, 2000.0):
        q = {0.1: 0.5, 100.0: 0.4, 2000.0: 0.005}.get(Ca)
        add(Case(f"vesicle Ca={Ca:g}", {**VES, "Ca": Ca}, _t_for_ca(Ca), q, tags=("Ca",)))
    for Ca in (100.0, 2000.0):  # does resolution change the stop at N = 32?
        add(Case(f"vesicle Ca={Ca:g} N=64", {**VES, "Ca": Ca, "N": 64}, _t_for_ca(Ca),
                 tags=("Ca",)))
    for Ca in (0.1, 1.0):
        add(Case(f"drop Ca={Ca:g}", {**DROP, "Ca": Ca}, 1.0, tags=("Ca",)))
    # W from the narrowest the particle allows to 100, and unbounded
    for N in (32, 64):
        Wmin = narrowest_W(**{**VES, "N": N})
        add(Case(f"vesicle W=Wmin({N})={Wmin:.6g}", {**VES, "N": N, "W": Wmin}, 0.5,
                 0.1 if N == 32 else None, tags=("W",)))
    Wmin = narrowest_W(**DROP)
    add(Case(f"drop W=Wmin(32)={Wmin:.6g}", {**DROP, "W": Wmin}, 1.0, tags=("W",)))
    for W in (2.5, 3.0, 20.0, 100.0, None):
        add(Case(f"vesicle W={W}", {**VES, "W": W}, 0.5, 0.2 if W is None else None,
                 tags=("W",)))
    # ΔX_init down to near contact
    for base, nm, q in ((VES, "vesicle", 0.2), ({**VES, "N": 64}, "vesicle N=64", None),
                        (DROP, "drop", None)):
        d = smallest_dx0(**base)
        add(Case(f"{nm} dx0=min={d:.6g}", {**base, "dx0": d}, 1.0, q, tags=("dx0",)))
    d = smallest_dx0(**{**VES, "n_particles": 4})
    add(Case(f"4 vesicles dx0=min={d:.6g}", {**VES, "n_particles": 4, "dx0": d}, 0.5,
             tags=("dx0",)))
    # N from 16 to 256
    for N in (16, 64, 128, 256):
        t = {16: 1.0, 64: 0.5, 128: 0.2, 256: 0.1}[N]
        add(Case(f"vesicle N={N}", {**VES, "N": N}, t, 0.3 if N == 16 else None,
                 cap_s=120.0 if N == 256 else FULL_CAP_S, tags=("N",)))
    add(Case("drop N=256", {**DROP, "N": 256}, 0.2, tags=("N",)))
    # Δt far above the default (fixed dt; the adaptive default starts at 1e-3)
    for dt in (0.05, 0.2, 1.0):
        add(Case(f"vesicle fixed dt={dt:g}", {**VES, "dt": dt}, 2.0,
                 2.0 if dt == 1.0 else None, tags=("dt",)))
        add(Case(f"drop fixed dt={dt:g}", {**DROP, "dt": dt}, 2.0,
                 2.0 if dt == 0.2 else None, tags=("dt",)))
    add(Case("vesicle adaptive dt_max=5 tol=1e-2", {**VES, "dt_max": 5.0, "tol": 1e-2}, 2.0,
             tags=("dt",)))
    # 10⁴ τc at coarse N: low Ca, unbounded, dt_max = 50 (steady shapes take large steps).
    # Measured: the area drifts linearly in time (drops: ~9e-6/τc at tol 1e-4 whatever N, a
    # time-step effect; vesicles: ~2e-4, 8e-6, 5e-8 /τc at N = 16, 32, 64, a spatial one), so
    # the coarse runs stop on "area error" after 10²–10³ τc; N = 64 holds for 10⁴ τc.
    long = dict(n_particles=1, W=None, Ca=0.1, nu=0.65, dt_max=50.0)
    add(Case("long: drop N=16 unbounded Ca=0.1 1e4 τc", {**long, "kind": "drop", "N": 16},
             1.0e4, cap_s=LONG_CAP_S, tags=("long",)))
    add(Case("long: vesicle pair N=32 unbounded Ca=0.1 1e4 τc",
             {**long, "kind": "vesicle", "N": 32, "n_particles": 2, "dx0": 4.5}, 1.0e4, 1.0e4,
             cap_s=LONG_CAP_S, tags=("long",)))
    add(Case("long: vesicle N=64 unbounded Ca=0.1 1e4 τc", {**long, "kind": "vesicle", "N": 64},
             1.0e4, cap_s=LONG_CAP_S, tags=("long",)))
    # off-centre starts (slippers may appear)
    add(Case("vesicle pair off-centre W=6", {**VES, "x2_offset": [0.6, -0.4],
                                              "symmetric": False}, 2.0, 0.3, tags=("offset",)))
    add(Case("vesicle pair centred W=2.5 symmetric=False", {**VES, "W": 2.5, "symmetric": False},
             2.0, tags=("offset",)))
    add(Case("vesicle single off-centre W=4", {**VES, "n_particles": 1, "W": 4.0,
                                                "x2_offset": [0.8], "symmetric": False}, 2.0,
             tags=("offset",)))
    add(Case("drop pair off-centre W=6", {**DROP, "x2_offset": [1.0, -1.0], "symmetric": False},
             2.0, tags=("offset",)))
    # nearly circular vesicles: at nu = 1 (found by the random scenes) the tension solve was
    # singular, and Scene now refuses nu > 0.99 for vesicles; the largest nu it accepts
    add(Case("vesicle nu=0.99 single", {**VES, "nu": 0.99, "n_particles": 1, "W": None,
                                        "Ca": 1.0}, 0.2, tags=("nu",)))
    add(Case("vesicle nu=0.99 three off-centre W=15.7",
             {**VES, "nu": 0.99, "n_particles": 3, "W": 15.714296371340021, "Ca": 1.0,
              "dx0": 6.608942488487774, "x2_offset": [0.0, -3.1398635114990805, 1.5530698037453963],
              "symmetric": False}, 0.14, 0.14, tags=("nu",)))
    # drops at large Ca (break-up regime): a named stop or a finish within tolerance
    for Ca in (5.0, 20.0, 100.0):
        add(Case(f"drop Ca={Ca:g} W=4", {**DROP, "W": 4.0, "Ca": Ca}, 2.0,
                 {20.0: 0.5, 100.0: 2.0}.get(Ca), tags=("breakup",)))
    add(Case("drop Ca=20 W=4 N=64", {**DROP, "W": 4.0, "Ca": 20.0, "N": 64}, 2.0,
             tags=("breakup",)))
    add(Case("drop Ca=20 W=4 off-centre", {**DROP, "W": 4.0, "Ca": 20.0,
                                            "x2_offset": [0.3, -0.3], "symmetric": False}, 2.0,
             tags=("breakup",)))
    return out


def quick_cases() -> list[Case]:
    return [c for c in cases() if c.quick_t_end is not None]


def run_case(case: Case, quick: bool = False) -> dict:
    t_end = case.quick_t_end if quick else case.t_end
    cap = min(case.cap_s, QUICK_CAP_S) if quick else case.cap_s
    rec = run_scene(case.build(), t_end, cap)
    rec = {"case": case.name, "tags": list(case.tags), **rec}
    if case.note:
        rec["note"] = case.note
    return rec


# --- random valid scenes ------------------------------------------------------------------------


def random_scenes():
    """A hypothesis strategy of small, short, valid scenes (N ≤ 48, t_end ≤ 0.3 τc)."""
    from hypothesis import assume
    from hypothesis import strategies as st

    @st.composite
    def scenes(draw):
        kind = draw(st.sampled_from(["vesicle", "drop"]))
        n = draw(st.integers(1, 3))
        N = 2 * draw(st.integers(8, 24))
        nu = draw(st.floats(0.5, 1.0))
        Ca = 10.0 ** draw(st.floats(-1.0, 2.0))
        bounded = draw(st.booleans())
        kw = dict(kind=kind, n_particles=n, N=N, nu=nu, Ca=Ca,
                  dx0=draw(st.floats(3.0, 8.0)), t_end=draw(st.floats(0.05, 0.3)))
        kw["output_dt"] = kw["t_end"]
        if bounded:
            try:
                wmin = narrowest_W(**{**kw, "dx0": 20.0, "n_particles": 1})
            except SceneError:
                assume(False)
            kw["W"] = wmin * draw(st.floats(1.0001, 6.0))
        else:
            kw["W"] = None
        if draw(st.booleans()):
            half = 0.5 * (kw["W"] - wmin) if bounded else 1.0
            kw["x2_offset"] = [draw(st.floats(-half, half)) for _ in range(n)]
            kw["symmetric"] = False
        try:
            return Scene(**kw)
        except SceneError:
            assume(False)

    return scenes()
