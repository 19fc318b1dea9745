"""The bus and the arm on the in-process simulator (virtual clock, no hardware)."""

import numpy as np
import pytest

import armcore as ac


@pytest.mark.parametrize("protocol", [1, 2])
def test_bus_ping_scan_read_write(protocol):
    with ac.Bus.simulated(protocol) as bus:
        assert bus.ping(1)["id"] == 1
        found = bus.scan([1, 2, 3, 4, 5, 6])
        assert [f["id"] for f in found] == [1, 2, 3, 4]
        assert all(f["protocol"] == protocol for f in found)
        with pytest.raises(ac.BusTimeout) as e:
            bus.ping(9)
        assert e.value.id == 9 and isinstance(e.value, ac.BusError) and isinstance(e.value, ac.ArmError)


def test_bus_register_roundtrip_on_ax12a():
    # AX-12A control table (spec/ARM.md): Goal Position 30/2, Torque Enable 24/1.
    with ac.Bus.simulated(1) as bus:
        bus.write(2, 24, bytes([1]))
        assert bus.read(2, 24, 1) == bytes([1])
        bus.write(2, 30, (600).to_bytes(2, "little"))
        assert int.from_bytes(bus.read(2, 30, 2), "little") == 600
        with pytest.raises(ValueError, match="^length: "):
            bus.read(2, 30, 0)


def test_group_reads_and_writes_on_ax12a():
    # Protocol 1.0: sync write of Goal Position (30/2) to four servos in one packet; group
    # reads fall back to one read per servo; sync and bulk reads do not exist.
    with ac.Bus.simulated(1) as bus:
        goals = {1: 500, 2: 520, 3: 480, 4: 530}
        bus.sync_write(30, {i: g.to_bytes(2, "little") for i, g in goals.items()})
        got = bus.read_group(30, 2, [1, 2, 3, 4])
        assert list(got) == [1, 2, 3, 4]
        assert {i: int.from_bytes(b, "little") for i, b in got.items()} == goals
        assert bus.read_group(30, 2, [4, 2], mode="each") == {4: got[4], 2: got[2]}
        with pytest.raises(ac.BusError, match="Protocol 1.0|1.0"):
            bus.read_group(30, 2, [1, 2], mode="sync")
        with pytest.raises(ac.BusError):
            bus.bulk_read([(1, 30, 2)])
        # Registered write: staged, applied by action.
        bus.reg_write(3, 30, (600).to_bytes(2, "little"))
        assert int.from_bytes(bus.read(3, 30, 2), "little") == 480
        bus.action()
        assert int.from_bytes(bus.read(3, 30, 2), "little") == 600


def test_group_reads_on_xl430():
    # Protocol 2.0: Goal Position 116/4, Present Position 132/4, Torque Enable 64/1.
    with ac.Bus.simulated(2) as bus:
        goals = {1: 2000, 2: 2100, 3: 1900, 4: 2050}
        bus.sync_write(116, {i: g.to_bytes(4, "little") for i, g in goals.items()})
        for mode in ["auto", "sync", "fast", "each"]:
            got = bus.read_group(116, 4, [1, 2, 3, 4], mode=mode)
            assert {i: int.from_bytes(b, "little") for i, b in got.items()} == goals, mode
        for fast in [False, True]:
            parts = bus.bulk_read([(2, 116, 4), (4, 64, 1), (1, 132, 4)], fast=fast)
            assert [len(p) for p in parts] == [4, 1, 4]
            assert int.from_bytes(parts[0], "little") == 2100
            assert parts[1] == bytes([0])
        bus.reboot(2)


def test_group_arguments_are_checked():
    with ac.Bus.simulated(2) as bus:
        for bad, field in [
            ({}, "data"),
            ({1: b"\x01\x02", 2: b"\x01"}, "data"),
            ({1: b""}, "data"),
            ({300: b"\x01"}, "data"),
            ({254: b"\x01"}, "ids"),
            ({"one": b"\x01"}, "data"),
        ]:
            with pytest.raises(ValueError, match=f"^{field}: "):
                bus.sync_write(116, bad)
        with pytest.raises(ValueError, match="^ids: "):
            bus.read_group(116, 4, [])
        with pytest.raises(ValueError, match="^ids: "):
            bus.read_group(116, 4, [1, 1])
        with pytest.raises(ValueError, match="^mode: "):
            bus.read_group(116, 4, [1], mode="quick")
        with pytest.raises(ValueError, match="^length: "):
            bus.read_group(116, 0, [1])
        with pytest.raises(ValueError, match="^entries: "):
            bus.bulk_read([])
        with pytest.raises(ac.BusTimeout):
            bus.read_group(116, 4, [1, 9])


def test_closed_bus_raises():
    bus = ac.Bus.simulated(1)
    bus.close()
    with pytest.raises(ac.ArmError, match="closed"):
        bus.ping(1)


@pytest.mark.parametrize("protocol", [1, 2])
def test_arm_moves_and_reports(protocol):
    goal = np.array([0.2, 1.3, -1.2, 0.1])
    with ac.Arm.simulated(protocol) as arm:
        assert arm.is_simulated
        # Default calibration: every servo at its centre is q = (0, pi/2, 0, 0).
        np.testing.assert_allclose(arm.positions(), [0.0, np.pi / 2, 0.0, 0.0], atol=0.01)
        arm.torque_on()
        t0 = arm.now()
        rep = arm.move_to(goal, 2.0)
        assert arm.now() - t0 == pytest.approx(2.0, abs=0.1)
        assert rep["cycles"] == rep["planned_cycles"] > 50 and rep["failed_cycles"] == 0
        arm.wait(1.0)
        # Within a few servo ticks (0.29 deg AX-12A, 0.088 deg XL430) plus compliance.
        np.testing.assert_allclose(arm.positions(), goal, atol=0.03)
        s = arm.state()
        assert set(s) == {"q", "qd", "load", "temperature_c", "voltage_v"}


def test_arm_follows_a_planned_trajectory():
    p = ac.plan()
    rate = (len(p.t) - 1) / p.t[-1]
    with ac.Arm.simulated(1) as arm:
        arm.torque_on()
        arm.move_to(p.q[0], 2.0)
        rep = arm.follow(p.q, rate)
        assert rep["cycles"] == len(p.t)
        assert np.all(rep["max_following_error"] < 0.2)


def test_arm_follows_a_function_of_time():
    start = np.array([0.0, 1.3, -1.2, 0.1])

    def wave(t):
        return start + np.array([0.3 * np.sin(t), 0.0, 0.2 * (1 - np.cos(t)), 0.0])

    with ac.Arm.simulated(2) as arm:
        arm.torque_on()
        arm.move_to(start, 2.0)
        rep = arm.follow(wave, 50.0, duration=3.0)
        assert rep["cycles"] == 151 and rep["failed_cycles"] == 0
        assert np.all(rep["max_following_error"] < 0.1)
        np.testing.assert_allclose(arm.positions(), wave(3.0), atol=0.05)
        # A function needs a duration; samples take none; bad returns name the time.
        with pytest.raises(ValueError, match="^duration: "):
            arm.follow(wave, 50.0)
        with pytest.raises(ValueError, match="^duration: "):
            arm.follow(np.array([start, start]), 50.0, duration=1.0)
        with pytest.raises(ValueError, match="^trajectory: at t = 0"):
            arm.follow(lambda t: [0.0, 1.0], 50.0, duration=1.0)
        with pytest.raises(ZeroDivisionError):
            arm.follow(lambda t: 1 / 0, 50.0, duration=1.0)
        # Limits are checked over the whole function before anything moves.
        before = arm.positions()
        with pytest.raises(ac.JointLimitError):
            arm.follow(lambda t: start + [0.0, 0.0, 0.0, 3.0 * t], 50.0, duration=1.0)
        np.testing.assert_allclose(arm.positions(), before, atol=0.01)


def test_limits_checked_before_anything_moves():
    with ac.Arm.simulated(1) as arm:
        arm.torque_on()
        before = arm.positions()
        with pytest.raises(ac.JointLimitError) as e:
            arm.command([0.0, -1.0, 0.0, 0.0])
        assert e.value.joint == 2
        arm.wait(0.5)
        np.testing.assert_allclose(arm.positions(), before, atol=0.01)
        with pytest.raises(ValueError, match="^q: "):
            arm.command([0.0, np.nan, 0.0, 0.0])


def test_leaving_the_block_turns_torque_off():
    arm = ac.Arm.simulated(1)
    with arm:
        arm.torque_on()
    with pytest.raises(ac.ArmError, match="closed"):
        arm.positions()


def test_bad_protocol_and_missing_calibration_file():
    with pytest.raises(ValueError, match="^protocol: "):
        ac.Arm.simulated(3)
    with pytest.raises(ac.CalibrationError):
        ac.Arm.open(None, calibration="/nonexistent/calibration.toml")
