"""``rtkdr studio`` on a long drive, in Chromium: change-run-look, transfer, cursor step, play (issue 27, point 4).

    .venv/bin/rtkdr simulate urban-canyon -o /tmp/uc --seed 1      # 10.6 min, the issue's drive
    .venv/bin/python benchmarks/studio_speed.py /tmp/uc [--cycles 3]

Starts the real command (``rtkdr studio DRIVE --port P``, 127.0.0.1; the URL it
prints, token included, is the one opened), opens the page headless at
1600 x 1000 and measures:

- change-run-look: ``validation.max_error_m`` changed, run pressed, until the
  page has drawn the new run; against the run's own time (replay + evaluation
  in the worker): target <= 2 x;
- the bytes of the view the page fetched for one run (every ``/api/view``
  request after the run, as the browser received them);
- a cursor step: the time-slider moved by 1 s, until the next frame has been
  painted (median of 20): target <= 100 ms;
- play (no video): the drive-clock seconds the cursor advanced per wall second
  over 5 s: target >= 0.95 (real time);
- the progress bar's messages seen during a run (one per phase: run /
  evaluate / draw).

Prints a table; exit 1 when a target FAILs.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

from studio_cycle import ARGS, CHROMIUM, free_port, set_param  # the same browser, port and parameter helpers

CYCLE_RATIO, CURSOR_MS, PLAY_RATE = 2.0, 100.0, 0.95




def start_studio(drive: Path, port: int) -> tuple[subprocess.Popen, str]:
    """The real command; returns it and the URL it printed (with its token when it has one)."""
    rtkdr = Path(sys.executable).with_name("rtkdr")
    proc = subprocess.Popen([str(rtkdr), "studio", str(drive), "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    t_end = time.monotonic() + 120
    assert proc.stdout is not None
    for line in proc.stdout:
        m = re.search(r"(http://127\.0\.0\.1:\d+/\S*)", line)
        if m:
            return proc, m.group(1)
        if time.monotonic() > t_end:
            break
    proc.terminate()
    raise SystemExit(f"rtkdr studio did not print its URL (exit {proc.poll()})")


CURSOR_STEP_JS = """async (dx) => {
  const s = document.getElementById('cursor'), times = [];
  const frame = () => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
  await frame();
  for (let k = 0; k < 20; k++) {
    const t0 = performance.now();
    s.value = parseFloat(s.value) + dx;
    s.dispatchEvent(new Event('input'));
    await frame();
    times.push(performance.now() - t0);
  }
  times.sort((a, b) => a - b);
  return times[10];
}"""

VIEW_BYTES_JS = """(since) => performance.getEntriesByType('resource')
  .filter((e) => e.startTime >= since && e.name.includes('/api/view'))
  .reduce((s, e) => s + (e.encodedBodySize || e.transferSize || 0), 0)"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("drive", type=Path)
    ap.add_argument("--cycles", type=int, default=3)
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    proc, url = start_studio(a.drive, free_port())
    # keep draining the server's output (a full pipe would block it)
    import threading

    threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()  # type: ignore[union-attr]
    cycles: list[float] = []
    runs: list[float] = []
    view_bytes: list[float] = []
    messages: set[str] = set()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(url)
            page.wait_for_function("document.body.dataset.ready === '1'", timeout=120_000)
            for k in range(a.cycles + 1):  # the first cycle warms the page up and is not counted
                before = int(page.evaluate("document.body.dataset.viewRun || 0"))
                since = page.evaluate("performance.now()")
                set_param(page, "validation.max_error_m", "0.3" if k % 2 else "0.5")
                page.click("#run")
                t_end = time.monotonic() + 120
                while int(page.evaluate("document.body.dataset.viewRun || 0")) <= before:
                    messages.add(re.sub(r"\d+ %", "N %", page.locator("#status").inner_text()))
                    assert time.monotonic() < t_end, "the run did not finish in 120 s"
                    page.wait_for_timeout(50)
                if k:
                    cycles.append(page.evaluate("window.rtkdrStudio.lastCycleS"))
                    runs.append(float(page.locator("#cycle-time").inner_text().split("(run ")[1].split(" s")[0]))
                    view_bytes.append(page.evaluate(VIEW_BYTES_JS, since))
            page.evaluate("window.scrollTo(0, 0)")
            cursor_ms = page.evaluate(CURSOR_STEP_JS, 1.0)
            page.evaluate("() => { const s = document.getElementById('cursor'); s.value = 10; s.dispatchEvent(new Event('input')); }")
            x0 = float(page.evaluate("document.getElementById('cursor').value"))
            page.click("#play")
            w0 = time.monotonic()
            page.wait_for_timeout(5000)
            x1 = float(page.evaluate("document.getElementById('cursor').value"))
            w1 = time.monotonic()
            page.click("#play")
            play_rate = (x1 - x0) / (w1 - w0)
            browser.close()
    finally:
        proc.terminate()
        proc.wait(10)
    cyc, run = statistics.median(cycles), statistics.median(runs)
    rows = [
        ("change-run-look, median [s]", f"{cyc:.2f}", "-", "-"),
        ("the run's own time (replay + evaluation), median [s]", f"{run:.2f}", "-", "-"),
        ("change-run-look / run", f"{cyc / run:.2f}", f"<= {CYCLE_RATIO:g}", "PASS" if cyc <= CYCLE_RATIO * run else "FAIL"),
        ("view transferred per run [MB]", f"{statistics.median(view_bytes) / 1e6:.2f}", "-", "-"),
        ("cursor step, median of 20 [ms]", f"{cursor_ms:.0f}", f"<= {CURSOR_MS:g}", "PASS" if cursor_ms <= CURSOR_MS else "FAIL"),
        ("play: drive s per wall s", f"{play_rate:.2f}", f">= {PLAY_RATE:g}", "PASS" if play_rate >= PLAY_RATE else "FAIL"),
    ]
    print(f"drive: {a.drive}")
    print(f"{'measure':<54} {'value':>8} {'target':>8}  result")
    for name, value, target, result in rows:
        print(f"{name:<54} {value:>8} {target:>8}  {result}")
    print("progress messages seen: " + " | ".join(sorted(messages)))
    return 1 if any(r[3] == "FAIL" for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
