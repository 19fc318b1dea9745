"""The simulator's real-servo habits seen by ROBOTIS's own DynamixelSDK over `sim serve`:
factory-fresh servos plugged in one at a time, the USB adapter's latency timer, a servo
that heats up until it raises its overheating alarm.

The binary is $ARM_CLI, or target/release/arm-cli.
"""

import time

import re
import subprocess

from sdk_helper import Sdk, dxl, release_arm_cli, sdk_oracle, serve, stop  # noqa: F401 (the fixture)


class Server(Sdk):
    """`arm-cli sim serve ARGS` on a pseudo-terminal, with the SDK's port and packet handlers."""

    def __init__(self, *args: str):
        self.proc, path = serve(*args)
        super().__init__(path)

    def __exit__(self, *exc):
        super().__exit__(*exc)
        stop(self.proc)


def test_factory_fresh_servos_answer_as_id_1_one_at_a_time():
    with Server("--factory-fresh", "4", "--plug", "3") as s:
        model, comm, err = s.packet.ping(s.port, 1)
        assert comm == dxl.COMM_SUCCESS and model == 12, s.packet.getTxRxResult(comm)
        # Factory return delay: 250 (500 us); angle limits the whole range.
        delay, comm, _ = s.packet.read1ByteTxRx(s.port, 1, 5)
        assert comm == dxl.COMM_SUCCESS and delay == 250
        assert s.packet.ping(s.port, 2)[1] != dxl.COMM_SUCCESS
        # Give it its arm ID: it answers there and no longer as ID 1.
        comm, _ = s.packet.write1ByteTxRx(s.port, 1, 3, 3)
        assert s.packet.ping(s.port, 3)[1] == dxl.COMM_SUCCESS
        assert s.packet.ping(s.port, 1)[1] != dxl.COMM_SUCCESS


def median_ping_s(s: Server, n: int = 25) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        assert s.packet.ping(s.port, 1)[1] == dxl.COMM_SUCCESS
        times.append(time.perf_counter() - t0)
    return sorted(times)[n // 2]


def test_the_latency_timer_slows_every_round_trip(monkeypatch):
    # The SDK waits twice its LATENCY_TIMER (16 ms) for a reply; leave room for a busy machine.
    monkeypatch.setattr(dxl.port_handler, "LATENCY_TIMER", 100)
    with Server() as fast:
        quick = median_ping_s(fast)
    with Server("--latency-timer-ms", "16") as slow:
        held = median_ping_s(slow)
    # Each reply waits for the adapter's next 16 ms tick: 8 ms on average.
    assert held > 0.006 and held > quick + 0.004, (quick, held)


def test_the_toolkit_works_through_a_16_ms_latency_timer():
    # The FTDI adapter's default (most students' USB2Dynamixel / U2D2): slower, not broken.
    proc, path = serve("--latency-timer-ms", "16")
    try:
        scan = subprocess.run(
            [release_arm_cli(), "scan", "--port", path],
            capture_output=True, text=True, timeout=120,
        )
        assert scan.returncode == 0, scan.stdout + scan.stderr
        ids = [int(m) for m in re.findall(r"ID\s+(\d+)", scan.stdout)]
        assert ids == [1, 2, 3, 4], scan.stdout
    finally:
        stop(proc)


def test_a_heating_servo_raises_its_overheating_alarm():
    # 10 deg C/s: about 4 s from 32 to 70 deg C, so that a slow start on a loaded machine
    # still sees it cool first; the wait ends as soon as the alarm shows.
    with Server("--heat-servo", "2", "--heat-rate", "10") as s:
        temps, err = [], 0
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            t, comm, err = s.packet.read1ByteTxRx(s.port, 2, 43)
            if comm == dxl.COMM_SUCCESS:
                temps.append(t)
            if err & 0x04:
                break
            time.sleep(0.1)
        assert err & 0x04, f"no overheating bit; temperatures {temps}"
        # AX-12A: the alarm comes at the Temperature Limit (70 deg C by default).
        assert temps[-1] >= 70 > temps[0], temps
        # The other servos are fine.
        _, comm, err1 = s.packet.read1ByteTxRx(s.port, 1, 43)
        assert comm == dxl.COMM_SUCCESS and err1 & 0x04 == 0
