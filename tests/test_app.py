"""The ``pairflow`` command (app.cli): its options, and ``python -m pairflow serve`` answering in
a subprocess. The explorer that ``pairflow serve`` shows is tested in test_explorer.py."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import panel as pn
import pytest
from conftest import assert_subprocess_serves

from pairflow.app import cli

ROOT = Path(__file__).resolve().parents[1]


# --- the command line ------------------------------------------------------------------------


def test_serve_rejects_an_unknown_option(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--no-such-option"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --no-such-option" in capsys.readouterr().err


def test_a_command_is_required(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2
    assert "required" in capsys.readouterr().err


def test_serve_defaults_and_options(monkeypatch):
    import os

    from pairflow.app.explorer import create_app as explorer
    from pairflow.app.explorer.slots import SLOTS

    calls = []
    monkeypatch.setattr(pn, "serve", lambda panels, **kw: calls.append((panels, kw)))
    monkeypatch.setattr(SLOTS, "limit", SLOTS.limit)  # restored after the test
    assert cli.main(["serve"]) == 0
    panels, kw = calls[-1]
    assert panels == {"/": explorer}
    assert SLOTS.limit == (os.cpu_count() or 1)
    assert kw["port"] == 5006 and kw["address"] == "localhost"
    assert kw["show"] is False and kw["liveness"] is True
    assert kw["websocket_origin"] == ["localhost:5006", "127.0.0.1:5006"]

    cli.main(["serve", "--port", "8000", "--address", "0.0.0.0", "--show",
              "--allow-websocket-origin", "a.example:80", "--allow-websocket-origin", "b:1"])
    _, kw = calls[-1]
    assert kw["port"] == 8000 and kw["address"] == "0.0.0.0" and kw["show"] is True
    assert kw["websocket_origin"] == ["a.example:80", "b:1"]

    cli.main(["serve", "--max-running", "3"])
    assert SLOTS.limit == 3
    assert "prefix" not in kw and "use_xheaders" not in kw
    cli.main(["serve", "--prefix", "/lab/pairflow/", "--use-xheaders"])
    _, kw = calls[-1]
    assert kw["prefix"] == "/lab/pairflow" and kw["use_xheaders"] is True
    assert [p[0] for p in kw["extra_patterns"]] == [r"/favicon.ico"]  # under the prefix


@pytest.mark.parametrize("prefix", ["lab", "/lab pairflow", "/lab/../x", "/lab?x=1"])
def test_serve_refuses_a_prefix_that_is_not_a_path(prefix, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--prefix", prefix])
    assert exc.value.code == 2
    assert f"--prefix {prefix!r} must be a URL path such as /lab/pairflow" in (
        capsys.readouterr().err)


def test_serve_signs_sessions_and_bounds_messages_and_tabs(monkeypatch, capsys):
    """Sessions are signed by default (a key generated at start, or $BOKEH_SECRET_KEY), on
    loopback and beyond; unsigned only on loopback; the message cap sits above the upload cap;
    --max-nodes sets the per-tab limit."""
    from pairflow.app.explorer.hosting import MAX_MESSAGE_BYTES, MAX_UPLOAD_BYTES
    from pairflow.app.explorer.limits import LIMITS
    from pairflow.app.explorer.slots import SLOTS

    calls = []
    monkeypatch.setattr(pn, "serve", lambda panels, **kw: calls.append(kw))
    monkeypatch.setattr(SLOTS, "limit", SLOTS.limit)
    monkeypatch.setattr(LIMITS, "max_nodes", LIMITS.max_nodes)
    monkeypatch.delenv("BOKEH_SECRET_KEY", raising=False)
    cli.main(["serve"])
    cli.main(["serve", "--address", "0.0.0.0"])
    a, b = calls
    for kw in (a, b):
        assert kw["sign_sessions"] is True and len(kw["secret_key"]) >= 32
    assert a["secret_key"] != b["secret_key"]  # generated at each start
    assert MAX_UPLOAD_BYTES < a["websocket_max_message_size"] == MAX_MESSAGE_BYTES
    monkeypatch.setenv("BOKEH_SECRET_KEY", "k" * 44)
    cli.main(["serve", "--max-nodes", "512"])
    assert calls[-1]["secret_key"] == b"k" * 44 and LIMITS.max_nodes == 512
    cli.main(["serve", "--no-sign-sessions"])
    assert "sign_sessions" not in calls[-1]
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--no-sign-sessions", "--address", "0.0.0.0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--no-sign-sessions with --address 0.0.0.0" in err and "loopback" in err


@pytest.mark.parametrize("value", ["0", "-2", "two"])
def test_serve_refuses_a_bad_max_running(value, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["serve", "--max-running", value])
    assert exc.value.code == 2
    assert "--max-running" in capsys.readouterr().err


@pytest.mark.parametrize("preset", [None, "pymalloc"], ids=["default", "PYTHONMALLOC set"])
def test_python_m_pairflow_serve_answers(free_port, preset):
    """The real command, in a subprocess: /liveness answers and / serves a Bokeh page, from a
    process that runs with the C library's allocator (cli.SERVER_ALLOCATOR: on Linux it starts
    itself again with it, in place), unless the caller chose an allocator."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONMALLOC"}
    if preset:
        env["PYTHONMALLOC"] = preset
    expected = preset or (cli.SERVER_ALLOCATOR if sys.platform.startswith("linux") else None)

    def runs_with_the_allocator(proc):
        environ = Path(f"/proc/{proc.pid}/environ")
        if environ.exists():  # Linux: what the process runs with now, after any exec
            found = dict(v.split("=", 1) for v in environ.read_text().split("\0") if "=" in v)
            assert found.get("PYTHONMALLOC") == expected

    # stopped by SIGTERM (what ``docker stop`` sends), which it handles like Ctrl-C: status 0,
    # where the default action would give -15 (and be ignored as a container's PID 1)
    assert assert_subprocess_serves([sys.executable, "-m", "pairflow", "serve", "--port",
                                     str(free_port), "--address", "127.0.0.1"], free_port,
                                    cwd=ROOT, env=env, check=runs_with_the_allocator) == 0


def test_the_restart_with_the_allocator_runs_this_command_and_a_failed_one_serves_on(
        monkeypatch, capsys):
    calls = []
    monkeypatch.delenv("PYTHONMALLOC", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    argv = [sys.executable, "-X", "faulthandler", "/venv/bin/pairflow", "serve", "--port", "8000"]
    monkeypatch.setattr(sys, "orig_argv", argv)
    monkeypatch.setattr(os, "execve", lambda path, args, env: calls.append((path, args, env)))
    cli._exec_with_server_allocator()
    ((path, args, env),) = calls
    assert path == sys.executable and args == argv  # its flags and script kept
    assert env["PYTHONMALLOC"] == cli.SERVER_ALLOCATOR
    monkeypatch.setenv("PYTHONMALLOC", "debug")
    cli._exec_with_server_allocator()
    assert len(calls) == 1  # the caller's choice: no restart
    monkeypatch.delenv("PYTHONMALLOC")

    def refused(*_):
        raise PermissionError("no exec here")
    monkeypatch.setattr(os, "execve", refused)
    cli._exec_with_server_allocator()  # returns: the caller serves as it is
    assert "could not restart with PYTHONMALLOC=malloc (no exec here)" in capsys.readouterr().err


def test_closed_connections_log_nothing_and_other_errors_still_do(caplog):
    """What a tab closing under load makes Bokeh and Tornado log, and nothing else, is dropped:
    a message sent to a closed websocket, one received on a connection whose session detached,
    and Tornado's unawaited write of a closed stream."""
    import asyncio
    import logging

    from bokeh.server.connection import ServerConnection
    from tornado.websocket import WebSocketClosedError

    from pairflow.app.explorer.hosting import quiet_closed_connections

    loop = asyncio.new_event_loop()
    try:
        quiet_closed_connections(loop)
        seen = []
        loop.default_exception_handler = lambda ctx: seen.append(ctx["exception"])  # type: ignore
        loop.call_exception_handler({"message": "Task exception was never retrieved",
                                     "exception": WebSocketClosedError()})
        loop.call_exception_handler({"message": "boom", "exception": ValueError("real")})
        assert [type(e) for e in seen] == [ValueError]
    finally:
        loop.close()

    detached = ServerConnection.__new__(ServerConnection)
    detached._session = None
    try:
        detached.session  # noqa: B018 - what Bokeh's patch handler does
    except AssertionError:
        import sys
        bokeh_race = sys.exc_info()
    try:
        raise AssertionError("a real failed assertion")
    except AssertionError:
        import sys
        other = sys.exc_info()
    handler_log = logging.getLogger("bokeh.server.protocol_handler")
    # importing distributed (test_sweep's Dask test) sets the bokeh and tornado loggers to
    # ERROR: set their levels here, so that what they drop is the filters' doing
    with caplog.at_level(logging.WARNING), caplog.at_level(logging.WARNING, logger="bokeh"), \
            caplog.at_level(logging.WARNING, logger="tornado"), \
            caplog.at_level(logging.WARNING, logger="tornado.application"):
        logging.getLogger("bokeh.server.views.ws").warning(
            "Failed sending message as connection was closed")
        logging.getLogger("panel.io.document").warning(
            "Failed sending message as connection was closed")
        logging.getLogger("panel.io.document").warning(
            "Failed sending message due to following error: a real one")
        handler_log.error("error handling message", exc_info=bokeh_race)
        handler_log.error("error handling message", exc_info=other)
        logging.getLogger("tornado.application").error("Uncaught exception GET /ws",
                                                       exc_info=bokeh_race)
        logging.getLogger("bokeh.server.views.ws").warning("something else")
    messages = [(r.name, r.getMessage(), bool(r.exc_info)) for r in caplog.records]
    assert messages == [("panel.io.document",
                         "Failed sending message due to following error: a real one", False),
                        ("bokeh.server.protocol_handler", "error handling message", True),
                        ("bokeh.server.views.ws", "something else", False)]
