//! `teach` and `replay` on the simulated arm: a scripted hand teaches episodes, replay
//! runs one again; the figures checked against the recordings themselves.

use std::collections::BTreeMap;
use std::path::Path;

use crate::app::{stderr_fail as fails, tmp};
use crate::arm_cli_json;

/// `(topic, stamp ns, CDR)` of every message, in stamp order.
fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut v: Vec<_> = mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| {
            let m = m.expect("message");
            (m.channel.topic.clone(), m.log_time, m.data.to_vec())
        })
        .collect();
    v.sort_by_key(|m| m.1);
    v
}

/// The tip positions of `/tip_pose` (geometry_msgs/PoseStamped) stamped within `range`.
fn tips(msgs: &[(String, u64, Vec<u8>)], range: std::ops::RangeInclusive<u64>) -> Vec<[f64; 3]> {
    msgs.iter()
        .filter(|m| m.0 == "/tip_pose" && range.contains(&m.1))
        .map(|(_, _, d)| {
            let p: arm::record::msgs::PoseStamped = cdr::deserialize(d).expect("a pose");
            [p.pose.position.x, p.pose.position.y, p.pose.position.z]
        })
        .collect()
}

fn distance_to_polyline(line: &[[f64; 3]], p: &[f64; 3]) -> f64 {
    let sub = |a: &[f64; 3], b: &[f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    line.windows(2)
        .map(|w| {
            let d = sub(&w[1], &w[0]);
            let u = if dot(&d, &d) > 0.0 {
                (dot(&sub(p, &w[0]), &d) / dot(&d, &d)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let c = [w[0][0] + d[0] * u, w[0][1] + d[1] * u, w[0][2] + d[2] * u];
            dot(&sub(p, &c), &sub(p, &c)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_scripted_hand_teaches_two_episodes_and_replay_follows_within_3_mm() {
    let dir = tmp("teach");
    let demo = dir.join("demo.mcap");
    let demo_s = demo.to_str().unwrap();
    let r = arm_cli_json(&[
        "teach",
        "--out",
        demo_s,
        "--fast",
        "--json",
        "--episodes",
        "2",
        "--seconds",
        "10",
        "--rate",
        "50",
        "--task-text",
        "wave",
    ]);
    let eps = r["episodes"].as_array().expect("episodes");
    assert_eq!(eps.len(), 2, "{r}");
    for e in eps {
        // 10 s at 50 Hz, both ends read.
        assert_eq!(e["samples"].as_u64(), Some(501), "{e}");
        assert_eq!(e["task"].as_str(), Some("wave"), "{e}");
        assert!(
            e["tip_travel_mm"].as_f64().unwrap() > 100.0,
            "the hand moved the arm: {e}"
        );
    }
    assert_eq!(r["hand"].as_str(), Some("scripted"));
    // The recording: an /episode start and end per episode, every sample on /joint_states.
    let msgs = messages(&demo);
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &msgs {
        *count.entry(m.0.as_str()).or_insert(0) += 1;
    }
    assert_eq!(count.get("/episode"), Some(&4), "{count:?}");
    assert_eq!(count.get("/joint_states"), Some(&1002), "{count:?}");
    assert_eq!(
        count.get("/joint_commands"),
        None,
        "nothing is commanded while taught"
    );
    let marks: Vec<u64> = msgs
        .iter()
        .filter(|m| m.0 == "/episode")
        .map(|m| m.1)
        .collect();
    let taught = tips(&msgs, marks[2]..=marks[3]);
    assert_eq!(taught.len(), 501);

    // Replay episode 1, recorded; its measured tip never strays 3 mm from the taught tip's
    // path (the bound), measured here from the two recordings' /tip_pose.
    let rep = dir.join("replay.mcap");
    let out = arm_cli_json(&[
        "replay",
        demo_s,
        "--episode",
        "1",
        "--fast",
        "--json",
        "--record",
        rep.to_str().unwrap(),
    ]);
    assert_eq!(out["task"].as_str(), Some("wave"), "{out}");
    assert!(out["max_deviation_mm"].as_f64().unwrap() < 3.0, "{out}");
    assert!(
        (out["replay_seconds"].as_f64().unwrap() - 10.0).abs() < 0.2,
        "{out}"
    );
    let replayed = tips(&messages(&rep), 0..=u64::MAX);
    assert!(replayed.len() >= 1000, "{} tips", replayed.len());
    let worst = replayed
        .iter()
        .map(|p| distance_to_polyline(&taught, p))
        .fold(0.0, f64::max);
    assert!(
        worst < 0.003,
        "the replay strays {:.2} mm from the taught path",
        worst * 1e3
    );

    // Half speed takes twice as long.
    let slow = arm_cli_json(&["replay", demo_s, "--speed", "0.5", "--fast", "--json"]);
    assert!(
        (slow["replay_seconds"].as_f64().unwrap() - 20.0).abs() < 0.3,
        "{slow}"
    );
}

#[test]
fn teach_and_replay_refuse_bad_settings_saying_what_to_do() {
    let dir = tmp("teach-bad");
    let demo = dir.join("d.mcap");
    let demo_s = demo.to_str().unwrap();
    let e = fails(&["teach", "--out", demo_s, "--fast", "--rate", "0"]);
    assert!(e.contains("rate_hz"), "{e}");
    let e = fails(&[
        "teach",
        "--out",
        demo_s,
        "--fast",
        "--hand",
        "scripted",
        "--seconds",
        "0",
    ]);
    assert!(e.contains("seconds"), "{e}");
    assert!(!demo.exists(), "nothing recorded for refused settings");
    arm_cli_json(&[
        "teach",
        "--out",
        demo_s,
        "--fast",
        "--json",
        "--seconds",
        "2",
    ]);
    let e = fails(&["teach", "--out", demo_s, "--fast", "--seconds", "2"]);
    assert!(e.contains("--force"), "an existing recording is kept: {e}");
    let e = fails(&["replay", demo_s, "--fast", "--episode", "3"]);
    assert!(e.contains("1 episode"), "{e}");
    let e = fails(&["replay", demo_s, "--fast", "--speed", "0"]);
    assert!(e.contains("speed"), "{e}");
    let not_mcap = dir.join("x.mcap");
    std::fs::write(&not_mcap, b"hello").unwrap();
    let e = fails(&["replay", not_mcap.to_str().unwrap(), "--fast"]);
    assert!(e.contains("not an MCAP file"), "{e}");
    let e = fails(&["replay", "--fast"]);
    assert!(e.contains("recording"), "{e}");
}

#[test]
fn teach_records_the_rendered_camera_at_its_rate() {
    let dir = tmp("teach-camera");
    let demo = dir.join("cam.mcap");
    arm_cli_json(&[
        "teach",
        "--out",
        demo.to_str().unwrap(),
        "--fast",
        "--json",
        "--seconds",
        "2",
        "--camera-hz",
        "5",
    ]);
    let msgs = messages(&demo);
    let images = msgs
        .iter()
        .filter(|m| m.0 == "/camera/image/compressed")
        .count();
    // 0, 0.2, ..., 2.0 s.
    assert_eq!(images, 11);
    let e = fails(&[
        "teach",
        "--out",
        demo.to_str().unwrap(),
        "--force",
        "--fast",
        "--camera-hz",
        "500",
    ]);
    assert!(e.contains("camera_hz"), "{e}");
}
