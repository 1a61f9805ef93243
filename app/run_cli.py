"""``pairflow run``: one scene headless, its options parsed here.

A run builds a :class:`~pairflow.solver.scene.Scene` (defaults, ``--preset NAME`` or
``--scene FILE.json``, then the options given explicitly) and hands it to
:mod:`pairflow.solver.headless`, which steps it to ``t_end`` and writes into ``--out DIR``:
``scene.json``, ``history.csv``, ``shapes.npz`` and, every ``--checkpoint-every`` wall seconds and
at the end, ``checkpoint.npz``. ``--resume`` continues from DIR's checkpoint; a run split in two,
``--t-end t1`` then ``--resume --t-end t2``, gives bit-for-bit the run to ``t2`` (with
``--scheme bdf2``: up to the error of the restarted memory, :mod:`pairflow.solver.headless`).

Exit statuses: 0 done; 2 invalid input (the message names the value and its limit); 3 the
simulation stopped (reason, time and hint on stderr; every file written); 130 interrupted by
Ctrl-C, 143 by SIGTERM (``docker stop``, ``timeout``): the files and a checkpoint to resume from
are written first; a second signal aborts at once. Temporary files that a killed write left
behind are removed at the next start or resume.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pairflow.app.interrupt import Interrupt
from pairflow.app.progress import Progress

__all__ = ["add_run_subparser", "add_run_arguments", "run", "EXIT_OK", "EXIT_USAGE",
           "EXIT_STOPPED", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130
"""After SIGINT; after SIGTERM the status is 143 (128 + the signal, as a shell reports it)."""

# option dest -> Scene field (the order of the help)
_SCENE_OPTIONS = ("kind", "W", "Ca", "nu", "n_particles", "dx0", "x2_offset", "shape", "N",
                  "scheme", "dt", "dt_min", "dt_max", "tol", "t_end", "output_dt", "tau_tens",
                  "kernel_tol", "symmetric")


class _UsageError(Exception):
    """Invalid input: reported as one line, exit status 2."""


# --- parsing ----------------------------------------------------------------------------------


def number_or_text(text: str):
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
    return number_or_text(text)


def _step(text: str):
    if text.strip().lower() in ("none", "adaptive", "auto"):
        return None
    return number_or_text(text)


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


SCHEMES = ("implicit", "bdf2", "paper")
"""``solver.fields.SCHEMES``, spelled out: importing the solver here would cost every command's
``--help`` its start-up (tests/test_run_cli.py checks that the two agree)."""


def add_run_arguments(p: argparse.ArgumentParser, kinds: tuple[str, ...]) -> None:
    """Add the ``run`` options to ``p`` (``kinds``: the particle kinds ``--kind`` accepts)."""
    src = p.add_argument_group("where the scene comes from (default: the Scene's defaults; "
                               "with --resume: DIR/scene.json)")
    x = src.add_mutually_exclusive_group()
    x.add_argument("--preset", metavar="NAME",
                   help="one of Scene.presets() (quote names with spaces: --preset 'W=20')")
    x.add_argument("--scene", metavar="FILE.json", type=Path,
                   help="a scene written by Scene.to_json (or a run's scene.json)")
    g = p.add_argument_group("scene options (override the preset's or the file's values)",
                             argument_default=argparse.SUPPRESS)
    g.add_argument("--kind", choices=kinds, help="particle kind")
    g.add_argument("--W", type=_width, metavar="W|inf",
                   help="channel width in R; inf = unbounded flow")
    g.add_argument("--Ca", type=number_or_text, help="capillary number, > 0")
    g.add_argument("--nu", type=number_or_text, help="reduced area of the initial ellipse, (0, 1]")
    g.add_argument("--n-particles", dest="n_particles", type=number_or_text, metavar="N_PARTICLES",
                   help="number of particles")
    g.add_argument("--dx0", type=number_or_text,
                   help="initial distance between centres along x1, in R")
    g.add_argument("--x2-offset", dest="x2_offset", type=number_or_text, nargs="+", metavar="X2",
                   help="initial x2 of each particle's centre, in R (one per particle)")
    g.add_argument("--shape", metavar="{ellipse,circle}", help="initial shape")
    g.add_argument("--N", type=number_or_text, help="nodes per particle (even, >= 16)")
    g.add_argument("--scheme", metavar="{" + ",".join(SCHEMES) + "}",
                   help="time scheme: ours (semi-implicit, adaptive, second order: step doubling, "
                        "or BDF2 with one operator build per step) or the paper's")
    g.add_argument("--dt", type=_step, metavar="DT|none",
                   help="fixed time step in τc; none = adaptive")
    g.add_argument("--dt-min", dest="dt_min", type=number_or_text,
                   help="smallest adaptive step, τc")
    g.add_argument("--dt-max", dest="dt_max", type=number_or_text, help="largest adaptive step, τc")
    g.add_argument("--tol", type=number_or_text, help="local error tolerance of the adaptive step")
    g.add_argument("--t-end", dest="t_end", type=number_or_text, help="end time in τc")
    g.add_argument("--output-dt", dest="output_dt", type=number_or_text,
                   help="time between output times in τc (steps land on them)")
    g.add_argument("--tau-tens", dest="tau_tens", type=number_or_text,
                   help="the paper scheme's spring time τ_tens in τc (1e-4 to 1e-3 in the paper)")
    g.add_argument("--kernel-tol", dest="kernel_tol", type=number_or_text,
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


_EPILOG = """\
files in DIR: scene.json (the scene); history.csv (one row per step: t, delta_x, delta_u,
area_err, perimeter_err, nu_err, dt, tension_min, tension_max, then x1_k, x2_k the centroid of
particle k); shapes.npz (lab-frame contour_k, t, delta_x at the end); checkpoint.npz (to resume).
exit status: 0 done, 2 invalid input, 3 the simulation stopped, 130 / 143 interrupted
(SIGINT / SIGTERM: a checkpoint is written first)."""


def add_run_subparser(sub, kinds: tuple[str, ...]) -> argparse.ArgumentParser:
    """Add the ``run`` subcommand to an ``add_subparsers()`` object."""
    p = sub.add_parser("run", help="run a scene headless, writing its history, shapes and "
                                   "checkpoints",
                       description="Run a scene to t_end without a browser.", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    add_run_arguments(p, kinds)
    return p


# --- the scene --------------------------------------------------------------------------------


def _scene_from_args(args):
    """The Scene the options describe (base: file, preset, DIR/scene.json on resume, defaults)."""
    from pairflow.solver.scene import Scene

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


# --- the run ----------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    """Run the parsed ``run`` options; returns the exit status (messages on stdout / stderr)."""
    try:
        return _run(args)
    except _UsageError as e:
        print(f"{_prog(args)}: error: {e}", file=sys.stderr)
        return EXIT_USAGE


def _prog(args) -> str:
    return getattr(args, "_prog", "pairflow run")


def _open(args, scene):
    """:func:`headless.open_run` with its refusals said in terms of the options."""
    from pairflow.solver import headless
    from pairflow.solver.checkpoint import CheckpointError
    from pairflow.solver.scene import SceneError

    out = Path(args.out)
    try:
        return headless.open_run(scene, out, resume=args.resume, overwrite=args.overwrite,
                                 checkpoint_every=args.checkpoint_every)
    except headless.RunExists as e:
        raise _UsageError(f"{e}: pass --resume to continue it, --overwrite to start afresh, or "
                          "another --out DIR") from None
    except headless.SceneMismatch as e:
        raise _UsageError(f"--resume: {e}; start a new run in another --out DIR, or pass "
                          "--overwrite without --resume to start afresh") from None
    except headless.CheckpointPastEnd as e:
        raise _UsageError(f"--resume: {e}: give a larger --t-end") from None
    except headless.RunDirError as e:
        raise _UsageError(f"--out {e}") from None
    except CheckpointError as e:
        raise _UsageError(f"--resume: {e}") from None
    except (SceneError, NotImplementedError, ValueError) as e:
        raise _UsageError(str(e)) from None
    except OSError as e:
        raise _UsageError(f"cannot write into --out {out}: {e.strerror}") from None


def _run(args) -> int:
    from pairflow.solver import headless
    from pairflow.solver.scene import SceneError

    try:
        scene = _scene_from_args(args)
    except SceneError as e:
        raise _UsageError(str(e)) from None
    run = _open(args, scene)
    sim = run.sim

    progress = Progress(scene.t_end, "τc", label="t = ", per="steps", quiet=args.quiet)

    def on_step(sim):
        progress.update(sim.state.t, note=f"ΔX = {sim.delta_x():.6g}")

    with Interrupt() as interrupt:
        try:
            status = run.run(on_step, lambda: interrupt.requested)
        finally:
            progress.close()

    _summary(sim)
    out = run.out
    if status == headless.STOPPED:
        s = sim.stopped
        print(f"{_prog(args)}: stopped: {s.reason} at t = {s.t:.6g} τc: {s.detail}. {s.hint}",
              file=sys.stderr)
        print(f"everything up to t = {sim.state.t:.6g} is written to {out}", file=sys.stderr)
        return EXIT_STOPPED
    if status == headless.INTERRUPTED:
        print(f"{_prog(args)}: interrupted ({interrupt.name}) at t = {sim.state.t:.6g} τc; "
              f"continue with --resume --out {out}", file=sys.stderr)
        return interrupt.exit_status
    return EXIT_OK


def _summary(sim) -> None:
    h = sim.history
    area = h.rows[-1][h.COLUMNS.index("area_err")] if h.rows else math.nan
    per = h.rows[-1][h.COLUMNS.index("perimeter_err")] if h.rows else math.nan
    print(f"t = {sim.state.t:.10g} τc  final ΔX = {sim.delta_x():.12g} R  "
          f"area error {area:.3e}  perimeter error {per:.3e}", flush=True)
