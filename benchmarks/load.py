"""Load test of the explorer as a lab hosts it: many browser sessions on one ``pairflow serve``.

    python benchmarks/load.py [--sessions 30] [--minutes 5] [--max-running 2] [--rounds 1]
                              [--out benchmarks/results/load.json]

Starts ``python -m pairflow serve --max-running 2`` (the README's server, a subprocess, so that its
memory and threads are its own), then drives ``--sessions`` users at once, each a Playwright
context of one Debian chromium: open the page, wait for its first frame, then at random reload,
upload a bad file (and wait for the page's refusal), idle, or close the tab and open a new one,
until ``--minutes`` have passed. Every 2 s it asks ``/liveness`` (the time of the answer) and
reads the server's RSS and thread count from ``/proc``. After the last tab closes it waits for
the sessions to expire and records threads and RSS against the baseline taken before the first
tab. Server errors are the server log's ERROR lines and tracebacks. Writes the JSON (keys
``sessions``, ``server_errors``, ``liveness_max_s``, ``rss_mb``, ``threads``, ``first_frame_s``,
``after_close``; with ``--rounds``, ``rounds``: each round's RSS and threads after its
settling) and a PNG of RSS and threads over time beside it.

The browser runs on the same 2 cores as the server, at a lower priority (``--browser-nice 15``):
a lab's users have their browsers on their own machines. The first-frame times still include
the rendering of the page in a browser that shares the server's cores, an upper bound; so do
``file_input_s``, the waits of the uploading users for the page's file input (a JavaScript
component rendered after the figures).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from explorer import free_port  # noqa: E402  (the explorer benchmark's, the same server)

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic", "--disable-dev-shm-usage"]
FIRST_FRAME_JS = """
() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || !docs.length) return false;
  const col = (s, n) => (s.data instanceof Map ? s.data.get(n) : s.data[n]);
  for (const m of docs[0].all_models)
    if (m.constructor.__name__ === "ColumnDataSource" && col(m, "color") && col(m, "xs")
        && col(m, "xs").length === 2) return true;
  return false;
}
"""
BAD_FILES = {
    "unknown-key.json": '{"W": 8, "nonsense": 1}',
    "digits.json": '{"N": ' + "9" * 5000 + "}",
    "deep.json": "[" * 20000 + "]" * 20000,
    "not-json.json": "W = 8",
    "too-many-nodes.json": '{"N": 4096, "n_particles": 32}',
}
REFUSALS = {
    "unknown-key.json": "nonsense",
    "digits.json": "cannot be read",
    "deep.json": "nested too deeply",
    "not-json.json": "does not parse",
    "too-many-nodes.json": "beyond this server",
}
"""What the page's "Not applied — …" message says for each bad file: a user waits for the
message of the file just chosen, not any message (the last upload's stays on the page). A user
never picks the same file twice in a row, whose message would be the one already shown."""
ERROR_LINE = re.compile(r"\bERROR\b|Traceback \(most recent call last\)")


def proc_status(pid: int) -> tuple[float, int]:
    """(RSS in MB, threads) of process ``pid``."""
    rss, threads = 0.0, 0
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1]) / 1024.0
        elif line.startswith("Threads:"):
            threads = int(line.split()[1])
    return rss, threads


def liveness_seconds(url: str) -> float:
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            r.read()
    except Exception:
        return float("inf")
    return time.perf_counter() - t0


GC_PROBE = """
import gc, os, time
_log = open(os.environ["PAIRFLOW_GC_LOG"], "a", buffering=1)
_start = [0.0]
def _probe(phase, info):
    if phase == "start":
        _start[0] = time.monotonic()
        return
    pause = time.monotonic() - _start[0]
    if info["generation"] == 2 or pause > 0.01:
        _log.write(f"{_start[0]:.4f} {info['generation']} {pause:.4f} {info['collected']}\\n")
gc.callbacks.append(_probe)
"""
"""Loaded into the server before pairflow (``start_server``'s ``gc_log``): every full collection
and every other one over 10 ms, as (monotonic start, generation, pause s, objects collected).
The monotonic clock is the machine's, so the pauses line up with ``liveness_s``."""
SLOW_CALLBACK_S = 0.1
"""With ``--diagnose``, asyncio's debug mode logs each event-loop callback that runs longer
(asyncio's own default ``slow_callback_duration``)."""


def start_server(port: int, max_running: int, log_path: Path,
                 pythonpath: str | None = None, gc_log: Path | None = None,
                 diagnose: bool = False) -> subprocess.Popen:
    """``python -m pairflow serve`` on ``port`` (loopback) with ``--max-running``, its output
    in ``log_path``; ``pythonpath`` serves the pairflow found there instead of the installed
    one; ``gc_log``: the server's collections written there (``GC_PROBE``); ``diagnose``:
    asyncio's debug mode, which logs the event loop's slow callbacks by name."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    serve = ["serve", "--port", str(port), "--address", "127.0.0.1",
             "--max-running", str(max_running)]
    command = [sys.executable, "-m", "pairflow", *serve]
    if gc_log is not None or diagnose:
        probe = ""
        if gc_log is not None:
            env["PAIRFLOW_GC_LOG"] = str(gc_log)
            probe = GC_PROBE
        if diagnose:
            env["PYTHONASYNCIODEBUG"] = "1"  # its slow_callback_duration is SLOW_CALLBACK_S
        command = [sys.executable, "-c",
                   probe + "import runpy, sys\n"
                   f"sys.argv = ['pairflow', *{serve!r}]\n"
                   "runpy.run_module('pairflow', run_name='__main__', alter_sys=True)\n"]
    with open(log_path, "w") as fh:
        return subprocess.Popen(command, stdout=fh, stderr=subprocess.STDOUT, env=env)


def gc_summary(path: Path, t_origin: float) -> dict:
    """The server's collections under load (from the first tab on) from ``GC_PROBE``'s log:
    counts, the longest and total pauses, and every pause over 0.1 s as ``[t (s, on
    liveness_s's clock), generation, pause]``; the start-up's (imports, kernels) apart."""
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:  # the last line may be cut short by the server's termination
                t, gen, pause, _ = line.split()
                rows.append((float(t) - t_origin, int(gen), float(pause)))
            except ValueError:
                continue
    start_up = [r for r in rows if r[0] < 0]
    rows = [r for r in rows if r[0] >= 0]
    full = [r for r in rows if r[1] == 2]
    return {"start_up": {"collections": len(start_up),
                         "pause_max_s": max((r[2] for r in start_up), default=None)},
            "full_collections": len(full),
            "full_pause_max_s": max((r[2] for r in full), default=None),
            "full_pause_total_s": round(sum(r[2] for r in full), 3),
            "pause_max_s": max((r[2] for r in rows), default=None),
            "pauses_over_0.1s": [[round(t, 2), g, p] for t, g, p in rows if p > 0.1]}


def wait_until_serving(proc: subprocess.Popen, base: str, log_path: Path,
                       timeout: float = 300.0) -> None:
    """Until ``base``'s ``/liveness`` answers; exits with the log's end if the server dies or
    ``timeout`` passes (a first start compiles Numba's kernels)."""
    t0 = time.monotonic()
    while liveness_seconds(f"{base}/liveness") == float("inf"):
        if proc.poll() is not None or time.monotonic() - t0 > timeout:
            raise SystemExit(f"the server did not start: {log_path.read_text()[-2000:]}")
        time.sleep(0.5)


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


async def user(browser, url: str, deadline: float, rng: random.Random, files: dict[str, Path],
               log: dict) -> None:
    """One user until ``deadline``: open, wait for the first frame, then act at random."""
    while time.monotonic() < deadline:
        context = await browser.new_context(viewport={"width": 1280, "height": 800})
        page = await context.new_page()
        page.on("pageerror", lambda e: log["page_errors"].append(str(e)))
        try:
            t0 = time.perf_counter()
            await page.goto(url, timeout=120_000)
            await page.wait_for_function(FIRST_FRAME_JS, timeout=120_000)
            log["first_frame_s"].append(time.perf_counter() - t0)
            log["opened"] += 1
            last = ""  # a fresh page shows no refusal yet
            while time.monotonic() < deadline:
                action = rng.choice(["reload", "upload", "idle", "idle", "close"])
                log["actions"][action] = log["actions"].get(action, 0) + 1
                if action == "reload":
                    t0 = time.perf_counter()
                    await page.reload(timeout=120_000)
                    await page.wait_for_function(FIRST_FRAME_JS, timeout=120_000)
                    log["first_frame_s"].append(time.perf_counter() - t0)
                    last = ""
                elif action == "upload":
                    name = rng.choice(sorted(set(files) - {last}))
                    last = name
                    # the file input is a JavaScript component that a browser starved on the
                    # server's cores renders well after the figures (0.3 s after them on an
                    # idle machine): it gets the first frame's wait, and the wait is recorded
                    t0 = time.perf_counter()
                    box = page.locator("input[type=file]")
                    try:
                        await box.wait_for(state="attached", timeout=120_000)
                    finally:  # a wait that timed out is counted too, at its length
                        log["file_input_s"].append(time.perf_counter() - t0)
                    await box.set_input_files(str(files[name]), timeout=120_000)
                    await page.get_by_text("Not applied").filter(
                        has_text=REFUSALS[name]).first.wait_for(timeout=60_000)
                elif action == "idle":
                    await asyncio.sleep(rng.uniform(2.0, 10.0))
                else:
                    break
        except Exception as e:  # a user's failure is a finding, not the end of the test
            log["user_failures"].append(f"{type(e).__name__}: {str(e).splitlines()[0][:200]}")
        finally:
            await context.close()


async def sampler(pid: int, live: str, t_start: float, stop: asyncio.Event, log: dict) -> None:
    while not stop.is_set():
        rss, threads = proc_status(pid)
        lv = await asyncio.to_thread(liveness_seconds, live)
        t = round(time.monotonic() - t_start, 2)
        log["rss_mb"].append([t, round(rss, 1)])
        log["threads"].append([t, threads])
        log["liveness_s"].append([t, round(lv, 4)])
        try:
            await asyncio.wait_for(stop.wait(), timeout=2.0)
        except TimeoutError:
            pass


def niced_chromium(work: Path, nice: int) -> str:
    """A launcher that starts Debian's chromium at ``nice`` (its renderers inherit it)."""
    path = work / "chromium-niced"
    path.write_text(f'#!/bin/sh\nexec nice -n {nice} {CHROMIUM} "$@"\n')
    path.chmod(0o755)
    return str(path)


async def drive(args, url: str, live: str, pid: int, files: dict[str, Path], log: dict,
                chromium: str) -> None:
    from playwright.async_api import async_playwright

    rng = random.Random(args.seed + len(log["rounds"]))
    t_round = time.monotonic()
    t_start = log.setdefault("t_origin", t_round)  # the time series run on across rounds
    deadline = t_round + 60.0 * args.minutes
    stop = asyncio.Event()
    sample = asyncio.create_task(sampler(pid, live, t_start, stop, log))
    async with async_playwright() as pw:
        browser = await pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        users = []
        for _ in range(args.sessions):  # staggered arrivals over the first 30 s
            users.append(asyncio.create_task(
                user(browser, url, deadline, random.Random(rng.random()), files, log)))
            await asyncio.sleep(30.0 / args.sessions)
        await asyncio.gather(*users)
        await browser.close()
    closed = round(time.monotonic() - t_start, 2)
    # the sessions expire (60 s without a connection, checked every 15 s), then their memory
    # is trimmed: the sampler keeps recording meanwhile
    await asyncio.sleep(args.settle)
    stop.set()
    await sample
    rss, threads = proc_status(pid)
    log["rounds"].append({"closed_at_s": closed, "rss_mb": round(rss, 1), "threads": threads,
                          "peak_rss_mb": max(p[1] for p in log["rss_mb"])})


def plot(out: Path, log: dict) -> None:
    """RSS and threads over time, as a PNG beside the JSON (Bokeh, through chromium)."""
    from bokeh.models import LinearAxis, Range1d, Span
    from bokeh.plotting import figure
    from work_precision import save_page

    t = [p[0] for p in log["rss_mb"]]
    f = figure(width=900, height=380, title="pairflow serve under load: RSS and threads",
               x_axis_label="time (s)", y_axis_label="RSS (MB)")
    f.line(t, [p[1] for p in log["rss_mb"]], color="#1f4e8c", line_width=2, legend_label="RSS")
    threads = [p[1] for p in log["threads"]]
    f.extra_y_ranges = {"threads": Range1d(0, max(threads) * 1.1 + 1)}
    f.add_layout(LinearAxis(y_range_name="threads", axis_label="threads"), "right")
    f.line(t, threads, color="#b03a2e", line_width=2, y_range_name="threads",
           legend_label="threads")
    for r in log["rounds"]:
        f.add_layout(Span(location=r["closed_at_s"], dimension="height", line_dash="dashed"))
    f.legend.location = "top_left"
    save_page(f, "pairflow load", out.with_suffix(".html"), out.with_suffix(".png"), 920, 400)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=30)
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--max-running", type=int, default=2)
    ap.add_argument("--settle", type=float, default=90.0,
                    help="seconds to wait after the last tab (sessions expire after 60 s "
                    "without a connection, checked every 15 s)")
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=1,
                    help="run the load this many times on the same server, each followed by "
                         "--settle: whether the RSS after close grows from round to round")
    ap.add_argument("--browser-nice", type=int, default=15,
                    help="nice value of the browser (0: as the server); its 30 pages otherwise "
                    "take the cores a lab's server has to itself, the users' browsers running on "
                    "their own machines")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "load.json")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--diagnose", action="store_true",
                    help="asyncio's debug mode in the server: its log then names each event-loop "
                    f"callback that took over {SLOW_CALLBACK_S} s (the debug mode costs some "
                    "speed: for finding what stalls /liveness, not for the record)")
    args = ap.parse_args(argv)

    port = free_port()
    work = Path(tempfile.mkdtemp(prefix="pairflow-load-"))
    files = {}
    for name, text in BAD_FILES.items():
        files[name] = work / name
        files[name].write_text(text)
    server_log = work / "server.log"
    gc_log = work / "gc.log"
    proc = start_server(port, args.max_running, server_log, gc_log=gc_log,
                        diagnose=args.diagnose)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_until_serving(proc, base, server_log)
        time.sleep(2.0)
        rss0, threads0 = proc_status(proc.pid)
        log: dict = {"baseline": {"threads": threads0, "rss_mb": round(rss0, 1)},
                     "first_frame_s": [], "file_input_s": [], "opened": 0, "actions": {},
                     "user_failures": [],
                     "page_errors": [], "rss_mb": [], "threads": [], "liveness_s": [],
                     "rounds": []}
        chromium = niced_chromium(work, args.browser_nice) if args.browser_nice else CHROMIUM
        for _ in range(args.rounds):
            asyncio.run(drive(args, f"{base}/", f"{base}/liveness", proc.pid, files, log,
                              chromium))
        rss1, threads1 = proc_status(proc.pid)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
    text = server_log.read_text(errors="replace")
    errors = [line for line in text.splitlines() if ERROR_LINE.search(line)]
    ff = log["first_frame_s"]
    liveness = [p[1] for p in log["liveness_s"]]
    result = {
        "sessions": args.sessions,
        "minutes": args.minutes,
        "max_running": args.max_running,
        "tabs_opened": log["opened"],
        "actions": log["actions"],
        "server_errors": errors[:50],
        "server_error_count": len(errors),
        "failed_sending_lines": text.count("Failed sending message"),
        "lost_connection_lines": text.count("lost its connection"),
        "user_failures": log["user_failures"][:50],
        "page_errors": log["page_errors"][:50],
        "liveness_max_s": max(liveness) if liveness else None,
        "liveness_median_s": percentile(liveness, 0.5),
        "first_frame_s": {"median": percentile(ff, 0.5), "p95": percentile(ff, 0.95),
                          "max": max(ff) if ff else None, "count": len(ff)},
        "file_input_s": {"median": percentile(log["file_input_s"], 0.5),
                         "p95": percentile(log["file_input_s"], 0.95),
                         "max": max(log["file_input_s"], default=None),
                         "count": len(log["file_input_s"])},
        "rss_mb": log["rss_mb"],
        "threads": log["threads"],
        "liveness_s": log["liveness_s"],
        "peak_rss_mb": max((p[1] for p in log["rss_mb"]), default=None),
        "after_close": {"threads": threads1, "rss_mb": round(rss1, 1),
                        "baseline_threads": log["baseline"]["threads"],
                        "baseline_rss_mb": log["baseline"]["rss_mb"],
                        "closed_at_s": log["rounds"][-1]["closed_at_s"]},
        "rounds": log["rounds"],
        "gc": gc_summary(gc_log, log["t_origin"]),
        "slow_callbacks": [line for line in text.splitlines() if "Executing" in line][:100],
        "diagnose": args.diagnose,
        "machine": {"cpus": os.cpu_count(), "load_before": os.getloadavg(),
                    "browser_nice": args.browser_nice},
        "command": " ".join(["python", "benchmarks/load.py", *(argv or sys.argv[1:])]),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    if not args.no_plot:
        plot(args.out, log)
    print(f"{args.sessions} sessions, {log['opened']} tabs opened in {args.minutes:g} min: "
          f"{len(errors)} server errors, {len(log['user_failures'])} user failures, liveness max "
          f"{result['liveness_max_s']:.3g} s, first frame median "
          f"{result['first_frame_s']['median']} s (p95 {result['first_frame_s']['p95']}), "
          f"peak RSS {result['peak_rss_mb']} MB; after close threads {threads1} (baseline "
          f"{threads0}), RSS {rss1:.0f} MB (baseline {rss0:.0f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
