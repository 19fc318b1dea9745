"""Threads and Ctrl-C on one bus or arm: no freeze, no lost signal (each case runs in a
child interpreter, so that a freeze fails the test by its timeout instead of hanging it)."""

import subprocess
import sys
import textwrap

SHARED_BUS = """
import threading, time
import armcore as ac
bus = ac.Bus.simulated(1)
counts = [0] * 8
errors = []
stop_at = time.monotonic() + {seconds}
def work(i):
    sid = 1 + i % 4
    try:
        while time.monotonic() < stop_at:
            assert bus.ping(sid)["id"] == sid
            bus.write(sid, 30, (500 + i).to_bytes(2, "little"))
            bus.read(sid, 36, 2)
            counts[i] += 1
    except Exception as e:  # reported, not swallowed
        errors.append(repr(e))
threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
for t in threads: t.start()
for t in threads: t.join()
print(errors, min(counts), sum(counts))
"""

SHARED_ARM = """
import threading, time
import numpy as np
import armcore as ac
arm = ac.Arm.simulated(1)
arm.torque_on()
q0 = arm.positions()
counts = [0] * 8
errors = []
stop_at = time.monotonic() + 3.0
def work(i):
    try:
        while time.monotonic() < stop_at:
            if i % 2:
                arm.positions(); arm.state()
            else:
                arm.move_to(q0 + 0.05 * (i / 8), 0.2)
            counts[i] += 1
    except Exception as e:
        errors.append(repr(e))
threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
for t in threads: t.start()
for t in threads: t.join()
arm.close()
print(errors, min(counts), sum(counts))
"""

CTRL_C_IN_FOLLOW = """
import os, signal, threading, time
import numpy as np
import armcore as ac
# A shell that starts a job in the background ignores SIGINT for it, and Python then
# installs no handler: put Python's own back, as in a terminal.
signal.signal(signal.SIGINT, signal.default_int_handler)
arm = ac.Arm.simulated(1)
arm.torque_on()
samples = np.tile(arm.positions(), (999_000, 1))  # hours of virtual time at 100 Hz
sent = []
def interrupt():
    time.sleep(0.5)
    sent.append(time.monotonic())
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=interrupt).start()
start = time.monotonic()
try:
    arm.follow(samples, 100.0)
    print("finished", time.monotonic() - start)
except KeyboardInterrupt:
    print("interrupted", time.monotonic() - sent[0])
arm.close(rest=False)
print("closed")
"""


def run_child(code, timeout):
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_eight_threads_share_one_bus_for_ten_seconds():
    p = run_child(SHARED_BUS.format(seconds=10.0), timeout=60)
    assert p.returncode == 0, p.stderr
    errors, least, total = p.stdout.rsplit(" ", 2)
    assert errors == "[]", errors
    assert int(least) > 10 and int(total) > 1000, p.stdout


def test_eight_threads_share_one_arm():
    p = run_child(SHARED_ARM, timeout=60)
    assert p.returncode == 0, p.stderr
    errors, least, _ = p.stdout.rsplit(" ", 2)
    assert errors == "[]", errors
    assert int(least) >= 1, p.stdout


def test_ctrl_c_stops_a_long_follow_within_half_a_second():
    p = run_child(CTRL_C_IN_FOLLOW, timeout=120)
    assert p.returncode == 0, p.stderr
    first, closed = p.stdout.strip().splitlines()
    word, seconds = first.split()
    assert word == "interrupted", p.stdout
    assert float(seconds) < 0.5, p.stdout
    assert closed == "closed"


def test_bus_open_refuses_a_baud_rate_no_servo_has():
    import armcore as ac
    import pytest

    for baud in (0, 1, 4_000_000_000):
        with pytest.raises(ValueError, match="^baud: .*bps is not a rate"):
            ac.Bus.open("/dev/null", baud, 1)
