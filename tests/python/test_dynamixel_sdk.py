"""ROBOTIS's own DynamixelSDK (PyPI `dynamixel-sdk`) against `arm-cli sim serve`.

The simulator is served on a pseudo-terminal; the SDK opens it like a USB adapter and must
ping, read, write, sync-write and (Protocol 2.0) sync-read the simulated arm.
The binary is $ARM_CLI, or target/release/arm-cli (`make test` builds it first).
"""

import importlib.metadata
import os
import signal
import subprocess
import time

import pytest

from armcli_helper import release_arm_cli as arm_cli
from sdk_helper import dxl, open_port, sdk_oracle, serve, stop  # noqa: F401 (the fixture)

IDS = (1, 2, 3, 4)


class Server:
    """`arm-cli sim serve --protocol P`; `stop` checks that it exits cleanly."""

    def __init__(self, protocol: int):
        self.proc, self.path = serve("--protocol", str(protocol))

    def stop(self) -> str:
        err = stop(self.proc)
        assert self.proc.returncode == 0, err
        return err


def ok(result, packet):
    """Unpack an SDK (value, comm, error) or (comm, error) result; fail on a comm error."""
    *value, comm, error = result
    assert comm == dxl.COMM_SUCCESS, packet.getTxRxResult(comm)
    return (value[0] if value else None), error


def connect(server: Server, protocol: float, model: int):
    """The SDK's port and packet handler of `protocol` on `server`, once every servo of
    the arm has answered a ping as `model`, without an error."""
    port = open_port(server.path)
    ph = dxl.PacketHandler(protocol)
    for i in IDS:
        assert ok(ph.ping(port, i), ph) == (model, 0)
    return port, ph


@pytest.fixture
def v1_server():
    s = Server(1)
    yield s
    s.stop()


@pytest.fixture
def v2_server():
    s = Server(2)
    yield s
    s.stop()


def test_protocol1_ax12a_arm(v1_server):
    port, ph = connect(v1_server, 1.0, model=12)
    # No servo 9.
    _, comm, _ = ph.ping(port, 9)
    assert comm != dxl.COMM_SUCCESS
    # Read: the AX-12A's Return Delay Time default is 250 (500 us), the centre is 512.
    assert ok(ph.read1ByteTxRx(port, 2, 5), ph) == (250, 0)
    pos, _ = ok(ph.read2ByteTxRx(port, 1, 36), ph)
    assert abs(pos - 512) <= 3
    # Writes: the course template (compliance margins 0 and slopes 32, 2 bytes at 26 and 27).
    for i in IDS:
        assert ok(ph.writeTxRx(port, i, 26, 2, [0, 0]), ph)[1] == 0
        assert ok(ph.writeTxRx(port, i, 27, 2, [0, 32]), ph)[1] == 0
        assert ok(ph.write2ByteTxRx(port, i, 32, 100), ph)[1] == 0
        assert ok(ph.write1ByteTxRx(port, i, 24, 1), ph)[1] == 0
    assert ok(ph.readTxRx(port, 3, 26, 4), ph)[0] == [0, 0, 32, 32]
    # A read-only register: the servo's range error bit.
    _, err = ok(ph.write2ByteTxRx(port, 1, 36, 100), ph)
    assert err & 0x08
    # Sync write of goal positions; the servos move there.
    goals = {1: 600, 2: 450, 3: 530, 4: 500}
    sw = dxl.GroupSyncWrite(port, ph, 30, 2)
    for i, g in goals.items():
        assert sw.addParam(i, [dxl.DXL_LOBYTE(g), dxl.DXL_HIBYTE(g)])
    assert sw.txPacket() == dxl.COMM_SUCCESS
    for i, g in goals.items():
        assert ok(ph.read2ByteTxRx(port, i, 30), ph)[0] == g
    deadline = time.time() + 5
    while time.time() < deadline:
        at = [ok(ph.read2ByteTxRx(port, i, 36), ph)[0] for i in IDS]
        if all(abs(a - goals[i]) <= 6 for a, i in zip(at, IDS)):
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"servos did not reach {goals}: at {at}")
    port.closePort()


def test_protocol2_xl430_arm(v2_server):
    port, ph = connect(v2_server, 2.0, model=1060)
    found, comm = ph.broadcastPing(port)
    assert comm == dxl.COMM_SUCCESS
    assert sorted(found) == list(IDS)
    pos, _ = ok(ph.read4ByteTxRx(port, 1, 132), ph)
    assert abs(pos - 2048) <= 5
    # Torque on, then the EEPROM is locked: access error (7).
    for i in IDS:
        assert ok(ph.write1ByteTxRx(port, i, 64, 1), ph)[1] == 0
    _, err = ok(ph.write1ByteTxRx(port, 1, 9, 10), ph)
    assert err & 0x7F == 7
    # Sync write goals, sync read positions.
    goals = {1: 2300, 2: 1900, 3: 2100, 4: 2000}
    sw = dxl.GroupSyncWrite(port, ph, 116, 4)
    for i, g in goals.items():
        assert sw.addParam(i, list(g.to_bytes(4, "little")))
    assert sw.txPacket() == dxl.COMM_SUCCESS
    sr = dxl.GroupSyncRead(port, ph, 132, 4)
    for i in IDS:
        assert sr.addParam(i)
    deadline = time.time() + 5
    while time.time() < deadline:
        assert sr.txRxPacket() == dxl.COMM_SUCCESS
        assert all(sr.isAvailable(i, 132, 4) for i in IDS)
        at = {i: sr.getData(i, 132, 4) for i in IDS}
        if all(abs(at[i] - goals[i]) <= 10 for i in IDS):
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"servos did not reach {goals}: at {at}")
    # The SDK sends this write without byte stuffing (FF FF FD in the data); the simulator
    # accepts it, stores the value, and warns.
    for i in IDS:
        assert ok(ph.write1ByteTxRx(port, i, 64, 0), ph)[1] == 0
    assert ok(ph.write4ByteTxRx(port, 1, 20, 0xFFFDFFFF), ph)[1] == 0
    assert ok(ph.read4ByteTxRx(port, 1, 20), ph)[0] == 0xFFFDFFFF
    port.closePort()
    err = v2_server.stop()
    if importlib.metadata.version("dynamixel-sdk") == "4.1.0":
        # 4.1.0's txPacket drops addStuffing's result.
        assert "without byte stuffing" in err, err
    v2_server.stop = lambda: ""


def test_arm_cli_scan_through_the_pty(v1_server):
    """`arm-cli scan --port` (this project's own serial transport) finds the served arm."""
    out = subprocess.run(
        [arm_cli(), "scan", "--port", v1_server.path, "--protocol", "both", "--max-id", "8"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if "AX-12A" in line]
    assert [int(line.split("ID")[1].split()[0]) for line in lines] == list(IDS), out.stdout
    assert all("Protocol 1.0" in line for line in lines)


def test_arm_cli_calibrate_recovers_a_mis_mounted_arm(tmp_path):
    out_file = tmp_path / "cal.toml"
    out = subprocess.run(
        [arm_cli(), "calibrate", "joints", "--sim", "--mis-mounted", "--out", str(out_file)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    import tomllib

    cal = tomllib.loads(out_file.read_text())
    # The simulator's mis-mount: centres 512 + (31, -17, 44, -9), joints 2 and 3 reversed.
    assert [j["centre_ticks"] for j in cal["joints"]] == [543.0, 495.0, 556.0, 503.0]
    assert [j["direction"] for j in cal["joints"]] == [1, -1, -1, 1]
    # Without hands on a real arm nothing moves: the procedure refuses with a clear error.
    out = subprocess.run(
        [arm_cli(), "calibrate", "joints", "--out", str(out_file)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode != 0 and "--port" in out.stderr


def flood_without_reading(path: str, seconds: float = 0.5) -> None:
    """Write pings as fast as the pty takes them and never read a reply."""
    ping = bytes([0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]) * 500
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                os.write(fd, ping)
            except BlockingIOError:
                time.sleep(0.001)
    finally:
        os.close(fd)


def test_sim_serve_never_blocks_on_a_client_that_does_not_read():
    """A client that floods pings and leaves without reading: the server still answers the
    next client, and Ctrl-C stops it at once. Started without a controlling terminal (as
    under `setsid`), the pty must not become one (O_NOCTTY): a clean exit, not SIGHUP."""
    proc, path = serve("--protocol", "1", start_new_session=True)
    try:
        flood_without_reading(path)
        port = open_port(path)
        ph = dxl.PacketHandler(1.0)
        # The server works through the flood's requests at the wire's speed first: the next
        # client is answered once that backlog is gone (seconds at most, on a loaded machine).
        deadline = time.monotonic() + 10.0
        while True:
            try:
                result = ph.ping(port, 3)
            except IndexError:  # the SDK's ping on a stray reply from the flood
                result = (0, dxl.COMM_RX_CORRUPT, 0)
            if result[1] == dxl.COMM_SUCCESS or time.monotonic() > deadline:
                break
            time.sleep(0.05)
            port.clearPort()
        model, error = ok(result, ph)
        assert (model, error) == (12, 0)
        port.closePort()
        flood_without_reading(path)
        asked = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=5)
        assert time.monotonic() - asked < 2.0, "Ctrl-C took too long"
        assert proc.returncode == 0, (proc.returncode, err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_arm_cli_scan_fails_when_nothing_answers():
    master, slave = os.openpty()  # a port with nothing behind it
    try:
        out = subprocess.run(
            [arm_cli(), "scan", "--port", os.ttyname(slave), "--protocol", "1", "--max-id", "3"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        os.close(slave)
        os.close(master)
    assert out.returncode != 0, out
    assert "no servo answered" in out.stderr, out.stderr


@pytest.mark.parametrize("baud", ["1", "12345", "4000000000"])
def test_arm_cli_scan_refuses_an_unsupported_baud_rate_at_once(baud):
    start = time.monotonic()
    out = subprocess.run(
        [arm_cli(), "scan", "--sim", "1", "--baud", baud], capture_output=True, text=True, timeout=60
    )
    assert out.returncode != 0, out
    assert f"baud rate {baud} bit/s" in out.stderr and "57600" in out.stderr, out.stderr
    assert time.monotonic() - start < 5.0
