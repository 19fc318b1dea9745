"""`arm-cli setup` and the runs' EEPROM and rest-pose habits, checked by a Dynamixel client
that is not ours: ROBOTIS's DynamixelSDK (PyPI `dynamixel-sdk`) on `arm-cli sim serve`'s
pseudo-terminal.

- Factory-fresh servos look like the factory's defaults to the SDK (ID 1, 1 Mbps, return
  delay 500 us, the whole angle range), one plugged in at a time.
- `arm-cli setup --port PTY --yes` sets them up while the test plugs in one servo after the
  other (`plug K` on sim serve's standard input, as a person swaps cables when setup asks);
  then the SDK finds each servo at its profile ID, at 1 Mbps, return delay 0, with the
  profile's joint limits as its angle limits.
- A run on an arm whose EEPROM differs from the profile reports it and writes nothing;
  with --write-eeprom it writes it. At its end the arm goes to its rest pose and its torque
  goes off; with --no-rest it holds its last pose.

The binary is $ARM_CLI, or target/release/arm-cli. Without dynamixel_sdk these tests fail
(the SDK is their oracle), they are not skipped.
"""

import math
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from armcli_helper import release_arm_cli as arm_cli
import sdk_helper
from sdk_helper import dxl, sdk_oracle  # noqa: F401 (the fixture)

REPO = Path(__file__).resolve().parents[2]
# A loaded 2-core machine: every wait is long, and ends as soon as what it waits for shows.
TIMEOUT_S = 120.0

# The course arm (../shared/spec/ARM.md): AX-12A, 512 ticks at q_centre, 300/1023 deg a
# tick, direction +1; its default joint limits (rad).
Q_CENTRE = (0.0, math.pi / 2, 0.0, 0.0)
LIMITS = ((-2.6, 2.6), (0.0, math.pi), (-2.2, 2.2), (-2.2, 2.2))
RAD_PER_TICK = math.radians(300.0 / 1023.0)
# AX-12A control table.
BAUD_RATE, RETURN_DELAY, CW_LIMIT, CCW_LIMIT = 4, 5, 6, 8
TORQUE_ENABLE, PRESENT_POSITION, PRESENT_TEMPERATURE = 24, 36, 43


def ticks(j: int, q: float) -> int:
    return round(512 + (q - Q_CENTRE[j]) / RAD_PER_TICK)


def angle(j: int, t: int) -> float:
    return Q_CENTRE[j] + (t - 512) * RAD_PER_TICK


class Proc:
    """An arm-cli process whose standard error is collected as it comes (a prompt has no
    newline), with a wait for a text to appear."""

    def __init__(self, *args: str, env=None):
        self.args = args
        self.proc = subprocess.Popen(
            [arm_cli(), *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        self.err = b""
        self.closed = False
        self.lock = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        while True:
            chunk = os.read(self.proc.stderr.fileno(), 4096)
            with self.lock:
                if not chunk:
                    self.closed = True
                    self.lock.notify_all()
                    return
                self.err += chunk
                self.lock.notify_all()

    def stderr(self) -> str:
        with self.lock:
            return self.err.decode(errors="replace")

    def wait_for(self, text: str, start: int = 0) -> int:
        """Wait until `text` appears in stderr after offset `start`; return the offset after it."""
        deadline = time.monotonic() + TIMEOUT_S
        with self.lock:
            while True:
                i = self.err.find(text.encode(), start)
                if i >= 0:
                    return i + len(text)
                left = deadline - time.monotonic()
                if left <= 0 or (self.closed and self.proc.poll() is not None):
                    pytest.fail(f"arm-cli {' '.join(self.args)}: no {text!r} on stderr: {self.err.decode(errors='replace')}")
                self.lock.wait(min(left, 1.0))

    def send(self, line: str):
        self.proc.stdin.write(line.encode() + b"\n")
        self.proc.stdin.flush()

    def finish(self, timeout: float) -> bytes:
        """Wait for the process to end and its standard error to be read to the end (not
        `communicate`, which would read standard error itself, away from the reader
        thread); returns standard output."""
        self.proc.stdin.close()
        out = self.proc.stdout.read()
        self.proc.wait(timeout=timeout)
        deadline = time.monotonic() + timeout
        with self.lock:
            while not self.closed and time.monotonic() < deadline:
                self.lock.wait(1.0)
        return out


class Server(Proc):
    """`arm-cli sim serve ARGS` (Protocol 1.0) on a pseudo-terminal."""

    def __init__(self, *args: str):
        super().__init__("sim", "serve", *args)
        line = self.proc.stdout.readline().decode().strip()
        if not line.startswith("/dev/"):
            self.proc.kill()
            pytest.fail(f"sim serve printed {line!r}, stderr: {self.stderr()}")
        self.path = line
        self.acks = 0

    def plug(self, k):
        """Plug in only servo k (or `all`), and wait for the server to say it did."""
        self.send(f"plug {k}")
        self.acks = self.wait_for(f"plugged {k}\n", self.acks)

    def sdk(self):
        return Sdk(self.path)

    def stop(self):
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail("sim serve did not stop on Ctrl-C (SIGINT)")


class Sdk(sdk_helper.Sdk):
    """The SDK on the pty, with the reads these tests make."""

    def ping(self, i: int):
        model, comm, err = self.packet.ping(self.port, i)
        return model if comm == dxl.COMM_SUCCESS else None

    def read(self, i: int, addr: int, size: int) -> int:
        f = self.packet.read1ByteTxRx if size == 1 else self.packet.read2ByteTxRx
        value, comm, _ = f(self.port, i, addr)
        assert comm == dxl.COMM_SUCCESS, f"ID {i} @{addr}: {self.packet.getTxRxResult(comm)}"
        return value

    def eeprom(self, i: int) -> dict:
        return {
            "baud": self.read(i, BAUD_RATE, 1),
            "delay": self.read(i, RETURN_DELAY, 1),
            "limits": (self.read(i, CW_LIMIT, 2), self.read(i, CCW_LIMIT, 2)),
        }


def config_env(tmp_path: Path) -> dict:
    env = dict(os.environ)
    env["XDG_CONFIG_HOME"] = str(tmp_path / "config")
    env.pop("ARM_PORT", None)
    return env


def test_factory_fresh_servos_are_set_up_by_arm_cli_setup(tmp_path):
    server = Server("--factory-fresh", "4", "--plug", "1")
    try:
        # As they leave the factory: each alone on the bus is ID 1 at 1 Mbps (Baud Rate 1),
        # return delay 250 (500 us), the whole angle range.
        for k in (1, 2, 3, 4):
            server.plug(k)
            with server.sdk() as s:
                assert s.ping(1) == 12, f"servo {k}: no AX-12A at ID 1"
                assert s.ping(2) is None and s.ping(k + 1) is None
                assert s.eeprom(1) == {"baud": 1, "delay": 250, "limits": (0, 1023)}
        # Set-up asks for one servo after the other; the test swaps the "cable" each time.
        setup = Proc("setup", "--port", server.path, "--yes", env=config_env(tmp_path))
        at = 0
        for j in (1, 2, 3, 4):
            at = setup.wait_for(f"Plug in only the servo of joint {j}", at)
            at = setup.wait_for("Press Enter when ready.", at)
            server.plug(j)
            setup.send("")
        out = setup.finish(TIMEOUT_S)
        assert setup.proc.returncode == 0, setup.stderr()
        assert b"set-up done" in out, out
        # Every servo plugged in: each at its profile ID with the profile's EEPROM.
        server.plug("all")
        with server.sdk() as s:
            assert s.ping(1) == 12
            for j in range(4):
                i = j + 1
                assert s.ping(i) == 12, f"joint {i}: no servo at ID {i}"
                want = (ticks(j, LIMITS[j][0]), ticks(j, LIMITS[j][1]))
                assert s.eeprom(i) == {"baud": 1, "delay": 0, "limits": want}, f"joint {i}"
            assert s.ping(5) is None
    finally:
        server.stop()


def run(server: Server, tmp_path: Path, *args: str) -> Proc:
    p = Proc("move", *args, "--port", server.path, env=config_env(tmp_path))
    p.finish(TIMEOUT_S * 2)
    assert p.proc.returncode == 0, p.stderr()
    return p


def test_a_run_reports_eeprom_differences_writes_them_with_consent_and_ends_at_rest(tmp_path):
    # The course arm with the factory's EEPROM (return delay 500 us, the whole range).
    server = Server()
    rest = (0.2, 1.8, -1.9, -1.0)
    cal = tmp_path / "arm.toml"
    joints = "".join(
        f'[[joints]]\nid = {j + 1}\nmodel = "AX-12A"\ncentre_ticks = 512.0\nq_centre = {Q_CENTRE[j]!r}\n'
        f"direction = 1\nmin = {LIMITS[j][0]!r}\nmax = {LIMITS[j][1]!r}\nmax_speed = 3.0\n\n"
        for j in range(4)
    )
    cal.write_text(f"protocol = 1\nbaud = 1000000\nrest = {list(rest)!r}\n\n{joints}")
    try:
        p = run(server, tmp_path, "150", "0", "120", "--calibration", str(cal))
        err = p.stderr()
        assert "servo EEPROM CW Angle Limit is 0, the profile wants 4" in err, err
        assert "nothing was written" in err and "arm-cli setup" in err, err
        with server.sdk() as s:
            for i in (1, 2, 3, 4):
                assert s.eeprom(i) == {"baud": 1, "delay": 250, "limits": (0, 1023)}, f"ID {i} was written"
            # The end of the run: at the rest pose, torque off.
            for j in range(4):
                i = j + 1
                assert s.read(i, TORQUE_ENABLE, 1) == 0, f"joint {i}: torque still on"
                q = angle(j, s.read(i, PRESENT_POSITION, 2))
                assert abs(q - rest[j]) < 0.03, f"joint {i} at {q} rad, rest {rest[j]}"
        # With consent the differences are written; the next run finds none.
        p = run(server, tmp_path, "150", "0", "120", "--calibration", str(cal), "--write-eeprom")
        assert "wrote EEPROM" in p.stderr(), p.stderr()
        with server.sdk() as s:
            for j in range(4):
                want = (ticks(j, LIMITS[j][0]), ticks(j, LIMITS[j][1]))
                assert s.eeprom(j + 1) == {"baud": 1, "delay": 0, "limits": want}
        # --no-rest: the arm holds the end of the move, torque on.
        p = run(server, tmp_path, "150", "0", "120", "--calibration", str(cal), "--no-rest")
        assert "servo EEPROM" not in p.stderr(), p.stderr()
        with server.sdk() as s:
            assert [s.read(i, TORQUE_ENABLE, 1) for i in (1, 2, 3, 4)] == [1, 1, 1, 1]
            q = [angle(j, s.read(j + 1, PRESENT_POSITION, 2)) for j in range(4)]
            # The tip at (150, 0, 120) mm with the stylus horizontal: q1 = 0, q2 + q3 + q4 = 0.
            assert abs(q[0]) < 0.02 and abs(q[1] + q[2] + q[3]) < 0.03, q
            assert max(abs(a - b) for a, b in zip(q, rest)) > 0.5, f"{q} is the rest pose"
    finally:
        server.stop()


def test_a_heated_servo_reads_hot_through_the_sdk_while_the_others_stay_cool():
    server = Server("--heat-servo", "3", "--heat-rate", "20")
    try:
        with server.sdk() as s:
            first = s.read(3, PRESENT_TEMPERATURE, 1)
            deadline = time.monotonic() + TIMEOUT_S
            temps, alarm = [first], 0
            while time.monotonic() < deadline:
                t, comm, err = s.packet.read1ByteTxRx(s.port, 3, PRESENT_TEMPERATURE)
                if comm == dxl.COMM_SUCCESS:
                    temps.append(t)
                    alarm = err
                if alarm & 0x04:  # the AX-12A's overheating bit
                    break
                time.sleep(0.05)
            assert alarm & 0x04, f"no overheating alarm; temperatures {temps}"
            assert temps[-1] >= first + 20, temps
            cool = s.read(1, PRESENT_TEMPERATURE, 1)
            assert abs(cool - first) < 5, (cool, first)
    finally:
        server.stop()
