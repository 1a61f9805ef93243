"""How long ``/liveness`` waits while new tabs open beside running ones: the event loop's stalls.

    python benchmarks/tab_opening.py [--running 2] [--opening 6] [--rounds 2]
                                     [--against DIR] [--out benchmarks/results/tab_opening.json]

Starts ``python -m pairflow serve --max-running <running>``, opens ``--running`` tabs and waits
for their first frames (their default runs then step on the server's cores), then opens
``--opening`` more tabs one after another, each waiting for its first frame, while ``/liveness``
is asked every 0.25 s. Records each round's longest and 95th-percentile answer and the tabs'
times to their first frame. The browser (one Debian chromium, a context per tab) runs at nice 15,
as in ``benchmarks/load.py``; unlike that test it opens tabs at a pace a classroom does, so the
server, not a saturated browser, decides the figures.

``--against DIR`` serves, in alternate rounds, the pairflow found on ``PYTHONPATH=DIR`` (for
example an older commit's tree) beside this one: the two are then measured side by side in one
run, on the same machine state, and the JSON gives their ratio.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from explorer import free_port  # noqa: E402
from load import (  # noqa: E402
    CHROMIUM_ARGS,
    FIRST_FRAME_JS,
    liveness_seconds,
    niced_chromium,
    percentile,
    proc_status,
    start_server,
    wait_until_serving,
)

POLL_S = 0.25
"""Seconds between two ``/liveness`` requests (each waits for the previous answer)."""


def poll_liveness(url: str, stop: threading.Event, answers: list[float]) -> None:
    while not stop.is_set():
        answers.append(liveness_seconds(url))
        time.sleep(POLL_S)


async def open_tab(browser, url: str, timeout_ms: int) -> tuple[object, float]:
    context = await browser.new_context(viewport={"width": 1280, "height": 800})
    page = await context.new_page()
    t0 = time.perf_counter()
    await page.goto(url, timeout=timeout_ms)
    await page.wait_for_function(FIRST_FRAME_JS, timeout=timeout_ms)
    return context, time.perf_counter() - t0


async def one_round(args, label: str, pythonpath: str | None, work: Path) -> dict:
    from playwright.async_api import async_playwright

    port = free_port()
    log_path = work / f"server-{label}.log"
    proc = start_server(port, args.running, log_path, pythonpath)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_until_serving(proc, base, log_path)
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(executable_path=niced_chromium(work, 15),
                                               args=CHROMIUM_ARGS)
            running = [await open_tab(browser, f"{base}/", 180_000) for _ in range(args.running)]
            answers: list[float] = []
            stop = threading.Event()
            poller = threading.Thread(target=poll_liveness,
                                      args=(f"{base}/liveness", stop, answers))
            poller.start()
            opened = []
            try:
                for _ in range(args.opening):
                    context, seconds = await open_tab(browser, f"{base}/", 180_000)
                    opened.append(seconds)
                    await context.close()
            finally:
                stop.set()
                poller.join()
            for context, _ in running:
                await context.close()
            await browser.close()
        rss, threads = proc_status(proc.pid)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    return {"label": label, "liveness_max_s": round(max(answers), 4),
            "liveness_p95_s": round(percentile(answers, 0.95) or 0.0, 4),
            "liveness_median_s": round(percentile(answers, 0.5) or 0.0, 4),
            "liveness_over_1s": sum(a > 1.0 for a in answers), "samples": len(answers),
            "first_frame_s": [round(s, 2) for s in opened],
            "running_first_frame_s": [round(s, 2) for _, s in running],
            "rss_mb": round(rss, 1), "threads": threads}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--running", type=int, default=2)
    ap.add_argument("--opening", type=int, default=6)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--against", type=Path, default=None,
                    help="a PYTHONPATH directory holding another pairflow, served in alternate "
                         "rounds")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/tab_opening.json")
    args = ap.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="pairflow-tabs-"))
    load_before = list(os.getloadavg())
    variants = [("this", None)]
    if args.against is not None:
        variants.append(("against", str(args.against.resolve())))
    rounds = []
    for r in range(args.rounds):
        for label, path in variants:
            res = asyncio.run(one_round(args, label, path, work))
            res["round"] = r
            rounds.append(res)
            print(f"round {r} {label}: liveness max {res['liveness_max_s']:.2f} s, p95 "
                  f"{res['liveness_p95_s']:.2f} s, {res['liveness_over_1s']} of "
                  f"{res['samples']} over 1 s; first frames {res['first_frame_s']} s",
                  flush=True)
    summary = {}
    for label, _ in variants:
        mine = [r for r in rounds if r["label"] == label]
        summary[label] = {"liveness_max_s": max(r["liveness_max_s"] for r in mine),
                          "liveness_p95_s": max(r["liveness_p95_s"] for r in mine),
                          "first_frame_median_s": statistics.median(
                              [s for r in mine for s in r["first_frame_s"]])}
    out = {"command": "python benchmarks/tab_opening.py " + " ".join(argv or sys.argv[1:]),
           "running": args.running, "opening": args.opening, "rounds": rounds,
           "summary": summary, "machine": {"cpus": os.cpu_count(),
                                           "load_before": load_before}}
    if args.against is not None:
        a, b = summary["against"], summary["this"]
        out["ratio_against_over_this"] = {
            "liveness_max": round(a["liveness_max_s"] / b["liveness_max_s"], 2),
            "liveness_p95": round(a["liveness_p95_s"] / b["liveness_p95_s"], 2)}
        print("against / this:", out["ratio_against_over_this"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
