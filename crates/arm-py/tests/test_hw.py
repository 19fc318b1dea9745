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
