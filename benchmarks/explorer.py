"""The explorer as a user sees it: frames per second reaching the browser and τc per wall second of
the default scene, measured in Debian's chromium through Playwright, plus a screenshot.

    python benchmarks/explorer.py [--seconds 20] [--out benchmarks/results/explorer.json]

Starts ``python -m pairflow serve`` (the README's server) on a free port, opens the page, lets the
default scene run for ``--seconds``, and samples the page's Bokeh document every 0.25 s: the
simulated time shown and the number of frames (contour updates) received. The browser renders on
the same 2 cores as the solver, so the figures are a lower bound for a user whose browser runs on
another machine. Writes the JSON and ``explorer.png`` beside it.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# per frame the worker replaces the contour source's data: count the distinct contour arrays
PROBE = """
() => {
  const docs = window.Bokeh && window.Bokeh.documents;
  if (!docs || !docs.length) return null;
  const col = (s, n) => (s.data instanceof Map ? s.data.get(n) : s.data[n]);
  let t = null, xs = null, ys = null;
  for (const m of docs[0].all_models) {
    if (m.constructor.__name__ !== "ColumnDataSource") continue;
    const tt = col(m, "t");
    if (tt && col(m, "nu_err") && tt.length) t = tt[tt.length - 1];
    const x = col(m, "xs"), y = col(m, "ys");
    if (x && y && col(m, "color") && x.length) { xs = x; ys = y; }
  }
  const sum = (a) => Array.from(a).reduce((p, q) => p + q, 0);
  const sig = xs ? xs.map(sum).concat(ys.map(sum)).join(",") : null;
  return {t: t, sig: sig};
}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "explorer.json"))
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    load_start = os.getloadavg()
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pairflow", "serve", "--port", str(port),
                             "--address", "127.0.0.1"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}/"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/liveness", timeout=2)
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise SystemExit("the server did not start") from None
                time.sleep(0.2)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=[
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run",
                "--disable-quic"])
            page = browser.new_page(viewport={"width": 1500, "height": 1000})
            t_open = time.perf_counter()
            page.goto(url)
            page.wait_for_function(f"() => {{ const s = ({PROBE})(); return s && s.t > 0; }}",
                                   timeout=60_000)
            t_first = time.perf_counter() - t_open
            samples, frames, last = [], 0, None
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < args.seconds:
                s = page.evaluate(PROBE)
                if s and s["sig"] != last:
                    frames += 1
                    last = s["sig"]
                samples.append((time.perf_counter() - t0, s["t"] if s else None))
                time.sleep(0.05)
            wall = time.perf_counter() - t0
            shot = Path(args.out).with_suffix(".png")
            shot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shot), full_page=True)
            browser.close()
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    ts = [t for _, t in samples if t is not None]
    result = {
        "seconds_to_first_data": t_first, "window_s": wall, "frames_seen": frames,
        "frames_per_second": frames / wall,
        "tau_per_second": (ts[-1] - ts[0]) / wall if len(ts) > 1 else None,
        "t_start": ts[0] if ts else None, "t_end": ts[-1] if ts else None,
        "note": "sampled every 0.05 s, so frames above ~20/s are undercounted; browser and solver "
                "share this machine's 2 cores, which other computations also shared during the "
                "run (load_average: 1-minute load at the start and the end)",
        "load_average": [load_start[0], os.getloadavg()[0]],
        "blas_env": {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
                     if k in os.environ},
        "screenshot": Path(args.out).with_suffix(".png").name,
    }
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"first data after {t_first:.1f} s; {result['frames_per_second']:.1f} frames/s, "
          f"{result['tau_per_second']:.2f} τc per wall second over {wall:.0f} s "
          f"(t = {result['t_start']:.1f} → {result['t_end']:.1f} τc); wrote {args.out}")


if __name__ == "__main__":
    main()
