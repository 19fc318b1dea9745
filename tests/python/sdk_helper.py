"""ROBOTIS's DynamixelSDK (PyPI `dynamixel-sdk`), the oracle of the tests that drive
`arm-cli sim serve` with it, and the server on its pseudo-terminal.

A test module imports `sdk_oracle` (an autouse fixture: without the SDK its tests fail,
naming the install command, rather than skip) and `dxl`, the SDK or None."""

import signal
import subprocess

import pytest

from armcli_helper import release_arm_cli

try:
    import dynamixel_sdk as dxl
except ImportError as e:  # the oracle of these tests: without it they must fail, not skip
    dxl = None
    MISSING_SDK = f"{e}; install it with `.venv/bin/pip install -r requirements-dev.txt`"


@pytest.fixture(autouse=True)
def sdk_oracle():
    if dxl is None:
        pytest.fail(f"dynamixel_sdk is missing ({MISSING_SDK})")


def serve(*args: str, **popen) -> tuple[subprocess.Popen, str]:
    """Start `arm-cli sim serve ARGS` (text pipes; `popen`: more Popen arguments): the
    process and the pseudo-terminal it serves on, the first line it prints. Fails the test
    when that line is no /dev/ path."""
    proc = subprocess.Popen(
        [release_arm_cli(), "sim", "serve", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **popen,
    )
    line = proc.stdout.readline().strip()
    if not line.startswith("/dev/"):
        proc.kill()
        pytest.fail(f"sim serve printed {line!r}, stderr: {proc.stderr.read()}")
    return proc, line


def stop(proc: subprocess.Popen, timeout: float = 10) -> str:
    """Stop the server with Ctrl-C (SIGINT): its standard error. Fails the test when it
    does not stop within `timeout` s."""
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("sim serve did not stop on Ctrl-C (SIGINT)")
    return err


def open_port(path: str):
    """The SDK's PortHandler open on `path` at 1 Mbps."""
    port = dxl.PortHandler(path)
    assert port.openPort(), f"the SDK cannot open {path}"
    assert port.setBaudRate(1_000_000)
    return port


class Sdk:
    """ROBOTIS's PortHandler on the pseudo-terminal `path` at 1 Mbps (closed on leaving a
    `with` block) and its Protocol 1.0 PacketHandler `packet`."""

    def __init__(self, path: str):
        self.port = open_port(path)
        self.packet = dxl.PacketHandler(1.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.port.closePort()
