"""Numba's kernels compiled into its cache before the test workers start (``conftest``).

On a fresh machine (CI) every xdist worker compiled the same kernels on first use, each in its
own process, and so did every subprocess a test started before the cache held them: the suite
took 757 s with an empty cache against 546 s with a full one (2026-12-24, this machine, two
workers). Most of it is a few large kernels; the two parts below compile them once, in two
processes side by side, before the workers start: what the implicit step's dense blocks need
(41 s on an empty cache, most of it ``channel_matrix_fast`` and its low-rank path; 53 s with
the mode blocks, 7 s of it theirs), and what
the explicit sums, the flow fields and the reference kernels need (29 s). With a full cache
each part only loads them (about 7 s, mostly imports).

``python tests/precompile.py PART`` runs one part (``PARTS``); ``--report`` adds the kernels it
compiled and their seconds (``numba.core.event``), to keep the two parts apart when kernels
change.
"""
from __future__ import annotations

import sys
import time

import numpy as np


def blocks() -> None:
    """One semi-implicit step of a channel pair: the dense blocks (``channel_matrix_fast``, its
    low-rank and precontracted paths, the mode blocks, ``free_self_matrix``, ``free_matrix``)."""
    from pairflow.solver.greens import modes
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    Simulation(Scene(W=6.0, N=32, dx0=5.0, tol=1e-3)).step()
    t, s = np.c_[np.zeros(3), np.linspace(-1, 1, 3)], np.c_[np.full(4, 3.0), np.linspace(-1, 1, 4)]
    modes.modes_matrix(t, s, 3.0, 4, *modes.mode_table().args, False, np.zeros((6, 8)))
    s[0, 0] = -0.5  # only to compile the split kernel: any masks do
    modes.split_modes_matrix(t, s, np.array([True, False, False]),
                             np.array([True, False, False, False]), 3.0, 4, 4,
                             *modes.mode_table().args, False, np.zeros((6, 8)))


def sums() -> None:
    """The free-space step, the flow fields of both kinds of scene (coarse and fine), and the
    reference kernels the tests compare the fast paths against."""
    from pairflow.app.explorer import streamlines
    from pairflow.solver import intersections
    from pairflow.solver.curve import Curve
    from pairflow.solver.flowfield import flow_field
    from pairflow.solver.greens import channel_kernel, kernels
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    for W in (None, 6.0):
        sim = Simulation(Scene(W=W, N=32, dx0=5.0, tol=1e-3))
        if W is None:
            sim.step()
        st = sim.state
        forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers,
                                                            strict=True)]
        for tol in (streamlines.NEAR_TOL_COARSE, streamlines.NEAR_TOL_FINE):
            flow_field(st.curves, forces, sim.greens, 10.0, "co-moving", (-6.0, 6.0), (16, 9),
                       near_tol=tol)
    rng = np.random.default_rng(0)
    t = np.c_[rng.uniform(-3, 3, 8), rng.uniform(-1.4, 1.4, 8)]
    s = np.c_[np.sort(rng.uniform(-3, 3, 6)), rng.uniform(-1.4, 1.4, 6)]
    w = rng.normal(size=(6, 2))
    ck = channel_kernel(3.0)
    for regular in (False, True):
        kernels.channel_sum(t, s, w, 3.0, *ck.args, regular, np.zeros((8, 2)))
        kernels.channel_matrix(t, s, 3.0, *ck.args, regular, np.zeros((16, 12)))
    kernels.channel_pairs(t[:6], s, 3.0, *ck.args, False, np.zeros((6, 2, 2)))
    kernels.free_pairs(t[:6], s, np.zeros((6, 2, 2)))
    a, b = Curve.ellipse(1.0, 0.5, 16), Curve.ellipse(1.0, 0.5, 16, center=(0.5, 0.0))
    intersections.self_intersects(a)
    intersections.curves_cross(a, b)


PARTS = {"blocks": blocks, "sums": sums}


def main(argv: list[str]) -> int:
    part, report = argv[0], "--report" in argv
    compiled: list[tuple[float, str]] = []
    if report:
        from numba.core import event

        class Recorder(event.Listener):
            def __init__(self):
                self.started: dict = {}

            def on_start(self, ev):
                self.started[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.perf_counter()

            def on_end(self, ev):
                key = id(ev.data["dispatcher"]), str(ev.data["args"])
                compiled.append((time.perf_counter() - self.started.pop(key),
                                 ev.data["dispatcher"].py_func.__qualname__))

        event.register("numba:compile", Recorder())
    t0 = time.perf_counter()
    PARTS[part]()
    print(f"precompile {part}: {time.perf_counter() - t0:.1f} s")
    for dt, name in sorted(compiled, reverse=True):
        if dt >= 0.3:
            print(f"  {dt:6.1f} s {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
