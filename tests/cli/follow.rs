//! `arm-cli follow`: two simulated arms, the leader moved by the scripted hand, the
//! follower within its limits; the figures in the JSON checked against the bound
//! and against the recording itself.

use arm::record::read::read_recording;

use crate::app::{stderr_fail as fails, tmp};
use crate::arm_cli_json;

/// The bound: the follower within 2 degrees per joint of the leader.
const BOUND_DEG: f64 = 2.0;
/// The start left out of the bound, s (the "after the first 0.2 s").
const SETTLE_NS: u64 = 200_000_000;

#[test]
fn two_simulated_arms_follow_within_two_degrees_and_record_one_episode() {
    let dir = tmp("follow");
    let rec = dir.join("follow.mcap");
    let j = arm_cli_json(&[
        "follow",
        "--leader",
        "sim",
        "--follower",
        "sim",
        "--seconds",
        "10",
        "--fast",
        "--task-text",
        "copy the hand",
        "--record",
        rec.to_str().unwrap(),
        "--json",
    ]);
    // 10 s at 100 Hz, both ends included.
    assert_eq!(j["cycles"], 1001, "{j}");
    let worst = j["tracking_worst_deg"].as_f64().unwrap();
    assert!(worst > 0.0 && worst < BOUND_DEG, "{j}");
    for k in 0..4 {
        let max = j["tracking_max_deg"][k].as_f64().unwrap();
        let rms = j["tracking_rms_deg"][k].as_f64().unwrap();
        assert!(rms <= max && max < BOUND_DEG, "joint {k}: {j}");
    }
    // Latency: present, positive, ordered; the median under one control period (10 ms).
    // The largest is left loose: on a shared machine the host can be preempted for a while.
    for key in ["latency", "latency_host", "latency_bus"] {
        let l = &j[key];
        let (med, p99, max) = (
            l["median_ms"].as_f64().unwrap(),
            l["p99_ms"].as_f64().unwrap(),
            l["max_ms"].as_f64().unwrap(),
        );
        assert!(
            0.0 < med && med <= p99 && p99 <= max && med < 10.0,
            "{key}: {j}"
        );
        assert!(max < 1000.0, "{key}: {j}");
    }
    assert!(
        j["latency_basis"].as_str().unwrap().contains("simulated"),
        "{j}"
    );
    // Its parts add up: the bus's time is simulated (deterministic), the host's small.
    let bus = j["latency_bus"]["median_ms"].as_f64().unwrap();
    let total = j["latency"]["median_ms"].as_f64().unwrap();
    assert!(bus > 0.1 && total >= bus, "{j}");
    // The recording: one episode, the leader as the action, the follower as the
    // observation; the bound checked again from what was recorded.
    let r = read_recording(&rec).unwrap();
    assert!(r.damage.is_empty(), "{:?}", r.damage);
    assert_eq!(r.episodes.len(), 1, "{:?}", r.episodes);
    let (e, states) = r.episode_states(0).unwrap();
    assert_eq!(e.task, "copy the hand");
    let actions: Vec<_> = r
        .commands
        .iter()
        .filter(|(t, _)| (e.start_ns..=e.end_ns).contains(t))
        .collect();
    assert_eq!(states.len(), 1001);
    assert_eq!(actions.len(), 1001);
    let mut worst_recorded = 0.0f64;
    let mut leader_moved = 0.0f64;
    for ((ts, s), (ta, a)) in states.iter().zip(&actions) {
        assert_eq!(ts, ta, "an observation without its action");
        leader_moved = leader_moved.max((a - actions[0].1).amax());
        if ts - e.start_ns >= SETTLE_NS {
            worst_recorded = worst_recorded.max((s.position - a).amax().to_degrees());
        }
    }
    // The hand moved the leader well away (the figure is about following something).
    assert!(leader_moved > 0.3, "the leader moved {leader_moved} rad");
    assert!(worst_recorded < BOUND_DEG, "{worst_recorded} deg");
    assert!(
        (worst_recorded - worst).abs() < 1e-6,
        "{worst_recorded} vs {j}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn follow_refuses_bad_settings_naming_the_option() {
    for (args, want) in [
        (vec!["--rate", "0"], "--rate"),
        (vec!["--seconds=-1"], "--seconds"),
        (vec!["--task-text", " "], "--task-text"),
        (
            vec!["--follower", "/dev/null-arm", "--port", "/dev/null-arm2"],
            "--follower",
        ),
        // A leader that cannot be opened: a clear error, no hang.
        (
            vec!["--leader", "/dev/no-such-leader"],
            "cannot open the leader arm",
        ),
    ] {
        let mut a = vec!["follow", "--fast"];
        a.extend(args);
        let e = fails(&a);
        assert!(e.contains(want), "{a:?}: {e}");
    }
}

#[test]
fn ctrl_c_stops_the_follower_and_keeps_a_readable_episode() {
    let dir = tmp("follow-int");
    let rec = dir.join("int.mcap");
    let partial = dir.join("int.mcap.partial");
    // In real time, 30 s: stopped after about a second of following.
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args([
            "follow",
            "--seconds",
            "30",
            "--record",
            rec.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("arm-cli runs");
    let t = std::time::Instant::now();
    while std::fs::metadata(&partial).map_or(true, |m| m.len() < 1000) {
        assert!(t.elapsed().as_secs() < 20, "no recording appeared");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let ok = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("stopped by Ctrl-C"), "{err}");
    assert!(t.elapsed().as_secs() < 25, "it did not stop at once");
    // The episode's marks pair: its start and end, with the cycles between.
    let r = read_recording(&rec).unwrap();
    assert_eq!(r.episodes.len(), 1, "{:?}", r.episodes);
    let (_, states) = r.episode_states(0).unwrap();
    assert!(
        states.len() > 50 && states.len() < 2900,
        "{} states",
        states.len()
    );
    // Both marks written (not an open episode the reader has to close).
    let bytes = std::fs::read(&rec).unwrap();
    let marks = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/episode")
        .count();
    assert_eq!(marks, 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn follow_reads_its_settings_from_a_task_file() {
    let dir = tmp("follow-task");
    let file = dir.join("follow.toml");
    let shown = crate::app::stdout_ok(&["task", "show", "follow"]);
    let edited = shown
        .lines()
        .map(|l| {
            if l.starts_with("seconds") {
                "seconds = 2.0"
            } else if l.starts_with("rate_hz") {
                "rate_hz = 50.0"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert_ne!(edited, shown.trim_end(), "{shown}");
    std::fs::write(&file, edited).unwrap();
    let j = arm_cli_json(&[
        "follow",
        "--task",
        file.to_str().unwrap(),
        "--fast",
        "--json",
    ]);
    // 2 s at 50 Hz, both ends included.
    assert_eq!(j["cycles"], 101, "{j}");
    assert_eq!(j["rate_hz"], 50.0, "{j}");
    let _ = std::fs::remove_dir_all(&dir);
}
