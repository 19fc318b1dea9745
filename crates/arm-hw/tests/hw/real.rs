//! The real servos' habits in the simulator, and what the toolkit does about them:
//! set-up from factory-fresh servos, the doctor's findings, the health watch.

use arm_core::Joints;
use arm_hw::arm::{Arm, ArmError, Calibration, FollowOptions, OnAlarm};
use arm_hw::bus::Bus;
use arm_hw::doctor::{self, Report};
use arm_hw::health::Cause;
use arm_hw::protocol::Protocol;
use arm_hw::setup::{self, Question};
use arm_hw::sim::{Motion, ServoBus, SimTransport, Stuck, Supply};
use arm_hw::tables::{Model, ax12a};

fn yes(_: &Question, _: &setup::ServoInfo) -> bool {
    true
}

/// Set up every joint of `cal` on `t`, one servo plugged in at a time; returns the
/// transport and the number of EEPROM writes made.
fn set_up_all(mut t: SimTransport, cal: &Calibration) -> (SimTransport, usize) {
    let mut writes = 0;
    for j in 0..4 {
        t.sim().plug_only(Some(j));
        let (back, out) = setup::set_up_joint(t, cal, j, false, yes).unwrap();
        t = back;
        writes += out.written.len();
        assert_eq!(out.now.id, cal.joints[j].id);
        assert_eq!(out.now.return_delay_us(), 0);
        assert_eq!(out.now.baud, cal.baud);
        let c = out.centred_at.expect("centred");
        let centre = cal.joints[j].centre_ticks;
        let tol = f64::from(cal.joints[j].model.position_range_ticks().1 + 1) / 1024.0 * 3.0;
        assert!((f64::from(c) - centre).abs() <= tol, "joint {j}: at {c}");
    }
    (t, writes)
}

#[test]
fn factory_fresh_servos_are_set_up_once_and_a_second_run_writes_nothing() {
    for model in Model::ALL {
        let cal = Calibration::course(model.protocol());
        // Set up servos arrive as ID 1 at the factory's baud rate (57600 for the XL430).
        let fresh = ServoBus::factory_fresh(model, 4);
        assert!(fresh.servos().iter().all(|s| s.id() == 1));
        let (t, writes) = set_up_all(SimTransport::new(fresh, 9_600), &cal);
        let roles = model.roles();
        for (j, s) in t.sim_ref().servos().iter().enumerate() {
            assert_eq!(s.id(), cal.joints[j].id, "{model}");
            assert_eq!(s.baud(), 1_000_000, "{model}");
            assert_eq!(s.return_delay_s(), 0.0, "{model}");
            for r in model.table() {
                assert!(
                    s.eeprom_writes(r) <= 1,
                    "{model} joint {}: {} written {} times",
                    j + 1,
                    r.name,
                    s.eeprom_writes(r)
                );
            }
            let t = setup::target(&cal, j);
            assert_eq!(s.get(&roles.min_position), t.min_ticks);
            assert_eq!(s.get(&roles.max_position), t.max_ticks);
        }
        assert!(writes >= 4 * 3, "{model}: only {writes} writes");
        let before = eeprom_writes(t.sim_ref());
        let (t2, again) = set_up_all(t, &cal);
        assert_eq!(again, 0, "{model}: the second run wrote");
        assert_eq!(before, eeprom_writes(t2.sim_ref()));
        // The set-up servos make the course arm.
        let mut t2 = t2;
        t2.sim().plug_only(None);
        assert!(Arm::new(Bus::new(t2, cal.protocol), cal.clone()).is_ok());
    }
}

#[test]
fn declined_writes_are_not_made_and_a_factory_reset_brings_back_id_1() {
    let cal = Calibration::course(Protocol::V1);
    let mut bus = ServoBus::factory_fresh(Model::Ax12a, 1);
    bus.servo_mut(1).unwrap().set(&ax12a::ID, 9);
    let (t, out) = setup::set_up_joint(SimTransport::new(bus, 1_000_000), &cal, 2, true, |q, _| {
        matches!(q, Question::FactoryReset { .. })
    })
    .unwrap();
    assert!(out.reset);
    assert_eq!(out.found.id, 9);
    assert!(out.written.is_empty() && !out.declined.is_empty());
    let s = &t.sim_ref().servos()[0];
    assert_eq!(s.id(), 1, "factory reset: ID 1");
    assert_eq!(s.eeprom_writes(&ax12a::ID), 0);
}

fn problems(r: &Report) -> Vec<String> {
    r.problems()
        .map(|f| format!("{}: {} | {}", f.topic, f.what, f.fix))
        .collect()
}

fn doctor_on(t: SimTransport, cal: &Calibration) -> Report {
    let bus = Bus::new(t, cal.protocol);
    doctor::examine(bus, cal, &doctor::Options::default())
        .unwrap()
        .0
}

#[test]
fn the_doctor_finds_nothing_on_a_healthy_arm_and_names_each_fault() {
    let cal = Calibration::course(Protocol::V1);
    // The course arm has been set up (return delay 0, limits written).
    let set_up = || {
        let mut t = SimTransport::course_arm(Protocol::V1);
        for j in 0..4 {
            let tg = setup::target(&cal, j);
            let s = t.sim().servo_mut(cal.joints[j].id).unwrap();
            s.set(&ax12a::RETURN_DELAY_TIME, 0);
            s.set(&ax12a::CW_ANGLE_LIMIT, tg.min_ticks);
            s.set(&ax12a::CCW_ANGLE_LIMIT, tg.max_ticks);
        }
        t
    };
    let healthy = doctor_on(set_up(), &cal);
    assert!(problems(&healthy).is_empty(), "{:?}", healthy.findings);
    assert_eq!((healthy.pings, healthy.ping_failures), (1000, 0));
    assert!(healthy.loop_rate_hz > 200.0, "{}", healthy.loop_rate_hz);
    // On the virtual clock: what the doctor costs on a real wire.
    assert!(
        healthy.rtt_us.0 > 50.0 && healthy.rtt_us.0 < 500.0,
        "{:?}",
        healthy.rtt_us
    );

    let expect = |r: &Report, topic: &str, words: &[&str]| {
        let found = r.problems().any(|f| {
            f.topic == topic
                && words
                    .iter()
                    .all(|w| f.what.contains(w) || f.fix.contains(w))
                && !f.fix.is_empty()
        });
        assert!(found, "{topic} {words:?} not in {:#?}", problems(r));
    };
    // A missing servo.
    let mut t = set_up();
    t.sim().remove(3);
    expect(
        &doctor_on(t, &cal),
        "joint 3",
        &["ID 3 does not answer", "cable"],
    );
    // The servos at another baud rate.
    let mut t = set_up();
    for s in 1..=4 {
        t.sim().servo_mut(s).unwrap().set(&ax12a::BAUD_RATE, 34);
    }
    expect(&doctor_on(t, &cal), "baud rate", &["57600 bps", "setup"]);
    // The FTDI default latency timer.
    let mut t = set_up();
    t.set_latency_timer_ms(16.0);
    let slow = doctor_on(t, &cal);
    expect(&slow, "latency", &["latency timer", "1 ms"]);
    expect(&slow, "loop rate", &["latency timer"]);
    assert!(slow.loop_rate_hz < 20.0, "{}", slow.loop_rate_hz);
    assert!(
        slow.pings < 1000,
        "the doctor stops pinging a slow adapter early"
    );
    // A hot servo.
    let mut t = set_up();
    t.sim().servo_mut(2).unwrap().set_temperature_c(69.0);
    expect(&doctor_on(t, &cal), "joint 2", &["hot", "cool"]);
    // A weak supply.
    let mut t = set_up();
    t.sim().set_supply(Supply {
        volts: 8.4,
        ohms: 0.0,
    });
    expect(&doctor_on(t, &cal), "joint 1", &["V, outside", "supply"]);
    // A wrong direction in the calibration: found from gravity where the pose tells.
    let mut t = set_up();
    t.sim().place(&Joints::new(0.0, 0.7, 0.4, 0.3));
    let mut wrong = cal.clone();
    wrong.joints[2].direction = -1;
    expect(
        &doctor_on(t, &wrong),
        "joint 3",
        &["direction", "calibrate"],
    );
}

#[test]
fn the_latency_timer_caps_the_loop_rate() {
    let mut rates = Vec::new();
    for ms in [0.0, 1.0, 16.0] {
        let mut t = SimTransport::course_arm(Protocol::V1);
        t.set_latency_timer_ms(ms);
        let mut arm =
            Arm::new(Bus::new(t, Protocol::V1), Calibration::course(Protocol::V1)).unwrap();
        arm.torque_on().unwrap();
        let q = arm.positions().unwrap();
        let t0 = arm.now();
        for _ in 0..50 {
            arm.command(&q).unwrap();
            arm.positions().unwrap();
        }
        rates.push(50.0 / (arm.now() - t0));
    }
    // Four reads a cycle, each waiting for a tick of the timer.
    assert!(rates[0] > 200.0, "{rates:?}");
    assert!(rates[1] < rates[0] && rates[1] > 100.0, "{rates:?}");
    assert!(rates[2] < 1000.0 / (4.0 * 16.0) * 1.1, "{rates:?}");
}

#[test]
fn a_follow_that_falls_behind_its_rate_says_so_and_why() {
    let mut warnings = Vec::new();
    for ms in [0.0, 16.0] {
        let mut t = SimTransport::course_arm(Protocol::V1);
        t.set_latency_timer_ms(ms);
        let mut arm =
            Arm::new(Bus::new(t, Protocol::V1), Calibration::course(Protocol::V1)).unwrap();
        arm.torque_on().unwrap();
        let q = arm.positions().unwrap();
        let r = arm
            .follow(|_| q, &FollowOptions::new(100.0, 1.0), |_| {})
            .unwrap();
        warnings.push((r.cycle_rate_hz(), r.rate_warning(100.0)));
    }
    let (fast, none) = &warnings[0];
    assert!(none.is_none() && *fast > 95.0, "{warnings:?}");
    let (slow, warned) = &warnings[1];
    let w = warned
        .as_deref()
        .expect("a warning at a 16 ms latency timer");
    assert!(*slow < 95.0, "{warnings:?}");
    assert!(
        w.contains("latency timer") && w.contains("--fix-latency"),
        "{w}"
    );
}

/// Hold the AX-12A servo of joint 1 (no gravity) at `goal` ticks from 512 and return where
/// it settles.
fn settle_ax(motion: Motion, goal: i32, margin: i32, moving_speed: i32) -> (f64, f64) {
    let mut bus = ServoBus::course_arm(Protocol::V1);
    bus.set_motion(motion);
    let s = bus.servo_mut(1).unwrap();
    s.set(&ax12a::CW_COMPLIANCE_MARGIN, margin);
    s.set(&ax12a::CCW_COMPLIANCE_MARGIN, margin);
    s.set(&ax12a::MOVING_SPEED, moving_speed);
    s.set(&ax12a::GOAL_POSITION, goal);
    s.set(&ax12a::TORQUE_ENABLE, 1);
    let mut top_speed: f64 = 0.0;
    for k in 1..=200 {
        bus.advance(0.01 * f64::from(k));
        let raw = bus.servos()[0].get(&ax12a::PRESENT_SPEED);
        top_speed = top_speed.max(ax12a::speed_rad_s(raw).abs());
    }
    (bus.servos()[0].position_ticks(), top_speed)
}

#[test]
fn ax12a_compliance_margin_and_moving_speed_as_the_manual_says() {
    // Within the margin the servo does not move at all.
    let (at, _) = settle_ax(Motion::Manual, 516, 6, 0);
    assert!((at - 512.0).abs() < 0.5, "{at}");
    // Beyond it, it settles within a few ticks (the dead band and the gears' friction).
    let (at, top) = settle_ax(Motion::Manual, 812, 1, 0);
    assert!((at - 812.0).abs() < 6.0 && (at - 812.0).abs() > 0.5, "{at}");
    // Moving Speed 0 is full speed: the no-load speed, 59 rpm at 12 V.
    let no_load = 59.0 * std::f64::consts::TAU / 60.0;
    assert!(top > 0.8 * no_load && top <= no_load * 1.01, "{top}");
    // Moving Speed 100 (11.1 rpm) caps it.
    let (_, slow) = settle_ax(Motion::Manual, 812, 1, 100);
    assert!(
        (slow - 100.0 * 0.111 * std::f64::consts::TAU / 60.0).abs() < 0.05,
        "{slow}"
    );
    // The ideal model reaches the goal.
    let (at, _) = settle_ax(Motion::Ideal, 812, 1, 0);
    assert!((at - 812.0).abs() < 1.0, "{at}");
}

#[test]
fn the_supply_sags_under_load() {
    let mut bus = ServoBus::course_arm(Protocol::V1);
    bus.set_motion(Motion::Manual);
    bus.set_supply(Supply {
        volts: 12.0,
        ohms: 1.0,
    });
    let v = |bus: &ServoBus| ax12a::voltage_v(bus.servos()[0].get(&ax12a::PRESENT_VOLTAGE));
    for s in 1..=4 {
        bus.servo_mut(s).unwrap().set(&ax12a::TORQUE_ENABLE, 1);
    }
    bus.advance(0.5);
    let holding = v(&bus);
    // Joint 1 (no gravity) sent far away: full drive, about 1.5 A from the supply.
    bus.servo_mut(1).unwrap().set(&ax12a::GOAL_POSITION, 1000);
    bus.advance(0.55);
    let moving = v(&bus);
    assert!(
        moving < holding - 0.8,
        "{moving} V moving, {holding} V holding"
    );
    bus.advance(2.0);
    assert!(v(&bus) > moving + 0.6, "{} V after the move", v(&bus));
}

#[test]
fn a_heating_servo_stops_the_run_within_one_cycle_and_no_goal_follows() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).unwrap();
        arm.torque_on().unwrap();
        let q0 = arm.positions().unwrap();
        assert!(arm.sim().heat(3, 20.0));
        let goals_at = std::cell::Cell::new(0u64);
        let wave = move |t: f64| q0 + Joints::new(0.2 * (t * 1.5).sin(), 0.0, 0.0, 0.0);
        let mut last_t = 0.0;
        let err = arm
            .follow(wave, &FollowOptions::new(100.0, 10.0), |c| last_t = c.t)
            .unwrap_err();
        goals_at.set(arm.sim().stats().goal_writes);
        let (joint, id) = match &err.error {
            ArmError::Health(f) => {
                assert!(
                    matches!(f.cause, Cause::Overheating { .. }),
                    "{}",
                    err.error
                );
                (f.joint, f.id)
            }
            ArmError::ServoAlarm { joint, id, .. } => (*joint, *id),
            other => panic!("{protocol}: {other}"),
        };
        assert_eq!((joint, id), (3, 3), "{protocol}");
        let msg = err.error.to_string();
        assert!(msg.contains("servo ID 3"), "{msg}");
        // Heated from about 32 deg C at 20 deg C/s: the limit (70/72) less the 3 deg C margin
        // is reached after about 1.8 s; the watch looks at least once a second.
        assert!(
            last_t > 1.5 && last_t < 3.2,
            "{protocol}: stopped at {last_t}"
        );
        // Nothing more is sent: no command, no hold.
        assert!(arm.command(&q0).is_err());
        arm.safe_stop(arm_hw::arm::OnError::Hold);
        assert_eq!(arm.sim().stats().goal_writes, goals_at.get(), "{protocol}");
        // Recovering is one call once it has cooled.
        arm.sim().heat(3, 0.0);
        arm.sim().servo_mut(3).unwrap().set_temperature_c(40.0);
        arm.clear_alarms().unwrap();
        arm.torque_on().unwrap();
        assert!(arm.command(&q0).is_ok());
    }
}

#[test]
fn an_overload_is_recovered_in_one_call_without_an_arm() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let cal = Calibration::course(protocol);
        let mut t = SimTransport::course_arm(protocol);
        t.sim()
            .servo_mut(2)
            .unwrap()
            .raise(arm_hw::sim::Alarm::Overload);
        assert!(
            Arm::new(
                Bus::new(SimTransport::course_arm(protocol), protocol),
                cal.clone()
            )
            .is_ok()
        );
        let mut bus = Bus::new(t, protocol);
        let done = arm_hw::health::recover(&mut bus, &cal).unwrap();
        assert_eq!(done.len(), 1, "{done:?}");
        let line = done[0].to_string();
        assert!(done[0].still.is_none(), "{line}");
        assert!(
            line.contains("servo ID 2") && line.contains("overload") && line.contains("cleared"),
            "{line}"
        );
        assert!(Arm::new(bus, cal).is_ok(), "{protocol}");
    }
}

#[test]
fn an_alarm_that_stays_after_clearing_is_reported_as_not_cleared() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let cal = Calibration::course(protocol);
        let mut t = SimTransport::course_arm(protocol);
        let s = t.sim().servo_mut(3).unwrap();
        s.set_stuck(Stuck {
            alarm: true,
            ..Stuck::default()
        });
        s.raise(arm_hw::sim::Alarm::Overload);
        let mut bus = Bus::new(t, protocol);
        let done = arm_hw::health::recover(&mut bus, &cal).unwrap();
        assert_eq!(done.len(), 1, "{done:?}");
        let line = done[0].to_string();
        assert!(done[0].still.is_some(), "{protocol}: {line}");
        assert!(
            line.contains("NOT cleared") && line.contains("servo ID 3"),
            "{line}"
        );
        // The arm's own clearing says the same.
        let mut arm = Arm::simulated(protocol).unwrap();
        let s = arm.sim().servo_mut(3).unwrap();
        s.set_stuck(Stuck {
            alarm: true,
            ..Stuck::default()
        });
        s.raise(arm_hw::sim::Alarm::Overload);
        let e = arm.clear_alarms().unwrap_err();
        assert!(matches!(e, ArmError::ServoAlarm { id: 3, .. }), "{e}");
    }
}

#[test]
fn an_eeprom_write_that_does_not_take_fails_the_set_up() {
    for model in Model::ALL {
        let cal = Calibration::course(model.protocol());
        let mut fresh = ServoBus::factory_fresh(model, 1);
        fresh.servo_mut(1).unwrap().set_stuck(Stuck {
            eeprom: true,
            ..Stuck::default()
        });
        let t = SimTransport::new(fresh, 1_000_000);
        let e = match setup::set_up_joint(t, &cal, 0, false, yes) {
            Ok((_, out)) => panic!("{model}: set-up said done: {out:?}"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains("did not take") || e.contains("does not answer"),
            "{model}: {e}"
        );
    }
}

/// Every EEPROM write the simulated servos have taken, per servo.
fn eeprom_writes(sim: &ServoBus) -> Vec<u32> {
    sim.servos()
        .iter()
        .map(|s| s.eeprom_writes_total())
        .collect()
}

/// A simulated course arm whose servos were set up (limits and return delay as the
/// profile says), by the set-up's own writes.
fn set_up_arm(protocol: Protocol) -> Arm<SimTransport> {
    let cal = Calibration::course(protocol);
    let mut arm = Arm::simulated(protocol).unwrap();
    let diffs = setup::eeprom_differences(arm.bus_mut(), &cal).unwrap();
    for (j, c) in &diffs {
        setup::apply(arm.bus_mut(), cal.joints[*j].model, cal.joints[*j].id, c).unwrap();
    }
    assert!(
        setup::eeprom_differences(arm.bus_mut(), &cal)
            .unwrap()
            .is_empty()
    );
    arm
}

#[test]
fn a_run_on_a_set_up_arm_writes_no_eeprom_and_a_mismatch_is_reported_not_written() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = set_up_arm(protocol);
        let before = eeprom_writes(arm.sim());
        assert!(
            before.iter().all(|&n| n > 0),
            "{protocol}: set up {before:?}"
        );
        arm.torque_on().unwrap();
        let q0 = arm.positions().unwrap();
        let wave = move |t: f64| q0 + Joints::new(0.2 * t.sin(), -0.1 * t.sin(), 0.0, 0.0);
        arm.follow(wave, &FollowOptions::new(50.0, 2.0), |_| {})
            .unwrap();
        arm.release(true, OnAlarm::ServoOff).unwrap();
        arm.torque_on().unwrap();
        assert_eq!(
            eeprom_writes(arm.sim()),
            before,
            "{protocol}: a run wrote EEPROM"
        );
        assert!(arm.servo_limit_differences().unwrap().is_empty());

        // A profile with a narrower joint 1: reported, not written, until asked.
        let mut cal = Calibration::course(protocol);
        cal.joints[0].min = -1.0;
        let t = std::mem::replace(
            arm.bus_mut().transport_mut(),
            SimTransport::course_arm(protocol),
        );
        let mut arm = Arm::new(Bus::new(t, protocol), cal.clone()).unwrap();
        arm.torque_on().unwrap();
        assert_eq!(
            eeprom_writes(arm.sim()),
            before,
            "{protocol}: torque on wrote EEPROM"
        );
        let d = arm.servo_limit_differences().unwrap();
        assert_eq!(d.len(), 1, "{protocol}: {d:?}");
        let (j, now, want) = (d[0].joint, d[0].servo_ticks, d[0].wanted_ticks);
        assert_eq!(j, 0);
        // The low limit moves up by 1.6 rad (2.6 - 1.0) worth of ticks, the high one stays.
        let per_rad = match protocol {
            Protocol::V1 => 1023.0 / 300.0_f64.to_radians(),
            Protocol::V2 => 4096.0 / std::f64::consts::TAU,
        };
        assert!(
            (f64::from(want.0 - now.0) - 1.6 * per_rad).abs() <= 1.0,
            "{d:?}"
        );
        assert_eq!(want.1, now.1);
        let text = setup::eeprom_differences(arm.bus_mut(), &cal).unwrap();
        assert_eq!(text.len(), 1, "{text:?}");
        // With consent: written once, then nothing differs.
        arm.torque_off().unwrap();
        arm.write_servo_limits().unwrap();
        let after = eeprom_writes(arm.sim());
        assert_eq!(after[0], before[0] + 1, "{protocol}: {after:?}");
        assert_eq!(after[1..], before[1..]);
        assert!(arm.servo_limit_differences().unwrap().is_empty());
    }
}

/// Joint `j`'s servo position (ticks) and goal (ticks) on the simulator, as angles by the
/// course arm's mapping: centre 512 / 2048 at q_centre, direction +1.
fn servo_angles(arm: &mut Arm<SimTransport>, protocol: Protocol) -> ([f64; 4], [f64; 4]) {
    let (centre, rad_per_tick) = match protocol {
        Protocol::V1 => (512.0, 300.0_f64.to_radians() / 1023.0),
        Protocol::V2 => (2048.0, std::f64::consts::TAU / 4096.0),
    };
    let q_centre = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0];
    let goal = arm.calibration().joints[0].model.roles().goal_position;
    let s = arm.sim().servos();
    let at =
        core::array::from_fn(|j| q_centre[j] + (s[j].position_ticks() - centre) * rad_per_tick);
    let to = core::array::from_fn(|j| {
        q_centre[j] + (f64::from(s[j].get(&goal)) - centre) * rad_per_tick
    });
    (at, to)
}

fn torque(arm: &mut Arm<SimTransport>) -> Vec<bool> {
    let te = arm.calibration().joints[0].model.roles().torque_enable;
    arm.sim().servos().iter().map(|s| s.get(&te) != 0).collect()
}

#[test]
fn a_released_arm_goes_to_its_rest_pose_gently_then_goes_limp() {
    let rest = [0.3, 1.9, -1.8, -0.9];
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut cal = Calibration::course(protocol);
        cal.rest = Some(rest);
        let mut arm =
            Arm::new(Bus::new(SimTransport::course_arm(protocol), protocol), cal).unwrap();
        arm.torque_on().unwrap();
        let elsewhere = Joints::new(-0.5, 1.2, -0.4, 0.3);
        arm.move_to(&elsewhere, 2.0, None).unwrap();
        let t0 = arm.now();
        let r = arm.release(true, OnAlarm::ServoOff).unwrap();
        assert_eq!(r, arm_hw::arm::Released::Rested);
        let took = arm.now() - t0;
        // Joint 3 goes 1.4 rad: at a peak of 0.5 rad/s a quintic takes 1.4 * 1.875 / 0.5 s.
        assert!(took > 1.4 * 1.875 / 0.5, "{protocol}: {took} s");
        let (at, goal) = servo_angles(&mut arm, protocol);
        for j in 0..4 {
            assert!(
                (goal[j] - rest[j]).abs() < 0.01,
                "{protocol}: goal {goal:?}"
            );
            assert!((at[j] - rest[j]).abs() < 0.03, "{protocol}: at {at:?}");
        }
        assert_eq!(torque(&mut arm), [false; 4], "{protocol}");
        // Skipped: the arm holds where it is.
        arm.torque_on().unwrap();
        arm.move_to(&elsewhere, 2.0, None).unwrap();
        assert_eq!(
            arm.release(false, OnAlarm::ServoOff).unwrap(),
            arm_hw::arm::Released::Held
        );
        assert_eq!(torque(&mut arm), [true; 4], "{protocol}");
        let (at, _) = servo_angles(&mut arm, protocol);
        assert!((at[0] - elsewhere[0]).abs() < 0.03, "{protocol}: {at:?}");
    }
}

#[test]
fn a_health_fault_goes_limp_at_once_or_holds_without_the_rest_move() {
    for (on_alarm, limp) in [(OnAlarm::ServoOff, true), (OnAlarm::AsOnError, false)] {
        let mut arm = Arm::simulated(Protocol::V1).unwrap();
        arm.torque_on().unwrap();
        let q0 = arm.positions().unwrap();
        let aside = q0 + Joints::new(0.4, -0.3, 0.0, 0.0);
        arm.move_to(&aside, 1.5, None).unwrap();
        assert!(arm.sim().heat(2, 30.0));
        // Firmware that keeps its torque on when it overheats: what the arm does is ours.
        arm.sim().servo_mut(2).unwrap().set(&ax12a::SHUTDOWN, 0);
        // As the tasks drive: hold on an error, the alarm as configured.
        let mut opts = FollowOptions::new(50.0, 10.0);
        opts.on_error = arm_hw::arm::OnError::Hold;
        opts.on_alarm = on_alarm;
        let err = arm.follow(move |_| aside, &opts, |_| {}).unwrap_err();
        assert!(
            matches!(err.error, ArmError::Health(_) | ArmError::ServoAlarm { .. }),
            "{err}"
        );
        let goals = arm.sim().stats().goal_writes;
        let (at_before, goal_before) = servo_angles(&mut arm, Protocol::V1);
        let r = arm.release(true, on_alarm).unwrap();
        assert_eq!(
            r,
            if limp {
                arm_hw::arm::Released::Limp
            } else {
                arm_hw::arm::Released::Held
            }
        );
        // No goal was sent: not the rest move, not a hold.
        assert_eq!(arm.sim().stats().goal_writes, goals, "{on_alarm:?}");
        let (at, goal) = servo_angles(&mut arm, Protocol::V1);
        assert_eq!(goal, goal_before, "{on_alarm:?}");
        assert!((at[0] - at_before[0]).abs() < 0.01, "{on_alarm:?}: {at:?}");
        assert_eq!(torque(&mut arm), [!limp; 4], "{on_alarm:?}");
        // A faulted arm refuses the rest move itself.
        assert!(matches!(arm.rest(), Err(ArmError::Health(_))));
    }
}

#[test]
fn the_default_rest_pose_is_within_the_limits_and_a_bad_one_is_refused() {
    let cal = Calibration::course(Protocol::V1);
    assert!(cal.check(&cal.rest_pose(), None).is_ok());
    let mut bad = cal.clone();
    bad.rest = Some([0.0, -0.5, 0.0, 0.0]);
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("rest") && e.contains("joint 2"), "{e}");
    // Written and read back with the profile.
    let mut c = cal.clone();
    c.rest = Some([0.1, 1.6, -1.9, -1.0]);
    let back = Calibration::from_toml(&c.to_toml().unwrap()).unwrap();
    assert_eq!(back.rest, c.rest);
    assert_eq!(
        Calibration::from_toml(&cal.to_toml().unwrap())
            .unwrap()
            .rest,
        None
    );
}

#[test]
fn set_up_on_a_bus_where_no_servo_answers_gives_up_within_half_a_minute() {
    // Every protocol at every standard baud rate: on the virtual clock, the time a
    // newcomer would wait before the error that says what to check.
    let t = SimTransport::new(ServoBus::factory_fresh(Model::Ax12a, 0), 1_000_000);
    let e = match setup::find_one(t, setup::STANDARD_BAUDS) {
        Ok(_) => panic!("found a servo on an empty bus"),
        Err(e) => e,
    };
    assert!(e.to_string().contains("no servo answers"), "{e}");
    let mut t = SimTransport::new(ServoBus::factory_fresh(Model::Ax12a, 0), 1_000_000);
    let start = t.now_s();
    let _ = setup::find_one(&mut t, setup::STANDARD_BAUDS);
    let waited = t.now_s() - start;
    assert!(waited < 30.0, "the empty-bus search took {waited:.1} s");
}

#[test]
fn a_servo_in_alarm_is_not_reported_at_its_centre() {
    for model in Model::ALL {
        let cal = Calibration::course(model.protocol());
        let mut fresh = ServoBus::factory_fresh(model, 1);
        let s = fresh.servo_mut(1).unwrap();
        s.set_stuck(Stuck {
            alarm: true,
            ..Stuck::default()
        });
        s.raise(arm_hw::sim::Alarm::Overload);
        let t = SimTransport::new(fresh, model.baud_rates()[0]);
        match setup::set_up_joint(t, &cal, 0, false, yes) {
            Ok((_, out)) => panic!("{model}: set-up said done: {out:?}"),
            Err(e) if model == Model::Ax12a => {
                let e = e.to_string();
                assert!(
                    e.contains("after the centring move") && e.contains("overload"),
                    "{e}"
                );
            }
            // The X-series refuses the torque with an alarm latched: an error either way.
            Err(_) => {}
        }
    }
}

#[test]
fn each_alarm_gets_its_own_remedy() {
    use arm_hw::tables::xl430;
    let msg = |bits| {
        ArmError::ServoAlarm {
            joint: 2,
            id: 2,
            bits,
            description: arm_hw::arm::describe_hw_error(bits),
        }
        .to_string()
    };
    let v = msg(xl430::HW_INPUT_VOLTAGE);
    assert!(v.contains("supply") && !v.contains("cool"), "{v}");
    let h = msg(xl430::HW_OVERHEATING);
    assert!(h.contains("cool") && !h.contains("supply"), "{h}");
    let o = msg(xl430::HW_OVERLOAD);
    assert!(o.contains("load") && o.contains("clear-alarms"), "{o}");
}

/// A bus that answers every request as `reply(request) -> (delay s, bytes)` says.
fn scripted(
    mut reply: impl FnMut(&[u8]) -> (f64, Vec<u8>),
) -> arm_hw::sim::ScriptedTransport<impl arm_hw::sim::Answer> {
    arm_hw::sim::ScriptedTransport::from_fn(
        move |req: &[u8], t: f64, q: &mut arm_hw::sim::Arrivals| {
            let (delay, bytes) = reply(req);
            for (k, &b) in bytes.iter().enumerate() {
                q.push(t + delay + 1e-5 * k as f64, b);
            }
        },
    )
}

/// A Protocol 1.0 status from `id` with `data`.
fn status_v1(id: u8, data: &[u8]) -> Vec<u8> {
    let mut b = [0u8; 64];
    let n = arm_hw::protocol::v1::encode_status(&mut b, id, 0, data).unwrap();
    b[..n].to_vec()
}

/// The ID a Protocol 1.0 request is for (0 when it is no such request).
fn request_id(req: &[u8]) -> u8 {
    if req.starts_with(&[0xFF, 0xFF]) && req.len() > 2 {
        req[2]
    } else {
        0
    }
}

#[test]
fn set_up_on_a_silent_or_hostile_bus_ends_within_its_bound_with_a_clear_error() {
    use arm_hw::Transport as _;
    let cal = Calibration::course(Protocol::V1);
    let bound = setup::SETUP_BOUND.as_secs_f64();
    assert!(bound <= 10.0, "{bound}");
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let noise = move |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                seed as u8
            })
            .collect()
    };
    type MakeBus = Box<dyn Fn() -> Box<dyn arm_hw::Transport>>;
    let buses: Vec<(&str, MakeBus)> = vec![
        (
            "silent",
            Box::new(|| {
                Box::new(SimTransport::new(
                    ServoBus::factory_fresh(Model::Ax12a, 0),
                    1_000_000,
                ))
            }),
        ),
        (
            "garbage",
            Box::new(move || {
                let mut noise = noise;
                Box::new(scripted(move |_| (0.000_2, noise(24))))
            }),
        ),
        (
            "echo",
            Box::new(|| Box::new(scripted(|req| (0.0, req.to_vec())))),
        ),
        (
            "babble",
            Box::new(|| Box::new(scripted(|_| (0.000_1, vec![0xFF; 200])))),
        ),
        (
            "wrong ids",
            Box::new(|| {
                Box::new(scripted(|req| {
                    (0.000_2, status_v1(request_id(req) ^ 1, &[]))
                }))
            }),
        ),
        (
            "late replies",
            Box::new(|| Box::new(scripted(|req| (0.03, status_v1(request_id(req), &[12, 0]))))),
        ),
        (
            "partial replies",
            Box::new(|| {
                Box::new(scripted(|req| {
                    let s = status_v1(request_id(req), &[12, 0]);
                    (0.000_2, s[..s.len() - 2].to_vec())
                }))
            }),
        ),
        (
            "every ID answers",
            Box::new(|| {
                Box::new(scripted(|req| {
                    let n = if req.get(4) == Some(&2) {
                        usize::from(req[6])
                    } else {
                        0
                    };
                    let data: Vec<u8> = [12u8, 0].into_iter().cycle().take(n).collect();
                    (0.000_2, status_v1(request_id(req), &data))
                }))
            }),
        ),
        (
            "stuck EEPROM",
            Box::new(|| {
                let mut fresh = ServoBus::factory_fresh(Model::Ax12a, 1);
                fresh.servo_mut(1).unwrap().set_stuck(Stuck {
                    eeprom: true,
                    ..Stuck::default()
                });
                Box::new(SimTransport::new(fresh, 1_000_000))
            }),
        ),
    ];
    for (name, make) in &buses {
        for dry_run in [false, true] {
            let mut t = make();
            let (start, wall) = (t.now(), std::time::Instant::now());
            let r =
                setup::set_up_joint(&mut t, &cal, 0, false, |_, _| !dry_run).map(|(_, out)| out);
            let took = (t.now() - start).as_secs_f64();
            let e = match r {
                Ok(out) if dry_run && *name == "stuck EEPROM" => {
                    // Nothing written, nothing claimed: the dry run of a real servo.
                    assert!(out.written.is_empty(), "{name}: {out:?}");
                    continue;
                }
                Ok(out) => panic!("{name} (dry run {dry_run}): set-up said done: {out:?}"),
                Err(e) => e.to_string(),
            };
            assert!(
                took <= bound + 0.5,
                "{name} (dry run {dry_run}): {took:.1} s on the bus's clock, over the {bound} s bound: {e}"
            );
            assert!(
                wall.elapsed().as_secs_f64() < 10.0,
                "{name}: {:?} of real time",
                wall.elapsed()
            );
            eprintln!("{name} (dry run {dry_run}): {took:.2} s: {e}");
            // Each error says what to do.
            assert!(
                e.contains("check") || e.contains("unplug") || e.contains("power it off"),
                "{name} (dry run {dry_run}): {e}"
            );
        }
    }
}

#[test]
fn a_fresh_servo_behind_a_slow_adapter_is_set_up_within_the_bound() {
    // A 16 ms latency timer (an FTDI adapter out of the box) on every reply.
    for model in Model::ALL {
        let cal = Calibration::course(model.protocol());
        let mut t = SimTransport::new(ServoBus::factory_fresh(model, 1), 1_000_000);
        t.set_latency_timer_ms(16.0);
        let (_, out) =
            setup::set_up_joint(t, &cal, 0, false, yes).unwrap_or_else(|e| panic!("{model}: {e}"));
        assert!(!out.written.is_empty(), "{model}");
        assert!(out.centred_at.is_some(), "{model}");
    }
}
