//! The arm driver on the simulated arm: limits, follower, safety, calibration,
//! reliability under faults.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use arm_core::Joints;
use arm_hw::arm::{Arm, ArmError, Calibration, FollowOptions, OnAlarm, OnError};
use arm_hw::bus::Bus;
use arm_hw::protocol::Protocol;
use arm_hw::sim::{Alarm, Faults, Mount, ServoBus, SimTransport};
use arm_hw::tables::{Model, ax12a};

const HOME: [f64; 4] = [0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0];

fn home() -> Joints {
    Joints::from_row_slice(&HOME)
}

/// A small circle-like motion around home, inside the limits and speed limits.
fn wave(t: f64) -> Joints {
    let s = (t * 1.5).sin();
    home() + Joints::new(0.3 * s, -0.2 * s, 0.25 * s, -0.1 * s)
}

#[test]
fn default_calibration_is_the_course_arm() {
    let c = Calibration::course(Protocol::V1);
    assert_eq!(c.ids(), [1, 2, 3, 4]);
    assert_eq!(c.baud, 1_000_000);
    // Every servo at its centre is the pose q = (0, pi/2, 0, 0).
    for j in 0..4 {
        assert_eq!(c.ticks(j, HOME[j]), 512.0);
        assert_eq!(c.joints[j].direction, 1);
    }
    // ticks = 512 + (q - q_centre) / r with r = 300/1023 deg.
    assert!((c.ticks(0, 1.0) - (512.0 + 1.0_f64.to_degrees() * 1023.0 / 300.0)).abs() < 1e-9);
    assert_eq!(Calibration::course(Protocol::V2).ticks(2, 0.0), 2048.0);
}

#[test]
fn calibration_file_round_trip_and_errors() {
    let c = Calibration::course(Protocol::V2);
    let text = c.to_toml().unwrap();
    assert!(text.contains("XL430-W250") && text.contains("protocol = 2"));
    assert_eq!(Calibration::from_toml(&text).unwrap(), c);
    let bad = text.replacen("direction = 1", "direction = 3", 1);
    assert!(matches!(
        Calibration::from_toml(&bad),
        Err(ArmError::Calibration { .. })
    ));
    let bad = text.replacen("protocol = 2", "protocol = 7", 1);
    assert!(Calibration::from_toml(&bad).is_err());
    let bad = text.replacen("model = \"XL430-W250\"", "model = \"AX-12A\"", 1);
    let e = Calibration::from_toml(&bad).unwrap_err().to_string();
    assert!(e.contains("speaks Protocol 1.0"), "{e}");
    // Baud rates: only those the servos' manuals list.
    for protocol in [Protocol::V1, Protocol::V2] {
        let text = Calibration::course(protocol).to_toml().unwrap();
        assert!(text.contains("baud = 1000000"), "{text}");
        for baud in ["0", "1", "12345", "4000000000"] {
            let bad = text.replacen("baud = 1000000", &format!("baud = {baud}"), 1);
            let e = Calibration::from_toml(&bad).unwrap_err().to_string();
            assert!(
                e.contains(&format!("baud {baud} bit/s")) && e.contains("57600"),
                "{e}"
            );
        }
        let slow = text.replacen("baud = 1000000", "baud = 57600", 1);
        assert_eq!(Calibration::from_toml(&slow).unwrap().baud, 57_600);
    }
    let dir = std::env::temp_dir().join(format!("arm-hw-cal-{}.toml", std::process::id()));
    c.save(&dir).unwrap();
    assert_eq!(Calibration::load(&dir).unwrap(), c);
    let _ = std::fs::remove_file(&dir);
    assert!(matches!(
        Calibration::load(std::path::Path::new("/nonexistent/cal.toml")),
        Err(ArmError::File { .. })
    ));
}

#[test]
fn commands_outside_the_limits_send_nothing() {
    let mut arm = Arm::simulated(Protocol::V1).unwrap();
    arm.torque_on().unwrap();
    let writes = arm.sim().stats().goal_writes;
    let mut q = home();
    q[1] = -0.1;
    assert!(matches!(
        arm.command(&q),
        Err(ArmError::JointLimit { joint: 2, .. })
    ));
    q[1] = f64::NAN;
    assert!(matches!(arm.command(&q), Err(ArmError::NotFinite { .. })));
    assert_eq!(arm.sim().stats().goal_writes, writes);
    // A trajectory that leaves the limits at t = 1.1 s is refused before the first cycle.
    let r = arm.follow(
        |t| home() + Joints::new(0.0, 0.0, 0.0, 2.0 * t),
        &FollowOptions::new(100.0, 2.0),
        |_| {},
    );
    let e = r.unwrap_err();
    assert!(
        matches!(
            e.error,
            ArmError::JointLimit {
                joint: 4,
                at_time: Some(_),
                ..
            }
        ),
        "{}",
        e.error
    );
    assert_eq!(e.report.cycles, 0);
    // Too fast.
    let r = arm.follow(
        |t| home() + Joints::new((t * 20.0).sin() * 0.5, 0.0, 0.0, 0.0),
        &FollowOptions::new(100.0, 1.0),
        |_| {},
    );
    assert!(matches!(
        r.unwrap_err().error,
        ArmError::SpeedLimit { joint: 1, .. }
    ));
    // Starting far away.
    let r = arm.follow(
        |_| home() + Joints::new(1.0, 0.0, 0.0, 0.0),
        &FollowOptions::new(100.0, 1.0),
        |_| {},
    );
    assert!(matches!(
        r.unwrap_err().error,
        ArmError::StartTooFar { joint: 1, .. }
    ));
    assert_eq!(arm.sim().stats().goal_writes, writes);
}

#[test]
fn follower_tracks_both_protocols() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).unwrap();
        arm.torque_on().unwrap();
        let mut n = 0;
        let report = arm
            .follow(wave, &FollowOptions::new(100.0, 4.0), |c| {
                n += 1;
                assert!(c.measured.is_some());
            })
            .unwrap();
        assert_eq!(
            (
                report.cycles,
                report.planned_cycles,
                n,
                report.failed_cycles
            ),
            (401, 401, 401, 0)
        );
        assert_eq!(report.overruns, 0);
        // The measured joints lag the goal by a few ms of motion plus the gravity sag.
        for j in 0..4 {
            assert!(
                report.max_following_error[j] < 0.06,
                "{protocol} joint {j}: {}",
                report.max_following_error[j]
            );
        }
        assert!(
            (report.elapsed_s - 4.0).abs() < 0.02,
            "{}",
            report.elapsed_s
        );
        let truth = arm.sim().joint_angles().unwrap();
        assert!((truth - wave(4.0)).abs().max() < 0.06);
    }
}

#[test]
fn missing_servo_and_wrong_model_are_clear_errors() {
    let mut t = SimTransport::course_arm(Protocol::V1);
    t.sim().remove(3);
    match Arm::new(Bus::new(t, Protocol::V1), Calibration::course(Protocol::V1)) {
        Err(ArmError::MissingServo {
            joint: 3, id: 3, ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let mut t = SimTransport::course_arm(Protocol::V1);
    t.sim().servo_mut(2).unwrap().set(&ax12a::MODEL_NUMBER, 18); // an AX-18A
    match Arm::new(Bus::new(t, Protocol::V1), Calibration::course(Protocol::V1)) {
        Err(ArmError::WrongModel {
            joint: 2,
            id: 2,
            expected: Model::Ax12a,
            found: 18,
        }) => {}
        other => panic!("{other:?}"),
    }
    let mut t = SimTransport::course_arm(Protocol::V2);
    t.sim().servo_mut(4).unwrap().raise(Alarm::Overheating);
    match Arm::new(Bus::new(t, Protocol::V2), Calibration::course(Protocol::V2)) {
        Err(ArmError::ServoAlarm {
            joint: 4,
            id: 4,
            description,
            ..
        }) => assert!(description.contains("overheating")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn overload_stops_the_follower_within_one_cycle() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).unwrap();
        arm.torque_on().unwrap();
        let t_fault = arm.now() + 1.0;
        arm.sim().schedule_alarm(3, t_fault, Alarm::Overload);
        let mut last_t = 0.0;
        let err = arm
            .follow(wave, &FollowOptions::new(100.0, 4.0), |c| last_t = c.t)
            .unwrap_err();
        assert!(
            matches!(
                err.error,
                ArmError::ServoAlarm {
                    joint: 3,
                    id: 3,
                    ..
                }
            ),
            "{}",
            err.error
        );
        // The fault came at t = 1.0 s; the cycle that saw it was the next one.
        assert!(
            err.report.cycles <= 102 && err.report.cycles >= 100,
            "{protocol}: stopped after {} cycles",
            err.report.cycles
        );
        assert!(last_t < 1.0 + 1e-9);
        // Torque off everywhere.
        let te = arm.calibration().joints[0].model.roles().torque_enable;
        for s in arm.sim().servos() {
            assert_eq!(s.get(&te), 0, "{protocol}");
        }
    }
}

#[test]
fn an_alarm_turns_that_servo_off_even_when_the_others_hold() {
    for protocol in [Protocol::V1, Protocol::V2] {
        for (on_alarm, off) in [(OnAlarm::ServoOff, true), (OnAlarm::AsOnError, false)] {
            let mut arm = Arm::simulated(protocol).unwrap();
            arm.torque_on().unwrap();
            let te = arm.calibration().joints[0].model.roles().torque_enable;
            let shutdown = match protocol {
                Protocol::V1 => ax12a::SHUTDOWN,
                Protocol::V2 => arm_hw::tables::xl430::SHUTDOWN,
            };
            // A servo whose own shutdown setting leaves the torque on after an overload.
            arm.sim().servo_mut(3).unwrap().set(&shutdown, 0);
            let t_fault = arm.now() + 0.5;
            arm.sim().schedule_alarm(3, t_fault, Alarm::Overload);
            let mut opts = FollowOptions::new(100.0, 2.0);
            opts.on_error = OnError::Hold;
            opts.on_alarm = on_alarm;
            let err = arm.follow(wave, &opts, |_| {}).unwrap_err();
            assert!(
                matches!(err.error, ArmError::ServoAlarm { joint: 3, .. }),
                "{}",
                err.error
            );
            assert_eq!(err.report.servo_off, off.then_some(3));
            for s in arm.sim().servos() {
                let want = i32::from(!(off && s.id() == 3));
                assert_eq!(
                    s.get(&te),
                    want,
                    "{protocol} {on_alarm:?}: servo {}",
                    s.id()
                );
            }
        }
    }
}

#[test]
fn lead_and_correction_shape_the_goals_within_the_limits() {
    let mut arm = Arm::simulated(Protocol::V1).unwrap();
    arm.torque_on().unwrap();
    let mut opts = FollowOptions::new(100.0, 2.0);
    opts.lead_s = 0.05;
    let mut worst = 0.0f64;
    arm.follow(wave, &opts, |c| {
        // wave'(t) = 1.5 cos(1.5 t) (0.3, -0.2, 0.25, -0.1)
        let v = Joints::new(0.3, -0.2, 0.25, -0.1) * (1.5 * (1.5 * c.t).cos());
        if c.index > 0 && c.index < 200 {
            worst = worst.max((c.goal - (c.planned + v * 0.05)).amax());
        }
        assert!((c.planned - wave(c.t)).amax() < 1e-12);
    })
    .unwrap();
    assert!(worst < 1e-4, "{worst}");
    // The correction takes out the sag: the measured positions end nearer the plan.
    let mut err = [0.0; 2];
    for (i, gain) in [0.0, 5.0].into_iter().enumerate() {
        let mut arm = Arm::simulated(Protocol::V1).unwrap();
        arm.torque_on().unwrap();
        // Reaching forward: the shoulder and elbow carry the arm's weight.
        let pose = Joints::new(0.0, 1.0, -0.5, -0.3);
        arm.move_to(&pose, 1.0, None).unwrap();
        let mut opts = FollowOptions::new(100.0, 4.0);
        opts.tracking_gain = gain;
        let r = arm.follow(|_| pose, &opts, |_| {}).unwrap();
        let last = arm.positions().unwrap();
        err[i] = (last - pose).amax();
        if gain > 0.0 {
            assert!(r.final_correction.amax() > 1e-3 && r.final_correction.amax() <= 0.2);
        }
    }
    assert!(err[1] < err[0] / 2.0, "{err:?}");
}

#[test]
fn stop_flag_holds_or_releases() {
    for mode in [OnError::TorqueOff, OnError::Hold] {
        let mut arm = Arm::simulated(Protocol::V1).unwrap();
        arm.torque_on().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let mut opts = FollowOptions::new(100.0, 4.0);
        opts.stop = Some(stop.clone());
        opts.on_error = mode;
        let report = arm
            .follow(wave, &opts, |c| {
                if c.index == 50 {
                    stop.store(true, Ordering::Relaxed);
                }
            })
            .unwrap();
        assert_eq!(report.cycles, 51);
        assert!(report.stopped.is_some());
        let torque = arm.sim().servos()[0].get(&ax12a::TORQUE_ENABLE);
        assert_eq!(torque, i32::from(mode == OnError::Hold));
    }
}

#[test]
fn calibration_recovers_a_mis_mounted_arm() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let model = match protocol {
            Protocol::V1 => Model::Ax12a,
            Protocol::V2 => Model::Xl430W250,
        };
        let c = f64::from(model.centre_ticks());
        let mount = Mount {
            ids: [1, 2, 3, 4],
            centre_ticks: [c + 31.0, c - 17.0, c + 44.0, c - 9.0],
            directions: [1.0, -1.0, -1.0, 1.0],
            q_centre: HOME,
        };
        let sim = ServoBus::arm(protocol, mount);
        let mut arm = Arm::new(
            Bus::new(SimTransport::new(sim, 1_000_000), protocol),
            Calibration::course(protocol),
        )
        .unwrap();
        arm.torque_off().unwrap();
        let poses = arm_hw::calibrate::poses();
        let mut readings = [[0i32; 4]; 2];
        for (k, p) in poses.iter().enumerate() {
            assert!(arm.sim().move_by_hand(&p.q));
            readings[k] = arm.raw_positions().unwrap();
        }
        let (mut lo, mut hi) = ([i32::MAX; 4], [i32::MIN; 4]);
        for q in [
            Joints::new(-2.0, 0.1, -2.0, -2.0),
            Joints::new(2.0, 3.0, 2.0, 2.0),
        ] {
            arm.sim().move_by_hand(&q);
            let r = arm.raw_positions().unwrap();
            for j in 0..4 {
                lo[j] = lo[j].min(r[j]);
                hi[j] = hi[j].max(r[j]);
            }
        }
        let cal = arm_hw::calibrate::solve(arm.calibration(), &readings, Some((lo, hi))).unwrap();
        for j in 0..4 {
            assert!(
                (cal.joints[j].centre_ticks - mount.centre_ticks[j]).abs() <= 0.5,
                "{protocol} joint {j}"
            );
            assert_eq!(f64::from(cal.joints[j].direction), mount.directions[j]);
        }
        assert!(
            (cal.joints[0].min - (-2.0 + 0.05)).abs() < 0.01
                && (cal.joints[1].max - (3.0 - 0.05)).abs() < 0.01
        );
        // With the measured calibration the driver's angles are the true ones.
        let mut arm = Arm::new(
            Bus::new(
                SimTransport::new(ServoBus::arm(protocol, mount), 1_000_000),
                protocol,
            ),
            cal,
        )
        .unwrap();
        let q = Joints::new(0.4, 1.2, -0.5, 0.3);
        arm.sim().place(&q);
        assert!((arm.positions().unwrap() - q).abs().max() < 2.0 * model.rad_per_tick());
        // A joint that did not move is refused.
        let mut stuck = readings;
        stuck[1][2] = stuck[0][2];
        assert!(matches!(
            arm_hw::calibrate::solve(arm.calibration(), &stuck, None),
            Err(ArmError::Calibration { .. })
        ));
    }
}

/// Each joint swings from its lower to its upper limit and back, ten times in 100 s,
/// reaching both limits exactly.
fn to_the_limits(cal: &Calibration) -> impl Fn(f64) -> Joints + '_ {
    move |t| {
        let s = (t * core::f64::consts::TAU / 10.0).sin();
        Joints::from_fn(|j, _| {
            let c = &cal.joints[j];
            let target = if s >= 0.0 { c.max } else { c.min };
            HOME[j] + (target - HOME[j]) * s.abs()
        })
    }
}

/// The reliability figures: 10,000 control cycles with 1 % dropped bytes and
/// 0.1 % flipped bits, on a trajectory that reaches every joint limit. What the servos
/// received is checked, every cycle: no accepted goal lies outside the limits.
#[test]
fn reliability_under_faults() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).unwrap();
        arm.torque_on().unwrap();
        arm.sim().set_faults(Faults {
            drop_byte: 0.01,
            flip_bit: 0.001,
            seed: 34753,
            ..Faults::default()
        });
        let cal = arm.calibration().clone();
        let limits: Vec<(i32, i32)> = (0..4)
            .map(|j| {
                let (a, b) = (
                    cal.ticks(j, cal.joints[j].min),
                    cal.ticks(j, cal.joints[j].max),
                );
                (a.min(b).round() as i32, a.max(b).round() as i32)
            })
            .collect();
        arm.sim().take_goal_log();
        arm.sim().record_goals(true);
        let mut opts = FollowOptions::new(100.0, 99.99);
        opts.max_failed_cycles = 10;
        let report = arm
            .follow(to_the_limits(&cal), &opts, |_| {})
            .unwrap_or_else(|e| panic!("{protocol}: {e}"));
        let received = arm.sim().take_goal_log();
        let stats = arm.bus().stats();
        let sim = arm.sim().stats();
        let recovered = 1.0 - report.failed_cycles as f64 / report.cycles as f64;
        eprintln!(
            "reliability {protocol}: cycles {} failed {} ({:.3} % recovered), goals received {}, bus {:?}, sim dropped {} flipped {} corrupt requests {}",
            report.cycles,
            report.failed_cycles,
            100.0 * recovered,
            received.len(),
            stats,
            sim.dropped_bytes,
            sim.flipped_bits,
            sim.corrupt_packets
        );
        assert_eq!(report.cycles, 10_000);
        assert!(recovered >= 0.99, "{protocol}: {recovered}");
        assert!(
            stats.recovered > 100,
            "the faults must have been felt: {stats:?}"
        );
        for j in 0..4 {
            let id = cal.joints[j].id;
            let mine: Vec<i32> = received
                .iter()
                .filter(|r| r.id == id)
                .map(|r| r.ticks)
                .collect();
            // A sync write is not retried: at 1 % lost bytes a 20-byte (1.0) or 34-byte
            // (2.0) packet arrives whole 82 % or 71 % of the time.
            assert!(
                mine.len() >= 6_000,
                "{protocol} joint {}: {} goals",
                j + 1,
                mine.len()
            );
            let (lo, hi) = limits[j];
            assert!(
                mine.iter().all(|&t| (lo..=hi).contains(&t)),
                "{protocol} joint {}: a goal outside {lo}..={hi}",
                j + 1
            );
            // The commands reached both limits.
            assert_eq!(
                (mine.iter().min(), mine.iter().max()),
                (Some(&lo), Some(&hi)),
                "{protocol} joint {}",
                j + 1
            );
        }
        // Commands that would cross a limit send nothing.
        let beyond = |t: f64| {
            let mut q = to_the_limits(&cal)(t);
            q[1] += 0.05;
            q
        };
        let e = arm.follow(beyond, &opts, |_| {}).unwrap_err();
        assert!(
            matches!(e.error, ArmError::JointLimit { joint: 2, .. }),
            "{e}"
        );
        let mut q = home();
        q[2] = cal.joints[2].max + 0.01;
        assert!(matches!(
            arm.command(&q),
            Err(ArmError::JointLimit { joint: 3, .. })
        ));
        assert!(
            arm.sim().take_goal_log().is_empty(),
            "{protocol}: a goal was sent"
        );
    }
}

#[test]
fn servos_refuse_goals_outside_the_joint_limits() {
    let mut arm = Arm::simulated(Protocol::V1).unwrap();
    // EEPROM, so only with consent: torque_on alone does not write them.
    arm.write_servo_limits().unwrap();
    arm.torque_on().unwrap();
    // Joint 2's limits [0, pi] around q_centre = pi/2: 512 -+ 90 deg at 1023/300 ticks per deg.
    let half: f64 = 90.0 * 1023.0 / 300.0;
    let s = &arm.sim().servos()[1];
    assert_eq!(s.get(&ax12a::CW_ANGLE_LIMIT), (512.0 - half).round() as i32);
    assert_eq!(
        s.get(&ax12a::CCW_ANGLE_LIMIT),
        (512.0 + half).round() as i32
    );
    // A goal outside them that gets onto the wire anyway (a corrupted packet) is refused.
    let before = arm.sim().servos()[1].get(&ax12a::GOAL_POSITION);
    arm.bus_mut()
        .sync_write(30, 2, &[2], &100u16.to_le_bytes())
        .unwrap();
    assert_eq!(arm.sim().servos()[1].get(&ax12a::GOAL_POSITION), before);
    // The limits themselves are commandable.
    arm.move_to(&Joints::new(0.0, 0.0, 0.0, 0.0), 3.0, None)
        .unwrap();
    assert_eq!(
        arm.sim().servos()[1].get(&ax12a::GOAL_POSITION),
        (512.0 - half).round() as i32
    );
}

#[test]
fn moves_are_limited_by_the_speed_limit() {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).unwrap();
        arm.torque_on().unwrap();
        let limit = arm.calibration().joints[0].max_speed;
        let mut q = home();
        q[0] = 1.5;
        arm.command(&q).unwrap();
        arm.wait(0.2).unwrap();
        let s = arm.state().unwrap();
        // Moving at the limit (its register's resolution: 0.111 / 0.229 rpm), halfway there.
        assert!(
            (s.qd[0] - limit).abs() < 0.05,
            "{protocol}: {} rad/s",
            s.qd[0]
        );
        assert!(s.q[0] > 0.4 && s.q[0] < 0.62, "{protocol}: at {}", s.q[0]);
        arm.wait(1.0).unwrap();
        let s = arm.state().unwrap();
        assert!(
            (s.q[0] - 1.5).abs() < 0.01 && s.qd[0].abs() < 0.05,
            "{protocol}: {:?}",
            s.q
        );
    }
}

#[test]
fn a_rest_pose_of_other_than_four_angles_is_refused() {
    let text = Calibration::course(Protocol::V2).to_toml().unwrap();
    assert!(text.contains("baud = 1000000\n"), "{text}");
    let with = |rest: &str| {
        text.replacen(
            "baud = 1000000\n",
            &format!("baud = 1000000\nrest = {rest}\n"),
            1,
        )
    };
    let ok = Calibration::from_toml(&with("[0.0, 1.5, -2.0, -1.1]")).unwrap();
    assert_eq!(ok.rest, Some([0.0, 1.5, -2.0, -1.1]));
    for bad in ["[0.0, 1.5, -2.0, -1.1, 0.5]", "[0.0, 1.5, -2.0]"] {
        let e = Calibration::from_toml(&with(bad)).unwrap_err().to_string();
        assert!(e.contains("rest") && e.contains("exactly 4"), "{bad}: {e}");
    }
}
