"""The ``pairflow`` command line (also ``python -m pairflow``), all of its parsing in this package:
``pairflow serve`` starts the explorer (:mod:`pairflow.app.explorer`; its options here),
``pairflow run`` runs a scene headless (:mod:`pairflow.app.run_cli` over
:mod:`pairflow.solver.headless`), ``pairflow sweep`` runs many on Dask
(:mod:`pairflow.app.sweep_cli` over :mod:`pairflow.solver.sweep`). Both long commands show
:class:`pairflow.app.progress.Progress` on stderr."""
from __future__ import annotations

import argparse
import gc
import os
import signal
import sys
from collections.abc import Sequence

from pairflow.app import run_cli, sweep_cli


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pairflow`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="pairflow",
        description="Soft particles pairing in Poiseuille flow between two walls.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve = sub.add_parser("serve", help="serve the explorer in the browser")
    serve.add_argument("--port", type=int, default=5006, help="port to listen on (default: 5006)")
    serve.add_argument(
        "--address", default="localhost", help="address to listen on (default: localhost)"
    )
    serve.add_argument(
        "--allow-websocket-origin",
        action="append",
        default=None,
        metavar="HOST[:PORT]",
        dest="origins",
        help="host the browser may connect from (repeatable; default: localhost:PORT and "
        "127.0.0.1:PORT)",
    )
    serve.add_argument(
        "--max-running",
        type=_positive_int,
        default=None,
        metavar="N",
        help="simulations allowed to run at once on this host; more sessions wait, shown as "
        "'queued' (default: the number of cores)",
    )
    from pairflow.app.explorer.limits import MAX_TAB_NODES

    serve.add_argument(
        "--max-nodes",
        type=_positive_int,
        default=MAX_TAB_NODES,
        metavar="NODES",
        help="boundary nodes (N x particles) one browser tab may simulate; larger scenes are "
        f"refused with an estimate of their memory per step (default: {MAX_TAB_NODES})",
    )
    serve.add_argument(
        "--sign-sessions",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="accept only session ids this server signed, so that no one can attach to another "
        "user's tab by its id; the key is $BOKEH_SECRET_KEY, or generated at start "
        "(default: --sign-sessions; --no-sign-sessions only on loopback)",
    )
    serve.add_argument(
        "--prefix",
        default="",
        metavar="PATH",
        help="serve under this URL path, e.g. /lab/pairflow, for a reverse proxy that forwards "
        "it unchanged (default: the root)",
    )
    serve.add_argument(
        "--use-xheaders",
        action="store_true",
        help="trust a reverse proxy's X-Forwarded-* headers (client address and scheme)",
    )
    serve.add_argument(
        "--show",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="open a browser tab once the server runs (default: --no-show)",
    )

    from pairflow.solver.particles import KINDS  # the one list of particle kinds

    run_cli.add_run_subparser(sub, tuple(KINDS))
    sweep_cli.add_sweep_subparser(sub, tuple(KINDS))
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


SERVER_ALLOCATOR = "malloc"
"""The ``PYTHONMALLOC`` that ``pairflow serve`` runs with unless one is set (on Linux): the C
library's allocator for Python's small objects as well. With Python's own (``pymalloc``) a
closed tab's objects leave its 1 MiB arenas pinned by the few long-lived objects among them,
and no trim gives them back: ``benchmarks/load.py`` (30 sessions, 2026-12-25) ended 130 MB
over its baseline after the last tab closed (445 against 315 MB) with ``pymalloc``, and 26 MB
over it (278 against 252) with ``malloc``, whose freed pages ``malloc_trim`` returns
(``hosting.release_memory``); peak RSS, ``/liveness`` and first frames alike in both runs, and
a W = 6 pair's steps as fast within the machine's noise. ``PYTHONMALLOC=pymalloc`` keeps
Python's."""


def _exec_with_server_allocator() -> None:
    """Run this command again in place (same process, same arguments) with
    ``PYTHONMALLOC=SERVER_ALLOCATOR``: the allocator is chosen when the interpreter starts, so
    only a new interpreter can take it. Nothing happens if ``PYTHONMALLOC`` is set (also in the
    process this starts) or off Linux. Called before anything heavy is imported, which the new
    interpreter would only import again."""
    if (os.environ.get("PYTHONMALLOC") or not sys.platform.startswith("linux")
            or not sys.executable):
        return
    env = dict(os.environ, PYTHONMALLOC=SERVER_ALLOCATOR)
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        # the interpreter's own arguments (its flags, the script or ``-m pairflow``): the same
        # ``sys.path`` as now (``-m`` would put the working directory first, and a ``panel.py``
        # there would shadow Panel)
        os.execve(sys.executable, sys.orig_argv, env)
    except OSError as exc:  # serve as we are: the allocator only changes the RSS after close
        print(f"pairflow: could not restart with PYTHONMALLOC={SERVER_ALLOCATOR} ({exc}); "
              "serving with Python's allocator", file=sys.stderr)


def _term_as_interrupt(signum, frame) -> None:
    """SIGTERM does what Ctrl-C does at that moment: ``pn.serve`` installs a SIGINT handler
    that stops the loop (a KeyboardInterrupt raised here instead ended the process by SIGINT,
    status −2)."""
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:
        raise KeyboardInterrupt


def serve(hosting, show: bool = False) -> None:
    """Serve the explorer (:func:`app.explorer.create_app`) with ``hosting``'s options
    (:class:`app.explorer.hosting.Hosting`) until interrupted (``/liveness`` for health
    checks)."""
    # Imported here so that parsing (and ``--help``) stays fast and needs no compiled kernels.
    import panel as pn
    from tornado.ioloop import IOLoop

    from pairflow.app.explorer import create_app
    from pairflow.app.explorer.hosting import quiet_closed_connections
    from pairflow.app.explorer.limits import LIMITS
    from pairflow.app.explorer.slots import SLOTS
    from pairflow.app.explorer.worker import warm_up

    SLOTS.configure(hosting.max_running)
    LIMITS.configure(hosting.max_nodes)
    warm_up()  # load the compiled kernels now, not in the first visitor's session
    # start-up's objects (modules, kernels, Bokeh and Panel models: most of the heap) leave the
    # collector's generations: every full collection, which stops all threads, skips them
    gc.freeze()
    loop = IOLoop.current()
    quiet_closed_connections(loop.asyncio_loop)  # type: ignore[attr-defined]
    # SIGTERM (``docker stop``) stops the server as Ctrl-C does, exit status 0: as a container's
    # PID 1 the default action would be ignored, and Docker would kill it 10 s later
    previous = signal.signal(signal.SIGTERM, _term_as_interrupt)
    try:
        pn.serve({"/": create_app}, show=show, loop=loop, **hosting.serve_kwargs())
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pairflow`` console script; returns the exit status."""
    if argv is None and sys.argv[1:2] == ["serve"]:
        # the command line itself (not a call from Python, the tests'), before the parser:
        # building it imports the solver (`pairflow serve --help` took 3.2–3.4 s, importing this
        # module 0.1 s), which the new interpreter would repeat: restarting after it made the
        # first /liveness 1.2–2.3 s later than a server started with PYTHONMALLOC set
        _exec_with_server_allocator()
    args = build_parser().parse_args(argv)
    if args.command == "serve":
        from pairflow.app.explorer.hosting import Hosting, HostingError

        try:
            hosting = Hosting(port=args.port, address=args.address,
                              origins=tuple(args.origins) if args.origins else None,
                              max_running=args.max_running, sign_sessions=args.sign_sessions,
                              max_nodes=args.max_nodes, prefix=args.prefix,
                              use_xheaders=args.use_xheaders)
        except HostingError as e:
            build_parser().error(str(e))
        serve(hosting, args.show)
    elif args.command == "run":
        return run_cli.run(args)
    elif args.command == "sweep":
        return sweep_cli.main(args)
    return 0
