"""A run: a Scene advanced in time, with its history and its health checks.

Coordinates are kept in a frame that moves along x1 with the particles (``State.offset`` is part of
the state): the channel Green's function depends on ``x1 − y1`` only and ``u∞`` on ``x2`` only, so
the dynamics is the same in that frame, and a pair travelling at 1000 R/τc for 10⁴ τc keeps its
digits. ``state_lab()`` adds the offset back.

A run that goes bad stops with a named reason (``SimulationStopped``) and keeps its last good state
and the whole history; nothing is silently wrong.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import paper_scheme, stepper
from .blas import one_blas_thread
from .cancel import ShouldStop, check
from .curve import Curve
from .greens import is_unbounded
from .intersections import curves_cross, self_intersects
from .mirror import asymmetry, symmetric_part
from .particles import make_kind
from .potentials import GreensFunction
from .scene import SceneError

HISTORY_CAP = 20_000
"""Rows kept in memory; past it the history is thinned to every other row (the early, fast part
of a transient is thinned as much as the rest, so a log-time plot keeps its shape)."""
AREA_TOL = 1e-2
PERIMETER_TOL = 1e-2
"""Relative area / perimeter errors beyond which a run stops (the scheme's accuracy is ~tol)."""
PAPER_DT_MARGIN = 0.7
"""The paper scheme's default step as a fraction of its linear stability bound
(``paper_scheme.stable_dt``, measured on ellipses and circles): the relaxing shapes' stiffest
modes sit near the bound, and at 1.0 it is marginal by construction. The paper's own 1e-4 is used
when smaller. benchmarks/work_precision.py runs larger fractions too."""
PAPER_SUBSTEPS = 50
"""Explicit steps per recorded step of the paper scheme: its contours are built, checked
(``_check``), symmetrised and recorded once per this many steps, which keeps that bookkeeping
below a tenth of its cost (the kernel matrix is the rest); a blow-up loses at most these steps,
and a stop keeps the last checked state."""
T_EPS = 1e-12
"""A time within this of its target has reached it (no sliver steps from rounding)."""
WALL_GAP = 0.25
"""A particle closer to a wall than this many node spacings stops the run (the quadrature of the
wall images would lose its accuracy before the particle touched)."""


class SimulationStopped(RuntimeError):
    """A run stopped for a named reason at time ``t``; ``hint`` says how to recover."""

    def __init__(self, reason: str, t: float, detail: str, hint: str):
        self.reason, self.t, self.detail, self.hint = reason, t, detail, hint
        super().__init__(f"{reason} at t = {t:.6g}: {detail}. {hint}")


@dataclass
class Snapshot:
    t: float
    contours: list[np.ndarray]
    delta_x: float


class History:
    """Columns of per-step diagnostics, bounded in memory (``HISTORY_CAP``)."""

    COLUMNS = ("t", "delta_x", "delta_u", "area_err", "perimeter_err", "nu_err", "dt",
               "tension_min", "tension_max")

    def __init__(self, cap: int = HISTORY_CAP):
        self.cap = cap
        self.rows: list[tuple] = []
        self.centroids: list[np.ndarray] = []

    def append(self, row: tuple, centroids: np.ndarray):
        self.rows.append(row)
        self.centroids.append(centroids)
        if len(self.rows) > self.cap:
            self.rows = self.rows[::2]
            self.centroids = self.centroids[::2]

    def column(self, name: str) -> np.ndarray:
        i = self.COLUMNS.index(name)
        return np.array([r[i] for r in self.rows])

    def as_arrays(self) -> dict[str, np.ndarray]:
        out = {name: self.column(name) for name in self.COLUMNS}
        out["centroids"] = np.array(self.centroids)
        return out

    def csv_header(self, n_particles: int | None = None) -> list[str]:
        """The columns of :meth:`to_csv`: ``COLUMNS``, then ``x1_k, x2_k`` (the lab-frame area
        centroid of particle k; ``n_particles`` defaults to the recorded centroids' count)."""
        if n_particles is None:
            n_particles = len(self.centroids[0]) if self.centroids else 0
        return list(self.COLUMNS) + [f"x{c}_{k}" for k in range(n_particles) for c in (1, 2)]

    def to_csv(self, target, n_particles: int | None = None) -> None:
        """Write the history as CSV (``history.csv``): a header line (:meth:`csv_header`), then
        one row per kept step, ``%.17g`` (an exact round trip; ``nan`` where undefined).

        ``target``: a path (written atomically: a reader never sees half a file) or an open
        text or binary file."""
        # copies first: another thread may append (and thin) while this one writes; the two
        # lists are appended one after the other, so cut both to the shorter
        rows, cents = list(self.rows), list(self.centroids)
        n = min(len(rows), len(cents))
        header = self.csv_header(n_particles)
        data = np.array(rows[:n], dtype=float).reshape(n, len(self.COLUMNS))
        xy = np.array(cents[:n], dtype=float).reshape(n, len(header) - len(self.COLUMNS))
        table = np.hstack([data, xy])

        def write(f):
            np.savetxt(f, table, fmt="%.17g", delimiter=",", header=",".join(header),
                       comments="")

        if hasattr(target, "write"):
            write(target)
        else:
            from .checkpoint import atomic_write  # the run directory's one way to write a file

            atomic_write(target, write)

    def __len__(self):
        return len(self.rows)


class Simulation:
    """``Simulation(scene)``: ``step()``, ``advance(t)``, ``snapshots(output_dt)``, ``state_lab()``,
    ``history``; ``stopped`` holds the ``SimulationStopped`` that ended it, if any."""

    def __init__(self, scene):
        self.scene = scene
        self.kind = make_kind(scene.kind)
        self.greens = GreensFunction(scene.W, scene.kernel_tol)
        # equal arclength, with the scene's areas and reduced areas kept to rounding (a vesicle
        # conserves both; Curve.redistribute_keeping_measures)
        curves = [c.redistribute_keeping_measures() for c in scene.initial_curves()]
        x1 = float(np.mean([c.centroid[0] for c in curves]))
        curves = [c.translated((-x1, 0.0)) for c in curves]
        self.state = stepper.State(curves,
                                   [np.zeros(self.kind.multiplier_size(c.N)) for c in curves],
                                   [stepper.uniform_reference(c) for c in curves], 0.0, x1)
        self.symmetric = scene.mirror_symmetric()
        if self.symmetric:
            # node k must mirror node N − k (solver.mirror): node 0 on the axis. 'auto' then
            # runs without the symmetry; an explicit symmetric=True cannot be honoured
            worst = max(asymmetry(c) for c in curves)
            if worst > 1e-6 and scene.symmetric == "auto":
                self.symmetric = False
            elif worst > 1e-6:
                raise SceneError(f"symmetric={scene.symmetric!r}: the nodes of the initial "
                                 f"contours do not pair as k ↔ N − k under x2 → −x2 (off by "
                                 f"{worst:.3g} R): start each contour at a node on x2 = 0, "
                                 "or set symmetric=False")
        self.area0 = np.array([c.area for c in curves])
        self.perimeter0 = np.array([c.perimeter for c in curves])
        self.nu0 = np.array([c.reduced_area for c in curves])
        if scene.scheme == "paper":
            # explicit: a fixed step, the paper's 1e-4 unless above the stability bound
            self.ds0 = paper_scheme.initial_ds0(curves)
            self.T_tens = 1.0 / scene.tau_tens  # κ/R², as the paper's T_tens
            bound = PAPER_DT_MARGIN * paper_scheme.stable_dt(curves, self.kind, self.T_tens)
            self.dt = scene.dt if scene.dt is not None else min(paper_scheme.PAPER_DT, bound)
        else:
            self.dt = scene.dt if scene.dt is not None else min(1e-3, scene.dt_max)
        self.multistep = stepper.Multistep() if scene.scheme == "bdf2" else None
        self.history = History()
        self.stopped: SimulationStopped | None = None
        self.rejected = 0
        self._record(self.state, self.dt, np.nan)

    # ---- diagnostics -------------------------------------------------------------------------
    def delta_x(self, state=None) -> float:
        """The interdistance ΔX of paper Eq. (19): particle 0's area centroid minus particle 1's."""
        st = state or self.state
        if len(st.curves) < 2:
            return float("nan")
        return float(st.curves[0].centroid[0] - st.curves[1].centroid[0])

    def _record(self, st, dt, delta_u):
        area = np.array([c.area for c in st.curves])
        per = np.array([c.perimeter for c in st.curves])
        nu = np.array([c.reduced_area for c in st.curves])
        lam = (np.concatenate([np.atleast_1d(m) for m in st.multipliers]) if st.multipliers
               else np.zeros(0))
        tmin = float(np.min(lam)) if len(lam) else float("nan")
        tmax = float(np.max(lam)) if len(lam) else float("nan")
        cents = np.array([c.centroid for c in st.curves]) + [st.offset, 0.0]
        self.history.append((st.t, self.delta_x(st), delta_u,
                             float(np.max(np.abs(area - self.area0) / self.area0)),
                             float(np.max(np.abs(per - self.perimeter0) / self.perimeter0)),
                             float(np.max(np.abs(nu - self.nu0) / self.nu0)), dt, tmin, tmax),
                            cents)

    def _check(self, st) -> None:
        """Raise ``SimulationStopped`` if ``st`` is not a state to continue from."""
        hint_dt = "Recover with a smaller dt_max or tol, or a larger N."
        for i, c in enumerate(st.curves):
            if not np.all(np.isfinite(c.nodes)):
                raise SimulationStopped("non-finite positions", st.t, f"particle {i}", hint_dt)
            area_err = abs(c.area - self.area0[i]) / self.area0[i]
            if area_err > AREA_TOL:
                raise SimulationStopped("area error", st.t, f"particle {i}: {area_err:.2e} > "
                                        f"{AREA_TOL:g}", hint_dt)
            if self.kind.inextensible:
                per_err = abs(c.perimeter - self.perimeter0[i]) / self.perimeter0[i]
                if per_err > PERIMETER_TOL:
                    raise SimulationStopped("perimeter error", st.t, f"particle {i}: "
                                            f"{per_err:.2e} > {PERIMETER_TOL:g}", hint_dt)
            if self_intersects(c):
                raise SimulationStopped("self-intersecting contour", st.t, f"particle {i}",
                                        hint_dt)
            W = self.scene.W
            if not is_unbounded(W):
                gap = 0.5 * W - float(np.abs(c.nodes[:, 1]).max())
                if gap < WALL_GAP * float(c.ds.max()):
                    raise SimulationStopped("particle touching a wall", st.t,
                                            f"particle {i} is {gap:.3g} from a wall",
                                            "Recover with a wider channel or a larger N.")
        for i in range(len(st.curves) - 1):
            a, b = st.curves[i], st.curves[i + 1]
            if curves_cross(a, b):
                raise SimulationStopped("particles overlapping", st.t, f"particles {i} and "
                                        f"{i + 1}", hint_dt)

    # ---- stepping ----------------------------------------------------------------------------
    def step(self, max_dt: float | None = None) -> bool:
        """Take one accepted step, of at most ``max_dt`` (rejected attempts shrink dt); False once
        stopped. A step shortened by ``max_dt`` (to land on an output time) leaves the step size
        for the next one as it was, unless that step had to be rejected and shrunk."""
        if self.stopped is not None:
            return False
        if self.scene.scheme == "paper":
            with one_blas_thread():
                return self._paper_step(max_dt)
        if max_dt is None or self.dt <= max_dt:
            return self._step_blas1()
        saved, rejected = self.dt, self.rejected
        self.dt = max_dt
        ok = self._step_blas1()
        if self.scene.dt is not None:
            self.dt = saved
        elif self.rejected == rejected:
            self.dt = max(self.dt, saved)
        return ok

    def _step_blas1(self) -> bool:
        with one_blas_thread():
            return self._step()

    def _step(self) -> bool:
        sc = self.scene
        fixed = sc.dt is not None
        scheme = stepper.adaptive_step if self.multistep is None else self.multistep.step
        for _ in range(50):
            dt = self.dt
            try:
                new, stats, dt_next = scheme(
                    self.state, self.kind, self.greens, sc.Ca, sc.W, dt,
                    math.inf if fixed else sc.tol, mirror=self.symmetric)
                if new is not None:
                    self._check(new)
            except SimulationStopped as exc:
                self.stopped = exc
                return False
            except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
                # a contour the step made invalid (e.g. folded): retry with half the step
                new, dt_next, stats = None, 0.5 * dt, stepper.StepStats(dt, math.inf)
                if fixed or dt <= sc.dt_min:
                    self.stopped = SimulationStopped("step failed", self.state.t, str(exc),
                                                     "Recover with a smaller dt or a larger N.")
                    return False
            if not fixed:
                self.dt = min(max(dt_next, sc.dt_min), sc.dt_max)
            if new is not None:
                break
            self.rejected += 1
            if not fixed and dt <= sc.dt_min:
                self.stopped = SimulationStopped(
                    "time step underflow", self.state.t, f"error {stats.error:.2e} > tol "
                    f"{sc.tol:g} at dt_min = {sc.dt_min:g}", "Recover with a larger N or tol.")
                return False
        else:
            self.stopped = SimulationStopped("no acceptable step", self.state.t,
                                             "50 rejected attempts", "Recover with a smaller dt.")
            return False
        self._accept(new, stats.dt)
        return True

    def _paper_step(self, max_dt: float | None) -> bool:
        """Up to :data:`PAPER_SUBSTEPS` of the paper's explicit Euler steps
        (``solver.paper_scheme``) at the fixed ``self.dt``, as one step of the History: no more
        than ``max_dt`` in all, the last one shortened to land on it."""
        dt, n = self.dt, PAPER_SUBSTEPS
        if max_dt is not None:
            if max_dt < dt * (1.0 + 1e-9):
                dt, n = max_dt, 1
            else:
                n = max(1, min(n, int(max_dt / dt * (1.0 + 1e-9))))
        try:
            new = paper_scheme.paper_step(self.state, self.kind, self.greens, self.scene.Ca,
                                          self.scene.W, dt, T_tens=self.T_tens,
                                          ds0=self.ds0, mirror=self.symmetric, n_steps=n)
            self._check(new)
        except SimulationStopped as exc:
            self.stopped = exc
            return False
        except ValueError as exc:
            self.stopped = SimulationStopped("explicit step blew up", self.state.t, str(exc),
                                             "Recover with a smaller dt (see "
                                             "paper_scheme.stable_dt).")
            return False
        self._accept(new, n * dt)
        return True

    def _accept(self, new, dt: float) -> None:
        """Make ``new`` the state: symmetry, re-centred frame, history (with ΔU of paper
        Eq. (20) as the step's mean dΔX/dt)."""
        old_dx = self.delta_x()
        # re-centre the moving frame on the particles (exact: the dynamics is x1-invariant), on
        # their centroids before the symmetrisation (it moves them by round-off): one Curve per
        # particle is built, not two
        shift = float(np.mean([c.centroid[0] for c in new.curves]))
        # the reduced solve is symmetric by construction (up to after_step's round-off); the
        # paper's scheme is not
        nodes = [symmetric_part(c.nodes) if self.symmetric else c.nodes for c in new.curves]
        new.curves = [Curve(x + [-shift, 0.0]) for x in nodes]
        new.offset = self.state.offset + shift
        self.state = new
        self._record(new, dt, (self.delta_x() - old_dx) / dt)

    def advance(self, t_end: float, should_stop: ShouldStop = None) -> bool:
        """Step until ``t ≥ t_end`` (the last step is shortened to land on it); False if stopped.
        ``should_stop()`` is asked before every step (``solver.cancel``: True raises
        ``Cancelled``, the state that of the last step)."""
        while self.state.t < t_end - T_EPS:
            check(should_stop, f"the run at t = {self.state.t:.4g}")
            if not self.step(max_dt=t_end - self.state.t):
                return False
        return True

    def snapshots(self, output_dt: float | None = None, t_end: float | None = None):
        """Yield a ``Snapshot`` every ``output_dt`` until ``t_end`` (the scene's by default) or a
        stop."""
        output_dt = output_dt or self.scene.output_dt
        t_end = self.scene.t_end if t_end is None else t_end
        yield self.snapshot()
        while self.state.t < t_end - T_EPS:
            if not self.advance(min(self.state.t + output_dt, t_end)):
                yield self.snapshot()
                return
            yield self.snapshot()

    def snapshot(self) -> Snapshot:
        return Snapshot(self.state.t, self.state_lab(), self.delta_x())

    def state_lab(self) -> list[np.ndarray]:
        """Contours in lab coordinates."""
        return [c.nodes + [self.state.offset, 0.0] for c in self.state.curves]

