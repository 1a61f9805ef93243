"""Headless runs: ``pairflow run`` and ``python -m solver run`` (one parser, defined here).

A run builds a :class:`~solver.scene.Scene` (defaults, ``--preset NAME`` or ``--scene FILE.json``,
then the options given explicitly), advances a :class:`~solver.simulation.Simulation` to
``t_end`` and writes into ``--out DIR`` (see :mod:`solver.checkpoint` for the formats):
``scene.json``, ``history.csv``, ``shapes.npz`` and, every ``--checkpoint-every`` wall seconds and
at the end, ``checkpoint.npz``. ``--resume`` continues from DIR's checkpoint.

Time grid
---------
The run steps towards the output times ``k·output_dt`` (k = 1, 2, …; the last is ``t_end``),
shortening the step that would pass one so as to land on it, as ``Simulation.snapshots`` does. A
run that ends at a ``t_end`` off this grid shortens its last step to land there, which a longer run
would not do; its checkpoint is therefore the state *before* that step, so a resumed run repeats
the longer run's steps exactly (the files written hold the final state all the same). A run split
in two, ``--t-end t1`` then ``--resume --t-end t2``, gives bit-for-bit the run to ``t2``.

Exit statuses: 0 done; 2 invalid input (the message names the value and its limit); 3 the
simulation stopped (reason, time and hint on stderr; every file written); 130 interrupted (Ctrl-C:
the files and a checkpoint to resume from are written first; a second Ctrl-C aborts at once).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

__all__ = ["add_run_arguments", "build_parser", "run", "main", "EXIT_OK", "EXIT_USAGE",
           "EXIT_STOPPED", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130

_T_EPS = 1e-12  # = solver.simulation.T_EPS, not imported so that --help stays light
_PROGRESS_EVERY = 0.25  # s between in-place progress updates (a terminal)
_PROGRESS_EVERY_LOG = 10.0  # s between progress lines when stderr is not a terminal
_RATE_WINDOW = 30.0  # s of wall time the rates and the ETA are measured over

# option dest -> Scene field (the order of the help)
_SCENE_OPTIONS = ("kind", "W", "Ca", "nu", "n_particles", "dx0", "x2_offset", "shape", "N",
                  "scheme", "dt", "dt_min", "dt_max", "tol", "t_end", "output_dt", "kernel_tol",
                  "symmetric")


class _UsageError(Exception):
    """Invalid input: reported as one line, exit status 2."""


# --- parsing ----------------------------------------------------------------------------------


def _number(text: str):
    """An int or float if ``text`` reads as one, else the text itself, for the Scene to refuse
    with its own message (which names the value and the limit)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _width(text: str):
    if text.strip().lower() in ("inf", "+inf", "infinity", "none", "unbounded"):
        return "inf"
    return _number(text)


def _step(text: str):
    if text.strip().lower() in ("none", "adaptive", "auto"):
        return None
    return _number(text)


def _symmetry(text: str):
    v = text.strip().lower()
    return {"on": True, "true": True, "off": False, "false": False}.get(v, v)


def _seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number of seconds >= 0")
    return v


def add_run_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``run`` options to ``p`` (``pairflow run`` and ``python -m solver run``)."""
    src = p.add_argument_group("where the scene comes from (default: the Scene's defaults; "
                               "with --resume: DIR/scene.json)")
    x = src.add_mutually_exclusive_group()
    x.add_argument("--preset", metavar="NAME",
                   help="one of Scene.presets() (quote names with spaces: --preset 'W=20')")
    x.add_argument("--scene", metavar="FILE.json", type=Path,
                   help="a scene written by Scene.to_json (or a run's scene.json)")
    g = p.add_argument_group("scene options (override the preset's or the file's values)",
                             argument_default=argparse.SUPPRESS)
    g.add_argument("--kind", metavar="{vesicle,drop}", help="particle kind")
    g.add_argument("--W", type=_width, metavar="W|inf",
                   help="channel width in R; inf = unbounded flow")
    g.add_argument("--Ca", type=_number, help="capillary number, > 0")
    g.add_argument("--nu", type=_number, help="reduced area of the initial ellipse, (0, 1]")
    g.add_argument("--n-particles", dest="n_particles", type=_number, metavar="N_PARTICLES",
                   help="number of particles")
    g.add_argument("--dx0", type=_number, help="initial distance between centres along x1, in R")
    g.add_argument("--x2-offset", dest="x2_offset", type=_number, nargs="+", metavar="X2",
                   help="initial x2 of each particle's centre, in R (one per particle)")
    g.add_argument("--shape", metavar="{ellipse,circle}", help="initial shape")
    g.add_argument("--N", type=_number, help="nodes per particle (even, >= 16)")
    g.add_argument("--scheme", metavar="{implicit,paper}",
                   help="time scheme: ours (semi-implicit, adaptive, second order) or the paper's")
    g.add_argument("--dt", type=_step, metavar="DT|none",
                   help="fixed time step in τc; none = adaptive")
    g.add_argument("--dt-min", dest="dt_min", type=_number, help="smallest adaptive step, τc")
    g.add_argument("--dt-max", dest="dt_max", type=_number, help="largest adaptive step, τc")
    g.add_argument("--tol", type=_number, help="local error tolerance of the adaptive step")
    g.add_argument("--t-end", dest="t_end", type=_number, help="end time in τc")
    g.add_argument("--output-dt", dest="output_dt", type=_number,
                   help="time between output times in τc (steps land on them)")
    g.add_argument("--kernel-tol", dest="kernel_tol", type=_number,
                   help="channel kernel cut-off tolerance")
    g.add_argument("--symmetric", type=_symmetry, metavar="{auto,on,off}",
                   help="mirror symmetry x2 → −x2: enforced (on, half the work), free (off: "
                        "slippers may form) or auto (on when the initial scene has it)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", type=Path, required=True,
                   help="directory for scene.json, history.csv, shapes.npz, checkpoint.npz")
    o.add_argument("--resume", action="store_true",
                   help="continue from DIR's checkpoint (the scene must match DIR's, except "
                        "t_end)")
    o.add_argument("--overwrite", action="store_true",
                   help="start afresh in a DIR that already holds a run")
    o.add_argument("--checkpoint-every", dest="checkpoint_every", type=_seconds, default=60.0,
                   metavar="SECONDS",
                   help="wall time between checkpoints (default: 60; 0 = after every step)")
    o.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    p.set_defaults(_prog=p.prog)
    return p


_EPILOG = """\
files in DIR: scene.json (the scene); history.csv (one row per step: t, delta_x, delta_u,
area_err, perimeter_err, nu_err, dt, tension_min, tension_max, then x1_k, x2_k the centroid of
particle k); shapes.npz (lab-frame contour_k, t, delta_x at the end); checkpoint.npz (to resume).
exit status: 0 done, 2 invalid input, 3 the simulation stopped, 130 interrupted."""


def build_parser(prog: str = "python -m solver") -> argparse.ArgumentParser:
    """The parser of ``python -m solver``: one subcommand, ``run``."""
    parser = argparse.ArgumentParser(prog=prog, description="Headless pairflow runs.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_run_subparser(sub)
    return parser


def add_run_subparser(sub) -> argparse.ArgumentParser:
    """Add the ``run`` subcommand to a ``add_subparsers()`` object."""
    p = sub.add_parser("run", help="run a scene headless, writing its history, shapes and "
                                   "checkpoints",
                       description="Run a scene to t_end without a browser.", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    return add_run_arguments(p)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m solver``; returns the exit status."""
    args = build_parser().parse_args(argv)
    return run(args)


# --- the scene --------------------------------------------------------------------------------


def _scene_from_args(args):
    """The Scene the options describe (base: file, preset, DIR/scene.json on resume, defaults)."""
    from .scene import Scene

    if args.scene is not None:
        try:
            text = Path(args.scene).read_text(encoding="utf-8")
        except OSError as e:
            raise _UsageError(f"cannot read the scene file {args.scene}: {e.strerror}") from None
        base = Scene.from_json(text).to_dict()
    elif args.preset is not None:
        presets = Scene.presets()
        match = {k.lower(): k for k in presets}.get(args.preset.strip().lower())
        if match is None:
            names = ", ".join(repr(k) for k in presets)
            raise _UsageError(f"--preset {args.preset!r} is not a preset; the presets are {names}")
        base = presets[match].to_dict()
    elif args.resume and (Path(args.out) / "scene.json").is_file():
        base = Scene.from_json((Path(args.out) / "scene.json").read_text("utf-8")).to_dict()
    else:
        base = Scene().to_dict()
    given = vars(args)
    for name in _SCENE_OPTIONS:  # absent unless given (argparse.SUPPRESS)
        if name in given:
            base[name] = given[name]
    return Scene.from_dict(base)


def _scene_differences(a: dict, b: dict, ignore=("t_end",)) -> list[str]:
    out = []
    for k in a:
        if k in ignore:
            continue
        if a.get(k) != b.get(k):
            out.append(f"{k} (given {_short(a.get(k))}, in the run {_short(b.get(k))})")
    return out


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


# --- progress ---------------------------------------------------------------------------------


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 10:
        return f"{s:.1f}s"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class _Progress:
    """The progress line on stderr: in place (``\\r``) on a terminal at most 4 times a second,
    else one line every 10 s."""

    def __init__(self, stream, t_end: float, enabled: bool):
        self.stream, self.t_end, self.enabled = stream, t_end, enabled
        try:
            self.tty = bool(stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.every = _PROGRESS_EVERY if self.tty else _PROGRESS_EVERY_LOG
        self.samples: deque = deque()  # (wall, t, steps)
        self.last = -math.inf if self.tty else time.monotonic()
        self.width = 0
        self.steps = 0

    def update(self, t: float, delta_x: float, force: bool = False) -> None:
        self.steps += 1
        now = time.monotonic()
        self.samples.append((now, t, self.steps))
        while len(self.samples) > 2 and now - self.samples[1][0] > _RATE_WINDOW:
            self.samples.popleft()
        if not self.enabled or len(self.samples) < 2 or (not force and
                                                          now - self.last < self.every):
            return
        self.last = now
        w0, t0, s0 = self.samples[0]
        wall = now - w0
        steps_s = (self.steps - s0) / wall if wall > 0 else math.nan
        tau_s = (t - t0) / wall if wall > 0 else math.nan
        eta = (self.t_end - t) / tau_s if tau_s > 0 else math.inf
        line = (f"t = {t:.6g} / {self.t_end:g} τc  {steps_s:.3g} steps/s  "
                f"{tau_s:.3g} τc/s  ETA {_duration(eta)}  ΔX = {delta_x:.6g}")
        if self.tty:
            self.stream.write("\r" + line.ljust(self.width))
            self.width = len(line)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.width:
            self.stream.write("\n")
            self.stream.flush()
            self.width = 0


# --- the run ----------------------------------------------------------------------------------


class _Interrupt:
    """SIGINT sets a flag the run checks between steps; a second one aborts at once."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: Ctrl-C stays a KeyboardInterrupt
            self._old = None
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


class _Runner:
    def __init__(self, sim, out: Path, next_output: int, checkpoint_every: float, progress):
        self.sim, self.out = sim, out
        self.k = next_output
        self.every = checkpoint_every
        self.progress = progress
        self.resume_point = None  # the checkpoint before an off-grid landing on t_end
        self.last_checkpoint = time.monotonic()

    def checkpoint(self, dt=None, rejected=None):
        from . import checkpoint as ck

        if self.resume_point is not None:
            c = self.resume_point
        else:
            c = ck.capture(self.sim, self.k, dt=dt, rejected=rejected)
        self.write_files(c)
        self.last_checkpoint = time.monotonic()

    def write_files(self, c):
        from . import checkpoint as ck

        sim, out = self.sim, self.out
        ck.write_checkpoint(out / ck.CHECKPOINT_FILE, c)
        ck.write_history_csv(out / ck.HISTORY_FILE, sim.history, len(sim.state.curves))
        ck.write_shapes(out / ck.SHAPES_FILE, sim)

    def run(self, interrupt: _Interrupt) -> str:
        """Step to the scene's ``t_end``: ``"done"``, ``"stopped"`` or ``"interrupted"``."""
        from . import checkpoint as ck

        sim = self.sim
        sc = sim.scene
        t_end, odt = sc.t_end, sc.output_dt
        while sim.state.t < t_end - _T_EPS:
            grid = self.k * odt
            target = min(grid, t_end)
            while sim.state.t < target - _T_EPS:
                if interrupt.requested:
                    self.checkpoint()
                    return "interrupted"
                remaining = target - sim.state.t
                shorten = sim.dt > remaining
                if shorten and target != grid and self.resume_point is None:
                    self.resume_point = ck.capture(sim, self.k)
                dt_before, rejected_before = sim.dt, sim.rejected
                ok = sim.step(max_dt=remaining)
                if not ok:
                    # the state is the last good one; dt and the count as before the failed step
                    self.checkpoint(dt=dt_before, rejected=rejected_before)
                    return "stopped"
                self.progress.update(sim.state.t, sim.delta_x())
                if time.monotonic() - self.last_checkpoint >= self.every:
                    self.checkpoint()
            if target == grid:
                self.k += 1
        self.checkpoint()
        return "done"


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``run`` options; returns the exit status (messages on stdout / stderr)."""
    err = sys.stderr
    try:
        return _run(args)
    except _UsageError as e:
        print(f"{_prog(args)}: error: {e}", file=err)
        return EXIT_USAGE


def _prog(args) -> str:
    return getattr(args, "_prog", "pairflow run")


def _run(args) -> int:
    from . import checkpoint as ck
    from .scene import SceneError

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"--out {out} exists and is not a directory")
    try:
        scene = _scene_from_args(args)
    except SceneError as e:
        raise _UsageError(str(e)) from None

    ckpt_path = out / ck.CHECKPOINT_FILE
    ckpt = None
    if args.resume:
        try:
            ckpt = ck.load(ckpt_path)
            from .scene import Scene
            stored = Scene.from_json(ckpt.scene_json)
        except (ck.CheckpointError, SceneError) as e:
            raise _UsageError(f"--resume: {e}") from None
        diff = _scene_differences(scene.to_dict(), stored.to_dict())
        if diff:
            raise _UsageError(
                f"--resume: the scene given differs from the one of the run in {out}: "
                f"{'; '.join(diff)}. Only t_end may change on resume; start a new run in another "
                "--out DIR, or pass --overwrite without --resume to start afresh")
        if ckpt.t > scene.t_end + _T_EPS:
            raise _UsageError(f"--resume: the checkpoint in {out} is at t = {ckpt.t:g}, beyond "
                              f"t_end={scene.t_end!r}: give a larger --t-end")
    elif ckpt_path.exists() and not args.overwrite:
        raise _UsageError(f"{out} already holds a run ({ck.CHECKPOINT_FILE}): pass --resume to "
                          "continue it, --overwrite to start afresh, or another --out DIR")

    from .simulation import Simulation

    try:
        sim = Simulation(scene)
    except (SceneError, NotImplementedError, ValueError) as e:
        raise _UsageError(str(e)) from None
    if ckpt is not None:
        try:
            ck.restore(sim, ckpt)
        except ck.CheckpointError as e:
            raise _UsageError(f"--resume: {e}") from None

    try:
        out.mkdir(parents=True, exist_ok=True)
        ck.write_scene(out / ck.SCENE_FILE, scene)
    except OSError as e:
        raise _UsageError(f"cannot write into --out {out}: {e.strerror}") from None

    progress = _Progress(sys.stderr, scene.t_end, enabled=not args.quiet)
    runner = _Runner(sim, out, ckpt.next_output if ckpt is not None else 1,
                     args.checkpoint_every, progress)
    if ckpt is None:  # the initial state at once: no stale files of an overwritten run remain
        runner.checkpoint()
    with _Interrupt() as interrupt:
        try:
            status = runner.run(interrupt)
        finally:
            progress.close()

    _summary(sim)
    if status == "stopped":
        s = sim.stopped
        print(f"{_prog(args)}: stopped: {s.reason} at t = {s.t:.6g} τc: {s.detail}. {s.hint}",
              file=sys.stderr)
        print(f"everything up to t = {sim.state.t:.6g} is written to {out}", file=sys.stderr)
        return EXIT_STOPPED
    if status == "interrupted":
        print(f"{_prog(args)}: interrupted at t = {sim.state.t:.6g} τc; continue with --resume "
              f"--out {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _summary(sim) -> None:
    h = sim.history
    area = h.rows[-1][h.COLUMNS.index("area_err")] if h.rows else math.nan
    per = h.rows[-1][h.COLUMNS.index("perimeter_err")] if h.rows else math.nan
    print(f"t = {sim.state.t:.10g} τc  final ΔX = {sim.delta_x():.12g} R  "
          f"area error {area:.3e}  perimeter error {per:.3e}", flush=True)
