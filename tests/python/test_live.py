"""The live views of `arm-cli ... --live` and `arm-cli view`: the page in a real browser
(Debian's Chromium through Selenium, headless) and the Foxglove WebSocket protocol with a
plain WebSocket client, both checked against the run's own recording."""

import json
import os
import shutil
import socket
import struct
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import websocket
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains

from armcli_helper import ARM_TOPICS, REPO, arm_cli

ARM_RGB = (255, 140, 0)
# The circle at 100 Hz in real time: about 10 s from start to end.
CIRCLE = ["circle"]
PAGE_TOPICS = ARM_TOPICS


def binary() -> Path:
    """$ARM_CLI, else the release build (`cargo build --release --bins`), else a debug build."""
    if os.environ.get("ARM_CLI"):
        return Path(os.environ["ARM_CLI"])
    release = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release" / "arm-cli"
    return release if release.exists() else arm_cli()


def evaluate(qs) -> list:
    """arm-core's frames at configurations `qs` (`arm-cli model eval`)."""
    out = subprocess.run([str(binary()), "model", "eval"], input=json.dumps(qs), cwd=REPO,
                         capture_output=True, text=True, timeout=120, check=True).stdout
    return json.loads(out)


def free_pair() -> int:
    """A port p with p and p + 1 free (the page and the Foxglove WebSocket)."""
    for _ in range(50):
        with socket.socket() as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            with socket.socket() as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
        return port
    raise RuntimeError("no two adjacent free ports")


class Cli:
    """arm-cli in the background; waits for the `live:` / `http://` line it prints."""

    def __init__(self, *args, wait_for="http://"):
        self.proc = subprocess.Popen(
            [str(binary()), *args], cwd=REPO, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )
        self.err, self.out = [], []
        seen = threading.Event()

        def pump(stream, lines):
            for line in stream:
                lines.append(line)
                if wait_for in line:
                    seen.set()

        self.pumps = [
            threading.Thread(target=pump, args=(stream, lines), daemon=True)
            for stream, lines in ((self.proc.stderr, self.err), (self.proc.stdout, self.out))
        ]
        for t in self.pumps:
            t.start()
        deadline = time.time() + 120
        while not seen.wait(0.2):
            assert self.proc.poll() is None, f"arm-cli {args} ended: {''.join(self.err)}"
            assert time.time() < deadline, f"arm-cli {args} printed no address"

    def wait(self, timeout=180):
        """Wait for the end; its standard output."""
        rc = self.proc.wait(timeout)
        for t in self.pumps:
            t.join(10)
        assert rc == 0, "".join(self.err)
        return "".join(self.out)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(30)


def wait_until(what, fn, timeout=60.0, every=0.1):
    deadline = time.time() + timeout
    while True:
        v = fn()
        if v:
            return v
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(every)


@pytest.fixture(scope="module")
def browser():
    for tool in ("chromium", "chromedriver"):
        assert shutil.which(tool), f"{tool} not found: apt-get install chromium chromium-driver"
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--window-size=1280,900", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()


def page_ready_for(browser, addr):
    """Open the page on `addr` before a run starts there: served first by `sim serve --live`
    (which runs until stopped), then left to reconnect to the run. A run is only 10 s long;
    on a loaded machine a browser may take longer than that to load a page. Returns the
    first server's session; old console messages are dropped."""
    browser.get("about:blank")
    browser.get_log("browser")
    serve = Cli("sim", "serve", "--live", addr)
    try:
        browser.get(f"http://{addr}/")
        return wait_until("the page", lambda: browser.execute_script(
            "return armLive.S.connected && armLive.S.session"))
    finally:
        serve.stop()


def shown(driver):
    """The joint angles the page shows (its table's text) and the stamp they belong to."""
    return driver.execute_script(
        "const s = armLive.shown(); if (!s) return null;"
        "return {ns: s.ns, text: [1,2,3,4].map(j => document.getElementById('q' + j).textContent)};"
    )


def recording(path):
    """{topic: {log_time: decoded message}} and the first stamp the page plays from."""
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, {})[message.log_time] = msg
    start = min(min(v) for k, v in out.items() if k != "/robot_description")
    return out, start


def test_page_shows_the_run_without_errors_and_follows_it(browser, tmp_path):
    port = free_pair()
    rec = tmp_path / "run.mcap"
    first = page_ready_for(browser, f"127.0.0.1:{port}")
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == [], errors
    run = Cli(*CIRCLE, "--live", f"127.0.0.1:{port}", "--record", str(rec))
    try:
        wait_until("the run", lambda: browser.execute_script(
            "return armLive.S.session !== arguments[0] && armLive.S.cycles > 0", first), 90)
        samples = []
        while run.proc.poll() is None:
            samples.append(shown(browser))
            time.sleep(0.3)
        run.wait()
        time.sleep(0.5)  # the last events are drawn
        temps = browser.execute_script(
            "return [1, 2, 3, 4].map((k) => { const e = document.getElementById('temp' + k);"
            " return e ? e.textContent : null; })")
        volts = browser.execute_script(
            "return [1, 2, 3, 4].map((k) => { const e = document.getElementById('volt' + k);"
            " return e ? e.textContent : null; })")
    finally:
        run.stop()
    msgs, _ = recording(rec)
    # The servos' health table shows the run's last /servo_health reading.
    last = msgs["/servo_health"][max(msgs["/servo_health"])]
    for k, s in enumerate(last.status):
        values = {kv.key: float(kv.value) for kv in s.values}
        assert temps[k] is not None and float(temps[k]) == pytest.approx(values["temperature_c"], abs=0.5), (temps, values)
        assert float(volts[k]) == pytest.approx(values["voltage_v"], abs=0.05), (volts, values)
    states = msgs["/joint_states"]
    samples = [s for s in samples if s and int(s["ns"]) in states]  # not sim serve's
    moved = {tuple(s["text"]) for s in samples}
    assert len(moved) > 3, "the page's joint values do not change during the run"
    for s in samples:
        want = states[int(s["ns"])].position
        got = [float(x) for x in s["text"]]
        np.testing.assert_allclose(got, want, atol=1e-3)


def pixel(driver, xy):
    return driver.execute_script(
        "const cv = document.getElementById('scene'); const r = devicePixelRatio || 1;"
        "return Array.from(cv.getContext('2d').getImageData("
        "Math.round(arguments[0] * r), Math.round(arguments[1] * r), 1, 1).data);",
        xy[0], xy[1],
    )


def test_the_arm_is_drawn_where_the_model_puts_its_links(browser, tmp_path):
    port = free_pair()
    first = page_ready_for(browser, f"127.0.0.1:{port}")
    run = Cli(*CIRCLE, "--live", f"127.0.0.1:{port}")
    try:
        wait_until("the run", lambda: browser.execute_script(
            "return armLive.S.session !== arguments[0] && armLive.S.cycles > 0", first), 90)
        run.wait()
    finally:
        run.stop()
    time.sleep(0.5)  # the last frame is drawn; the page keeps it once the run has ended
    q = [float(browser.execute_script(f"return armLive.shown().q[{j}]")) for j in range(4)]
    frames = [np.array(f) for f in evaluate([q])[0]["frames"]]
    on_arm = 0
    for a, b in ((frames[0], frames[1]), (frames[1], frames[2])):
        mid = ((a[:3, 3] + b[:3, 3]) / 2).tolist()
        xy = browser.execute_script("return armLive.project(arguments[0])", mid)
        rgba = pixel(browser, xy)
        on_arm += all(abs(rgba[k] - ARM_RGB[k]) <= 40 for k in range(3))
    assert on_arm == 2, "no arm-coloured pixels at the links' midpoints"
    # 15 cm above the tip there is no arm.
    tip = np.array(evaluate([q])[0]["stylus"])[:3, 3] + [0, 0, 0.15]
    rgba = pixel(browser, browser.execute_script("return armLive.project(arguments[0])", tip.tolist()))
    assert not all(abs(rgba[k] - ARM_RGB[k]) <= 40 for k in range(3))


def test_view_plays_a_recording_and_seeks_to_the_right_time(browser, tmp_path):
    rec = tmp_path / "fast.mcap"
    subprocess.run([str(binary()), "circle", "--fast", "--record", str(rec)], cwd=REPO,
                   check=True, capture_output=True, timeout=300)
    msgs, start = recording(rec)
    stamps = np.array(sorted(msgs["/joint_states"]))
    port = free_pair()
    view = Cli("view", str(rec), "--addr", f"127.0.0.1:{port}")
    try:
        browser.get("about:blank")
        browser.get_log("browser")
        browser.get(f"http://127.0.0.1:{port}/")
        wait_until("the recording", lambda: browser.execute_script("return armLive.S.ready === true"))
        for sec in (2.503, 5.257, 0.731):
            target = start + int(sec * 1e9)
            browser.execute_script(
                "const s = document.getElementById('seek'); s.value = String(arguments[0]);"
                "s.dispatchEvent(new Event('input'));", round(sec * 1000))
            wait_until(f"the page at {sec} s", lambda: browser.find_element(
                "id", "time").text == f"{sec:.3f} s", timeout=30)
            want_ns = int(stamps[np.searchsorted(stamps, target, side="right") - 1])
            s = shown(browser)
            assert int(s["ns"]) == want_ns
            np.testing.assert_allclose([float(x) for x in s["text"]],
                                       msgs["/joint_states"][want_ns].position, atol=1e-3)
        browser.find_element("id", "play").click()
        wait_until("playback to advance", lambda: float(
            browser.find_element("id", "time").text.split()[0]) > 1.5, timeout=30)
        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        assert errors == [], errors
    finally:
        view.stop()


def post_hand(addr, body, header=True):
    """POST /hand; (status, text)."""
    req = urllib.request.Request(f"http://{addr}/hand", data=json.dumps(body).encode(), method="POST")
    if header:
        req.add_header("X-Arm-Hand", "1")
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def test_dragging_the_tip_in_the_page_moves_the_simulated_arm(browser, tmp_path):
    port = free_pair()
    addr = f"127.0.0.1:{port}"
    rec = tmp_path / "taught.mcap"
    run = Cli("teach", "--hand", "page", "--live", addr, "--seconds", "120", "--out", str(rec))
    try:
        browser.get("about:blank")
        browser.get_log("browser")
        browser.get(f"http://{addr}/")
        wait_until("the page's hand", lambda: browser.execute_script(
            "return armLive.hand().open && !!(armLive.S.world && armLive.S.world.stylus_tip)"), 90)
        tip0 = browser.execute_script("return armLive.S.world.stylus_tip[0]")
        x0, y0 = browser.execute_script("return armLive.project(arguments[0])", tip0)
        cv = browser.find_element("id", "scene")
        w, h = cv.size["width"], cv.size["height"]
        drag = ActionChains(browser)
        drag.move_to_element_with_offset(cv, round(x0 - w / 2), round(y0 - h / 2)).click_and_hold()
        for _ in range(10):  # 60 px right and 60 px down, in steps
            drag.move_by_offset(6, 6).pause(0.05)
        drag.release().perform()

        def moved():
            tip = browser.execute_script("return armLive.S.world.stylus_tip[0]")
            return np.linalg.norm(np.subtract(tip, tip0)) > 0.02 and tip

        tip1 = wait_until("the arm to follow the drag", moved, timeout=30)
        assert browser.execute_script("return armLive.hand().sent") > 0
        # The tip went the way it was dragged on the screen.
        x1, y1 = browser.execute_script("return armLive.project(arguments[0])", tip1)
        assert (x1 - x0) * 60 + (y1 - y0) * 60 > 0.5 * 60 * np.hypot(60, 60) * 0.5, (x0, y0, x1, y1)
        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        assert errors == [], errors
    finally:
        run.stop()
    # Stopped (SIGTERM, as Ctrl-C): the demonstration so far is kept, its tip path moved.
    msgs, _ = recording(rec)
    z = [m.pose.position for m in msgs["/tip_pose"].values()]
    first = np.array([z[0].x, z[0].y, z[0].z])
    assert max(np.linalg.norm(np.array([p.x, p.y, p.z]) - first) for p in z) > 0.02
    assert len(msgs["/episode"]) == 2


def test_the_page_takes_no_hand_unless_the_run_opens_it(tmp_path):
    port = free_pair()
    addr = f"127.0.0.1:{port}"
    serve = Cli("sim", "serve", "--live", addr)
    try:
        status, text = post_hand(addr, {"x": 0.1, "y": 0.0, "z": 0.1})
        assert status == 403 and "teach --hand page" in text, (status, text)
        # Without its header (what another site's form would send) it is not even read.
        assert post_hand(addr, {"x": 0.1, "y": 0.0, "z": 0.1}, header=False)[0] == 405
    finally:
        serve.stop()


def test_the_page_reconnects_when_the_server_restarts(browser, tmp_path):
    port = free_pair()
    addr = f"127.0.0.1:{port}"
    session = page_ready_for(browser, addr)
    wait_until("the page to see the server gone",
               lambda: browser.execute_script("return !armLive.S.connected"))
    second = Cli(*CIRCLE, "--live", addr)
    try:
        wait_until("the page to reconnect to the second run", lambda: browser.execute_script(
            "return armLive.S.connected && armLive.S.session !== arguments[0]"
            " && armLive.S.cycles > 10", session), timeout=90)
    finally:
        second.stop()


def test_foxglove_websocket_advertises_the_recordings_channels_and_sends_its_messages(tmp_path):
    port = free_pair()
    rec = tmp_path / "fox.mcap"
    run = Cli(*CIRCLE, "--live", f"127.0.0.1:{port}", "--record", str(rec))
    got = []
    try:
        ws = websocket.create_connection(
            f"ws://127.0.0.1:{port + 1}", subprotocols=["foxglove.sdk.v1"], timeout=30)
        channels = {}
        info = None
        deadline = time.time() + 60
        while set(PAGE_TOPICS) - {c["topic"] for c in channels.values()}:
            assert time.time() < deadline, f"advertised only {channels}"
            msg = ws.recv()
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "serverInfo":
                    info = m
                elif m["op"] == "advertise":
                    channels.update({c["id"]: c for c in m["channels"]})
        assert info is not None and info["name"].startswith("arm-cli")
        by_topic = {c["topic"]: c for c in channels.values()}
        for topic, schema in PAGE_TOPICS.items():
            c = by_topic[topic]
            assert (c["schemaName"], c["encoding"], c["schemaEncoding"]) == (schema, "cdr", "ros2msg")
        js, tfs = by_topic["/joint_states"], by_topic["/tf_static"]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 1, "channelId": js["id"]}, {"id": 2, "channelId": tfs["id"]}]}))
        decode = {
            sub: DecoderFactory().decoder_for("cdr", Schema(
                id=1, name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode()))
            for sub, c in ((1, js), (2, tfs))
        }
        while len([g for g in got if g[0] == 1]) < 20 or not any(g[0] == 2 for g in got):
            assert time.time() < deadline + 60, "too few messages"
            msg = ws.recv()
            if isinstance(msg, bytes) and msg[0] == 0x01:
                sub, stamp = struct.unpack_from("<IQ", msg, 1)
                got.append((sub, stamp, decode[sub](msg[13:])))
        ws.close()
        run.wait()
    finally:
        run.stop()
    msgs, _ = recording(rec)
    for sub, stamp, m in got:
        if sub == 1:
            want = msgs["/joint_states"][stamp]
            assert list(m.name) == ["joint1", "joint2", "joint3", "joint4"]
            np.testing.assert_array_equal(m.position, want.position)
            np.testing.assert_array_equal(m.effort, want.effort)
        else:
            assert {t.child_frame_id for t in m.transforms} == {
                t.child_frame_id for t in next(iter(msgs["/tf_static"].values())).transforms}


def test_view_of_a_file_that_is_not_a_recording_says_so(tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording\n")
    proc = subprocess.run([str(binary()), "view", str(bad), "--addr", "127.0.0.1:0"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert "is not an MCAP file" in proc.stderr, proc.stderr
