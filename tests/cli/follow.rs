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
