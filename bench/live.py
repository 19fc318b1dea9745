"""Figures of the live page (BENCHMARKS.md, "Live views"): the latency from the control
loop's sample to the page's update, the time until the page is usable, and the 100 Hz
circle run with and without 10 pages attached.

    cargo build --release --bins && .venv/bin/python bench/live.py

Each page is a tab of one headless Chromium (Debian's), each with its own event stream; the
tabs are loaded from `sim serve --live` and reconnect to the measured run by themselves.
"""

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "python"))

from test_live import Cli, binary, free_pair, wait_until  # noqa: E402
from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
import shutil  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def chromium():
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,900",
              "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
              "--disable-backgrounding-occluded-windows"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)


def circle_json(*extra):
    """One real-time circle run (`--json`), its run summary."""
    port = free_pair()
    return port, subprocess.Popen(
        [str(binary()), "circle", "--json", *extra], cwd=REPO,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def summary(proc):
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return json.loads(out)["run"]


def main():
    driver = chromium()
    try:
        # Without viewers.
        _, p = circle_json()
        alone = summary(p)
        # With 10 pages: load them from a first run, then let them reconnect to the measured one.
        # A browser keeps at most 6 HTTP/1.1 connections per host, event streams included:
        # each tab takes its own loopback address (127.0.0.1 to 127.0.0.10).
        port = free_pair()
        addr = f"0.0.0.0:{port}"
        warm = Cli("sim", "serve", "--live", addr)
        t_open = time.perf_counter()
        driver.get(f"http://127.0.0.1:{port}/")
        handles = [driver.current_window_handle]
        for k in range(2, 11):
            url = f"http://127.0.0.{k}:{port}/"
            driver.switch_to.new_window("tab")
            try:
                driver.get(url)
            except Exception:
                print("the first run:", warm.proc.poll(), "".join(warm.err)[-2000:])
                raise
            handles.append(driver.current_window_handle)
        print(f"10 tabs opened in {time.perf_counter() - t_open:.1f} s", flush=True)
        warm.stop()
        run = Cli("circle", "--json", "--linger", "0", "--live", addr, wait_for="live:")
        watched = json.loads(run.wait(300))["run"]
        lat, pages, active = [], 0, None
        for h in handles:
            driver.switch_to.window(h)
            r = driver.execute_script(
                "return {lat: armLive.S.lat, n: armLive.S.cycles, draws: armLive.S.draws}")
            print("page: cycles", r["n"], "draws", r["draws"], "latency samples", len(r["lat"]))
            lat.extend(r["lat"])
            active = r["lat"]  # the last tab opened is the one shown
            pages += r["n"] > 0.9 * watched["cycles"]
        for h in handles[1:]:
            driver.switch_to.window(h)
            driver.close()
        driver.switch_to.window(handles[0])
        # Opening the page on a streaming server (sim serve --live): until the first joint
        # state is drawn, 5 times.
        port = free_pair()
        serve = Cli("sim", "serve", "--live", f"127.0.0.1:{port}")
        usable = []
        for _ in range(5):
            driver.get("about:blank")
            driver.get(f"http://127.0.0.1:{port}/")
            wait_until("a joint state", lambda: driver.execute_script("return armLive.S.usableMs"))
            usable.append(driver.execute_script(
                "return [armLive.S.usableMs, performance.getEntriesByType('navigation')[0]"
                ".domContentLoadedEventEnd]"))
        serve.stop()
    finally:
        driver.quit()
    keys = ("cycles", "planned_cycles", "loop_rate_hz", "wall_rate_hz", "wall_time_s",
            "max_tip_error_mm", "rms_tip_error_mm", "max_circle_error_mm")
    print(f"{'':24} {'no viewer':>12} {'10 pages':>12}")
    for k in keys:
        print(f"{k:24} {alone[k]:12.4f} {watched[k]:12.4f}")
    print(f"{'max joint error rad':24} {max(alone['max_joint_error_rad']):12.5f} "
          f"{max(watched['max_joint_error_rad']):12.5f}")
    q = statistics.quantiles(lat, n=20)
    print(f"pages that saw over 90 % of the cycles: {pages} of 10")
    print(f"latency, 10 pages: n {len(lat)}, median {statistics.median(lat):.1f} ms, "
          f"p95 {q[18]:.1f} ms")
    q1 = statistics.quantiles(active, n=20)
    print(f"latency, the active tab: n {len(active)}, median {statistics.median(active):.1f} ms, "
          f"p95 {q1[18]:.1f} ms")
    print("usable (first joint state drawn, ms since navigation start; DOMContentLoaded):",
          ", ".join(f"{u:.0f} ({d:.0f})" for u, d in usable),
          f"median {statistics.median(u for u, _ in usable):.0f} ms")

if __name__ == "__main__":
    main()
