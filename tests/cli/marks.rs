//! The camera tasks on pen marks: `trace` follows a drawn line, `rings` touches drawn
//! circles' centres; each run simulated, fast, with its figure in the JSON and recorded.

use std::collections::BTreeMap;

use crate::app::{stderr_fail as fails, tmp};
use crate::arm_cli_json;

/// The recording's topics (message counts) and metadata.
fn recording(path: &std::path::Path) -> (BTreeMap<String, usize>, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut topics = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP") {
        *topics
            .entry(m.expect("message").channel.topic.clone())
            .or_insert(0) += 1;
    }
    let mut metadata = BTreeMap::new();
    for r in mcap::read::LinearReader::new(&bytes).expect("MCAP") {
        if let mcap::records::Record::Metadata(m) = r.expect("record") {
            metadata.extend(m.metadata);
        }
    }
    (topics, metadata)
}

#[test]
fn trace_follows_the_drawn_line_within_a_millimetre_and_records_it() {
    let dir = tmp("trace");
    let rec = dir.join("trace.mcap");
    let r = arm_cli_json(&[
        "trace",
        "--fast",
        "--json",
        "--seed",
        "4",
        "--record",
        rec.to_str().unwrap(),
    ]);
    let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} in {r}"));
    // Ten seeded scenes measured max 0.66..1.06 mm, rms 0.33..0.38 mm (BENCHMARKS.md).
    assert!(f("max_mm") < 1.5, "{r}");
    assert!(f("rms_mm") < 0.6, "{r}");
    // The centreline found in the image: within a tenth of a pen (1.5 mm) of the truth.
    assert!(f("found_max_mm") < 0.15, "{r}");
    // The whole line is traced (its ends a pen width or so short), at 20 mm/s.
    assert!(f("path_length_mm") > f("line_length_mm") - 4.0, "{r}");
    assert!(
        f("samples") >= (f("path_length_mm") / 20.0 * 100.0).floor(),
        "{r}"
    );
    let (topics, meta) = recording(&rec);
    assert_eq!(
        meta.get("task").map(String::as_str),
        Some("trace"),
        "{meta:?}"
    );
    assert!(topics.get("/joint_commands").copied().unwrap_or(0) as f64 >= f("samples"));
    // The camera's one look is recorded with the motion.
    assert_eq!(
        topics.get("/camera/image/compressed"),
        Some(&1),
        "{topics:?}"
    );
}

#[test]
fn rings_touches_every_drawn_centre() {
    let dir = tmp("rings");
    let rec = dir.join("rings.mcap");
    let r = arm_cli_json(&[
        "rings",
        "--fast",
        "--json",
        "--seed",
        "4",
        "--rings",
        "4",
        "--record",
        rec.to_str().unwrap(),
    ]);
    assert_eq!(r["rings"], 4, "{r}");
    assert_eq!(r["touches"].as_array().map(Vec::len), Some(4), "{r}");
    assert_eq!(r["missed"], 0, "{r}");
    // Ten seeded scenes measured touch errors up to 1.0 mm (BENCHMARKS.md).
    assert!(r["max_error_mm"].as_f64().unwrap() < 1.5, "{r}");
    for t in r["touches"].as_array().unwrap() {
        assert!(t["found_error_mm"].as_f64().unwrap() < 0.2, "{t}");
    }
    let (_, meta) = recording(&rec);
    assert_eq!(
        meta.get("task").map(String::as_str),
        Some("rings"),
        "{meta:?}"
    );
}

#[test]
fn bad_mark_settings_name_their_field() {
    for (args, field) in [
        (
            vec!["trace", "--fast", "--pen-mm", "0"],
            "pen_mm (--pen-mm)",
        ),
        (vec!["trace", "--fast", "--speed-mm-s", "NaN"], "speed_mm_s"),
        (vec!["trace", "--fast", "--length-mm", "900"], "length_mm"),
        (vec!["rings", "--fast", "--rings", "0"], "rings (--rings)"),
        (vec!["rings", "--fast", "--pen-mm", "4"], "radius_mm"),
        (
            vec!["rings", "--fast", "--rings", "12"],
            "rings (--rings): only",
        ),
    ] {
        let e = fails(&args);
        assert!(e.contains(field), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    }
}
