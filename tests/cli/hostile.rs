//! Hostile files, recordings and clients (issue 23): bounded reads, strict fixed-length
//! arrays, `recover` that destroys nothing, `view` on damaged recordings, the live server
//! under slow and many clients.

use std::path::{Path, PathBuf};

use crate::app::{stderr_fail, tmp};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

#[test]
fn endless_files_are_refused_fast_naming_the_bound() {
    let photo = crate::shared_dir().join("spec/frames.png");
    let photo = s(&photo);
    let q = ["--q", "0", "1", "0", "0"];
    let cases: [&[&str]; 6] = [
        &["circle", "--no-run", "--task", "/dev/zero"],
        &["model", "check", "/dev/zero"],
        &["detect", photo, "--params", "/dev/zero"],
        &["detect", photo, "--colour-model", "/dev/zero"],
        &[
            "detect",
            photo,
            "--intrinsics",
            "/dev/zero",
            q[0],
            q[1],
            q[2],
            q[3],
            q[4],
        ],
        &[
            "detect",
            photo,
            "--model",
            "/dev/zero",
            q[0],
            q[1],
            q[2],
            q[3],
            q[4],
        ],
    ];
    for args in cases {
        let t = std::time::Instant::now();
        let e = stderr_fail(args);
        assert!(
            t.elapsed().as_secs_f64() < 5.0,
            "{args:?} took {:?}",
            t.elapsed()
        );
        assert!(
            e.contains("longer than") && e.contains(" bytes"),
            "{args:?}: {e}"
        );
    }
}

#[test]
fn a_task_file_with_a_longer_centre_is_refused_naming_the_field() {
    let d = tmp("longcentre");
    let f = d.join("circle.toml");
    for (text, got) in [
        ("centre_mm = [150.0, 0.0, 1.0, 2.0]\n", "4 values"),
        ("centre_mm = [150, 0, 120, 9e9, \"x\"]\n", "5 values"),
    ] {
        std::fs::write(&f, text).unwrap();
        let e = stderr_fail(&["circle", "--no-run", "--task", s(&f)]);
        assert!(
            e.contains("centre_mm") && e.contains(got) && e.contains("exactly 3"),
            "{e}"
        );
    }
}

#[test]
fn model_check_refuses_every_fixed_array_of_the_wrong_length() {
    let d = tmp("longmodel");
    let good = std::fs::read_to_string(repo().join("models/dtu.toml")).unwrap();
    let cases = [
        (
            "translation_mm = [0.0, 0.0, 0.0]",
            "translation_mm = [0.0, 0.0, 0.0, 5.0]",
            "tool.translation_mm",
        ),
        (
            "gravity_m_s2 = [0.0, 0.0, -9.81]",
            "gravity_m_s2 = [0.0, 0.0, -9.81, 1.0]",
            "gravity_m_s2",
        ),
        (
            "com_m = [0.0, -0.02, 0.0]",
            "com_m = [0.0, -0.02, 0.0, 0.0]",
            "link[0].com_m",
        ),
        (
            "optical_rotation = [[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]",
            "optical_rotation = [[0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]",
            "camera.optical_rotation",
        ),
        (
            "gravity_m_s2 = [0.0, 0.0, -9.81]",
            "gravity_m_s2 = [0.0, -9.81]",
            "gravity_m_s2",
        ),
    ];
    for (from, to, field) in cases {
        assert!(good.contains(from), "{from}");
        let p = d.join("bad.toml");
        std::fs::write(&p, good.replacen(from, to, 1)).unwrap();
        let e = stderr_fail(&["model", "check", s(&p)]);
        assert!(e.contains(field) && e.contains('3'), "{to}: {e}");
    }
}

#[test]
fn an_endless_standard_input_is_refused_naming_the_bound() {
    let t = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(["model", "eval"])
        .stdin(std::fs::File::open("/dev/zero").unwrap())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("longer than") && e.contains(" bytes"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
}

/// A short recording of a circle run on the simulated arm.
fn recording(d: &Path) -> PathBuf {
    let rec = d.join("run.mcap");
    crate::app::stdout_ok(&["circle", "--fast", "--record", s(&rec)]);
    rec
}

#[test]
fn recover_never_destroys_a_file() {
    let d = tmp("recover-safe");
    let rec = recording(&d);
    let size = std::fs::metadata(&rec).unwrap().len();
    let precious = d.join("precious.mcap");
    std::fs::write(&precious, b"precious").unwrap();
    let bad = d.join("bad.txt");
    std::fs::write(&bad, b"not a recording").unwrap();
    // A failing recovery, with or without --force, leaves an existing output as it was.
    for force in [false, true] {
        let mut args = vec!["recover", s(&bad), "--out", s(&precious)];
        if force {
            args.push("--force");
        }
        let e = stderr_fail(&args);
        assert!(e.contains("not an MCAP") || e.contains("exists"), "{e}");
        assert_eq!(std::fs::read(&precious).unwrap(), b"precious");
    }
    // A valid input does not replace an existing output without --force...
    let e = stderr_fail(&["recover", s(&rec), "--out", s(&precious)]);
    assert!(e.contains("exists") && e.contains("--force"), "{e}");
    assert_eq!(std::fs::read(&precious).unwrap(), b"precious");
    // ...and does with it.
    let out = crate::app::stdout_ok(&["recover", s(&rec), "--out", s(&precious), "--force"]);
    assert!(out.contains("complete"), "{out}");
    assert!(std::fs::read(&precious).unwrap().starts_with(b"\x89MCAP"));
    // Never onto the input: not by its own name, a hard link or a symlink, even forced.
    let hard = d.join("hard.mcap");
    std::fs::hard_link(&rec, &hard).unwrap();
    let soft = d.join("soft.mcap");
    std::os::unix::fs::symlink(&rec, &soft).unwrap();
    for out in [&rec, &hard, &soft] {
        let e = stderr_fail(&["recover", s(&rec), "--out", s(out), "--force"]);
        assert!(e.contains("is the recording itself"), "{e}");
        assert_eq!(std::fs::metadata(&rec).unwrap().len(), size);
    }
    // No temporary file is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}

#[test]
fn recover_reports_a_damaged_chunk_and_never_says_complete() {
    let d = tmp("recover-crc");
    let rec = recording(&d);
    let bytes = std::fs::read(&rec).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let c = &summary.chunk_indexes[0];
    let mut b = bytes.clone();
    b[(c.chunk_start_offset + c.chunk_length - c.compressed_size / 2) as usize] ^= 0x04;
    let damaged = d.join("damaged.mcap");
    std::fs::write(&damaged, &b).unwrap();
    let out = crate::app::stdout_ok(&["recover", s(&damaged), "--out", s(&d.join("fixed.mcap"))]);
    assert!(out.contains("damaged: chunk 1"), "{out}");
    assert!(!out.contains("it was rewritten as it was"), "{out}");
}

#[test]
fn view_reads_a_recording_with_any_flipped_bit_without_a_panic() {
    let d = tmp("view-flips");
    let rec = recording(&d);
    let bytes = std::fs::read(&rec).unwrap();
    let whole = arm::cmd::live::recording_json(&bytes, &rec).expect("the sound file shows");
    let t = std::time::Instant::now();
    let step = (bytes.len() / 60).max(1);
    let at: Vec<usize> = (8..200)
        .step_by(8)
        .chain((200..bytes.len()).step_by(step))
        .collect();
    let (mut shown, mut refused) = (0, 0);
    for (k, &i) in at.iter().enumerate() {
        let mut b = bytes.clone();
        b[i] ^= 1 << (k % 8);
        match arm::cmd::live::recording_json(&b, &rec) {
            Ok(json) => {
                assert!(
                    json.len() <= whole.len() + 64,
                    "flip at {i}: more than there was"
                );
                shown += 1;
            }
            Err(e) => {
                assert!(!format!("{e:#}").is_empty());
                refused += 1;
            }
        }
    }
    // Most single flips land in a chunk: the rest of the recording still shows.
    assert!(shown > refused, "{shown} shown, {refused} refused");
    assert!(t.elapsed().as_secs_f64() < 10.0, "{:?}", t.elapsed());
}
