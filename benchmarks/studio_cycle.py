"""One change-run-look cycle of ``rtkdr studio`` on the bundled drive, in Chromium (target < 2 s).

    .venv/bin/python benchmarks/studio_cycle.py [--cycles 5] [--screenshot docs/img/studio.png]

Starts the real command (``rtkdr studio DRIVE --port P`` on 127.0.0.1), opens the
page headless, then per cycle: change ``validation.max_error_m`` in the
parameters panel (paper fusion, alternating 0.5 / 0.3 m), press run, and stop the
clock when the page has drawn the new run (tracks, lateral error, metrics
table). Prints a PASS/FAIL table; exit 1 on a FAIL. With ``--screenshot`` the
final page (a rejected fix's interval-DR replay selected) is saved as a PNG.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from rtkdr.data import COMMA2K19_DRIVE

TARGET_S = 2.0
CHROMIUM = os.environ.get("RTKDR_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def set_param(page, key: str, value: str) -> None:
    page.evaluate("([k, v]) => { const el = document.querySelector(`#params [data-key=\"${k}\"]`); el.value = v; "
                  "el.dispatchEvent(new Event('change')); }", [key, value])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=5)
    ap.add_argument("--screenshot", type=Path, default=None)
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    port = free_port()
    rtkdr = Path(sys.executable).with_name("rtkdr")
    server = subprocess.Popen([str(rtkdr), "studio", str(COMMA2K19_DRIVE), "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    assert server.stdout is not None
    for line in server.stdout:  # the URL it prints carries the start's token (issue 27.1): open that one
        if f"127.0.0.1:{port}/?token=" in line.decode():
            url = line.decode().split()[2]
            break
    try:
        t_end = time.monotonic() + 60
        while True:
            try:
                urllib.request.urlopen(url, timeout=1).read()
                break
            except OSError:
                if server.poll() is not None or time.monotonic() > t_end:
                    print(server.stdout.read().decode() if server.stdout else "", file=sys.stderr)
                    raise SystemExit("rtkdr studio did not start") from None
                time.sleep(0.1)
        cycles: list[float] = []
        runs: list[float] = []
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(url)
            page.wait_for_function("document.body.dataset.ready === '1'", timeout=60_000)
            set_param(page, "fusion.method", "paper")
            for k in range(a.cycles + 1):  # the first cycle warms the page up and is not counted
                before = int(page.evaluate("document.body.dataset.viewRun || 0"))
                set_param(page, "validation.max_error_m", "0.3" if k % 2 else "0.5")
                page.click("#run")
                page.wait_for_function(f"parseInt(document.body.dataset.viewRun || 0) > {before}", timeout=60_000)
                if k:
                    cycles.append(page.evaluate("window.rtkdrStudio.lastCycleS"))
                    runs.append(float(page.locator("#cycle-time").inner_text().split("(run ")[1].split(" s")[0]))
            if a.screenshot is not None:
                page.select_option("#reject-reason", "validation: interval DR disagrees")
                for _ in range(40):
                    page.click("#reject-next")
                page.wait_for_function("document.getElementById('epoch-info').textContent.includes('decision:')")
                page.wait_for_timeout(500)
                a.screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(a.screenshot), full_page=False)
            browser.close()
    finally:
        server.terminate()
        server.wait(10)
    med = statistics.median(cycles)
    ok = med < TARGET_S
    print(f"{'measure':<44} {'value':>8} {'target':>8}  result")
    print(f"{'change-run-look, median of ' + str(len(cycles)) + ' [s]':<44} {med:8.2f} {'< ' + str(TARGET_S):>8}  {'PASS' if ok else 'FAIL'}")
    print(f"{'change-run-look, worst [s]':<44} {max(cycles):8.2f} {'':>8}  -")
    print(f"{'of which replay + evaluation, median [s]':<44} {statistics.median(runs):8.2f} {'':>8}  -")
    if a.screenshot is not None:
        print(f"screenshot: {a.screenshot} ({a.screenshot.stat().st_size // 1024} kB)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
