//! Inputs every command must refuse the same way, and `recover` on killed recordings.

use std::path::PathBuf;

use arm_core::ArmModel;

use crate::arm_cli;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("arm-cli-val-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn fails_with(args: &[&str], needle: &str) {
    let out = arm_cli(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "arm-cli {args:?} should fail");
    assert!(err.contains(needle), "arm-cli {args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn model_check_refuses_what_the_commands_refuse() {
    let d = tmp("models");
    let dtu = arm::model_file::write_model(&ArmModel::dtu(), None);
    let mut huge = ArmModel::dtu();
    huge.links[1].inertia *= 1e30 / huge.links[1].inertia.amax();
    let cases = [
        (
            "negative.toml",
            dtu.replacen("a_mm = 93.0", "a_mm = -93.0", 1),
            "length a is negative",
        ),
        (
            "zero.toml",
            dtu.replacen("a_mm = 93.0", "a_mm = 0.0", 1),
            "length a is zero",
        ),
        (
            "huge.toml",
            arm::model_file::write_model(&huge, None),
            "larger than a body",
        ),
    ];
    for (name, text, needle) in cases {
        assert_ne!(text, dtu, "{name}: the edit did not apply");
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        let p = p.to_str().unwrap();
        fails_with(&["model", "check", p], needle);
        fails_with(&["circle", "--model", p], needle);
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn endless_files_and_folders_are_named_as_such() {
    if std::path::Path::new("/dev/zero").exists() {
        fails_with(
            &["model", "check", "/dev/zero"],
            "longer than 1048576 bytes",
        );
        fails_with(
            &["circle", "--calibration", "/dev/zero"],
            "longer than 1 MiB",
        );
    }
    let d = tmp("folder");
    fails_with(
        &["model", "check", d.to_str().unwrap()],
        "a folder, not a file",
    );
    fails_with(
        &["detect", d.to_str().unwrap()],
        "a folder, not an image file",
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn a_fifth_joints_table_in_a_calibration_is_refused() {
    let d = tmp("cal");
    let cal = arm_hw::arm::Calibration::course(arm_hw::Protocol::V1)
        .to_toml()
        .unwrap();
    let start = cal.find("[[joints]]").expect("a [[joints]] table");
    let end = cal[start + 1..]
        .find("[[joints]]")
        .map_or(cal.len(), |e| start + 1 + e);
    let five = format!("{cal}\n{}", &cal[start..end]);
    let p = d.join("five.toml");
    std::fs::write(&p, five).unwrap();
    fails_with(
        &["circle", "--fast", "--calibration", p.to_str().unwrap()],
        "5 [[joints]] tables",
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn recover_rewrites_a_killed_recording_and_refuses_other_files() {
    use arm::record::{JointSample, Recorder, RunInfo};
    let d = tmp("recover");
    let killed = d.join("killed.mcap");
    let mut rec = Recorder::create(&killed, &ArmModel::dtu(), &RunInfo::default(), 1_000).unwrap();
    let s = JointSample {
        position: arm_core::Joints::new(0.0, 1.5, 0.2, -0.1),
        velocity: arm_core::Joints::zeros(),
        effort: arm_core::Joints::zeros(),
    };
    for k in 0..250u64 {
        rec.record_cycle(1_000 + k * 10_000_000, &s, &s).unwrap();
    }
    // Die as kill -9 does: nothing after the last flush reaches the file.
    std::mem::forget(rec);
    let bytes = std::fs::read(&killed).unwrap();
    assert!(mcap::Summary::read(&bytes).map_or(true, |s| s.is_none()));
    let fixed = d.join("fixed.mcap");
    let out = arm_cli(&[
        "recover",
        killed.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("/joint_states"), "{text}");
    assert!(text.contains("cut short"), "{text}");
    let fixed_bytes = std::fs::read(&fixed).unwrap();
    let summary = mcap::Summary::read(&fixed_bytes)
        .unwrap()
        .expect("a summary");
    let stats = summary.stats.expect("statistics");
    // 250 cycles at 100 Hz: flushed every half second, so at least 200 survive.
    let states = summary
        .channels
        .values()
        .find(|c| c.topic == "/joint_states")
        .map(|c| stats.channel_message_counts[&c.id])
        .unwrap();
    assert!((200..=250).contains(&states), "{states} joint states");
    let bad = d.join("bad.mcap");
    std::fs::write(&bad, b"hello").unwrap();
    fails_with(
        &[
            "recover",
            bad.to_str().unwrap(),
            "--out",
            fixed.to_str().unwrap(),
            "--force",
        ],
        "is not an MCAP recording",
    );
    // The failure keeps the recovery already there.
    assert_eq!(std::fs::read(&fixed).unwrap(), fixed_bytes);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn an_unplugged_adapter_is_named_not_blamed_on_a_servo() {
    use arm_hw::sim::ServoBus;
    use arm_hw::sim::pty::PtyServer;
    use arm_hw::transport::SerialTransport;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let mut server = PtyServer::open(ServoBus::course_arm(arm_hw::Protocol::V1)).unwrap();
    let path = server.path().to_owned();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let serving = std::thread::spawn(move || {
        let served = server.run(&flag, |_| {}).is_ok();
        drop(server);
        served
    });
    let port = SerialTransport::open(&path, 1_000_000).unwrap();
    // The adapter goes away: its end of the line closes.
    stop.store(true, Ordering::Relaxed);
    assert!(serving.join().unwrap());
    let bus = arm_hw::Bus::new(port, arm_hw::Protocol::V1);
    let Err(e) = arm_hw::arm::Arm::new(bus, arm_hw::arm::Calibration::course(arm_hw::Protocol::V1))
    else {
        panic!("no arm without an adapter");
    };
    let e = e.to_string();
    assert!(e.contains("is the adapter still plugged in?"), "{e}");
    assert!(!e.contains("does not answer"), "{e}");
}
