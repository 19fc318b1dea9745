//! End-to-end tests of the app commands: model files, URDF, circle runs with recordings
//! and plots, moves, probe, report.

use std::path::{Path, PathBuf};

use arm_core::{ArmModel, Joints, forward};

use crate::{arm_cli, arm_cli_json, vectors};

/// A fresh, empty temporary folder for the test `name`.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("arm-cli-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Run `arm-cli`, require success, return its stdout.
/// A missing port or calibration is reported before the plan is printed (issue 24: it
/// came after 87 lines of tables); `--no-run` still prints the plan without an arm.
#[test]
fn circle_checks_the_arm_before_printing_its_plan() {
    for extra in [
        &["--port", "/dev/arm-cli-no-such-port"][..],
        &["--calibration", "/nonexistent/arm-cli-cal.toml"][..],
    ] {
        let mut args = vec!["circle"];
        args.extend_from_slice(extra);
        let out = arm_cli(&args);
        assert!(!out.status.success(), "{args:?}");
        assert!(
            out.stdout.is_empty(),
            "{args:?} printed {} bytes first",
            out.stdout.len()
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("cannot"), "{err}");
    }
    let plan = stdout_ok(&["circle", "--port", "/dev/arm-cli-no-such-port", "--no-run"]);
    assert!(plan.contains("Problem 3"), "{plan}");
}

pub fn stdout_ok(args: &[&str]) -> String {
    let out = arm_cli(args);
    assert!(
        out.status.success(),
        "arm-cli {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run `arm-cli`, require failure, return its stderr.
pub fn stderr_fail(args: &[&str]) -> String {
    let out = arm_cli(args);
    assert!(!out.status.success(), "arm-cli {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The tip `tip = (x, y, z)` that `out` prints is within 1 mm of `want` (mm).
pub fn assert_tip_at(out: &str, want: [f64; 3]) {
    let tip: Vec<f64> = out
        .split("tip = (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .expect("tip printed")
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    assert!(
        tip.len() == 3 && tip.iter().zip(want).all(|(t, w)| (t - w).abs() < 1.0),
        "{out}"
    );
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_example_model_file_is_the_built_in_arm() {
    let m = arm::model_file::read_model(&repo().join("models/dtu.toml")).expect("dtu.toml reads");
    assert_eq!(m, ArmModel::dtu());
    let out = stdout_ok(&["model", "check", "models/dtu.toml"]);
    assert!(out.contains("ok"));
}

#[test]
fn model_show_round_trips_through_a_file() {
    let d = tmp("model");
    let text = stdout_ok(&["model", "show"]);
    let p = d.join("shown.toml");
    std::fs::write(&p, &text).unwrap();
    assert_eq!(arm::model_file::read_model(&p).unwrap(), ArmModel::dtu());
    // A file given to show comes back as it was read.
    let again = stdout_ok(&["model", "show", "--file", p.to_str().unwrap()]);
    assert_eq!(
        arm::model_file::parse_model(&again, "t").unwrap(),
        ArmModel::dtu()
    );
}

#[test]
fn a_bad_model_file_names_the_field_and_the_reason() {
    let d = tmp("badmodel");
    let good = std::fs::read_to_string(repo().join("models/dtu.toml")).unwrap();
    // The parser's refusals are tested in src/model_file.rs; here, that the command shows
    // the field and the reason, short.
    let cases = [
        ("a_mm = 93.0", "a_mm = 0.093", "joint[2].a_mm", "metres"),
        ("alpha_rad = 0.0", "alpha = 0.0", "alpha", "unknown field"),
    ];
    for (from, to, field, reason) in cases {
        let p = d.join("bad.toml");
        std::fs::write(&p, good.replacen(from, to, 1)).unwrap();
        let err = stderr_fail(&["model", "check", p.to_str().unwrap()]);
        assert!(
            err.contains(field) && err.contains(reason),
            "{from} -> {to}: {err}"
        );
        assert!(err.trim_end().lines().count() <= 6, "{err}");
    }
    let err = stderr_fail(&["model", "check", d.join("missing.toml").to_str().unwrap()]);
    assert!(err.contains("cannot read model file"), "{err}");
}

#[test]
fn urdf_has_every_joint_and_frame() {
    let d = tmp("urdf");
    let p = d.join("arm.urdf");
    stdout_ok(&["urdf", "--out", p.to_str().unwrap()]);
    let robot = urdf_rs::read_file(&p).expect("URDF parses");
    let joints: Vec<_> = robot.joints.iter().map(|j| j.name.as_str()).collect();
    for name in ["joint1", "joint2", "joint3", "joint4"] {
        assert!(joints.contains(&name), "{name}");
    }
    let links: Vec<_> = robot.links.iter().map(|l| l.name.as_str()).collect();
    for name in ["base_link", "stylus_tip", "camera", "camera_optical"] {
        assert!(links.contains(&name), "{name}");
    }
    let mass: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
    // 60 + 80 + 80 + 40 g (spec/ARM.md).
    assert!((mass - 0.26).abs() < 1e-12);
}

/// Every message of an MCAP file: (topic, log time, publish time, data).
fn mcap_messages(path: &Path) -> Vec<(String, u64, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("recording readable");
    mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| {
            let m = m.expect("message");
            (
                m.channel.topic.clone(),
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            )
        })
        .collect()
}

#[test]
fn circle_runs_on_the_simulated_arm_and_records() {
    let d = tmp("circle");
    let rec = d.join("c.mcap");
    let out = stdout_ok(&["circle", "--fast", "--record", rec.to_str().unwrap()]);
    assert!(
        out.contains("Run on the simulated arm: 801/801 cycles"),
        "{out}"
    );
    let msgs = mcap_messages(&rec);
    let tips: Vec<arm::record::msgs::PoseStamped> = msgs
        .iter()
        .filter(|(t, ..)| t == "/tip_pose")
        .map(|(_, _, _, d)| cdr::deserialize(d).expect("PoseStamped"))
        .collect();
    assert_eq!(tips.len(), 801);
    // The measured tip follows the problem-3 circle (the servos lag a few mm).
    let targets = vectors("seed-problems.json")["problem3_tip_targets_mm"].clone();
    let centre = [150.0, 0.0, 120.0];
    let r0 = {
        let t = &targets[0];
        ((t[1].as_f64().unwrap() - centre[1]).powi(2)
            + (t[2].as_f64().unwrap() - centre[2]).powi(2))
        .sqrt()
    };
    for p in &tips {
        let (x, y, z) = (
            p.pose.position.x * 1e3,
            p.pose.position.y * 1e3,
            p.pose.position.z * 1e3,
        );
        let r = ((y - centre[1]).powi(2) + (z - centre[2]).powi(2)).sqrt();
        assert!(
            (x - centre[0]).abs() < 8.0 && (r - r0).abs() < 8.0,
            "tip at {x} {y} {z}"
        );
    }
    for (_, log, publish, _) in &msgs {
        assert_eq!(log, publish);
    }
    // The measured joint states match their own /tf: tip from FK equals /tip_pose.
    let states: Vec<arm::record::msgs::JointState> = msgs
        .iter()
        .filter(|(t, ..)| t == "/joint_states")
        .map(|(_, _, _, d)| cdr::deserialize(d).expect("JointState"))
        .collect();
    let m = ArmModel::dtu();
    for (s, p) in states.iter().zip(&tips).step_by(80) {
        let q = Joints::from_column_slice(&s.position);
        let tip = forward(&m, &q).stylus(&m).translation.vector;
        assert!((tip.x - p.pose.position.x).abs() < 1e-12);
        assert_eq!(s.header.stamp, p.header.stamp);
    }
}

#[test]
fn circle_plots_are_written() {
    let d = tmp("plots");
    let out = stdout_ok(&["circle", "--no-run", "--plots", d.to_str().unwrap()]);
    assert!(out.contains("wrote 12 figures"), "{out}");
    for name in [
        "tip_path",
        "tip_deviation",
        "joints",
        "condition",
        "static_torques",
        "dynamic_torques",
    ] {
        let png = std::fs::read(d.join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[..4], b"\x89PNG", "{name}");
        let svg = std::fs::read_to_string(d.join(format!("{name}.svg"))).unwrap();
        assert!(
            svg.contains("<svg")
                && (svg.contains(", s") || svg.contains("deg") || svg.contains("mm")),
            "{name}"
        );
    }
}

#[test]
fn move_and_home_reach_their_targets() {
    let out = stdout_ok(&["move", "150", "0", "120", "--fast"]);
    // The servos sag about 3 mm under the arm's weight; the move corrects for it.
    assert_tip_at(&out, [150.0, 0.0, 120.0]);
    let out = stdout_ok(&["home", "--fast", "--from", "0.3", "1.2", "-0.8", "-0.4"]);
    assert!(out.contains("moved on the simulated arm"), "{out}");
}

#[test]
fn moves_out_of_reach_or_limits_are_refused_before_moving() {
    let err = stderr_fail(&["move", "500", "0", "100", "--fast"]);
    assert!(
        err.contains("out of reach") && err.contains("nothing moved"),
        "{err}"
    );
    let err = stderr_fail(&["move", "150", "0", "120", "--fast", "--pitch", "nan"]);
    assert!(err.contains("finite"), "{err}");
    let err = stderr_fail(&[
        "move",
        "150",
        "0",
        "120",
        "--port",
        "/dev/arm-cli-no-such-port",
    ]);
    assert!(err.contains("cannot open the arm"), "{err}");
}

/// `arm-cli probe --fast --json --seed SEED` with `more` options.
fn probe_json(seed: u64, more: &[&str]) -> serde_json::Value {
    let seed = seed.to_string();
    let mut args = vec!["probe", "--fast", "--json", "--seed", &seed];
    args.extend_from_slice(more);
    arm_cli_json(&args)
}

/// The touches of a probe report that landed on a red candy.
fn hits(r: &serde_json::Value) -> u64 {
    let touches = r["touches"].as_array().unwrap();
    touches.iter().filter(|t| t["hit"] == true).count() as u64
}

#[test]
fn probe_touches_every_red_candy() {
    let d = tmp("probe");
    let rec = d.join("p.mcap");
    let r = probe_json(5, &["--candies", "14", "--record", rec.to_str().unwrap()]);
    let reds = r["reds"].as_u64().unwrap();
    assert!(reds >= 1);
    assert_eq!(hits(&r), reds, "{r:#}");
    assert_eq!(r["wrong"], 0);
    assert!(r["missed"].as_array().unwrap().is_empty());
    // A Smartie is 11 mm across: every touch lands well inside one.
    assert!(r["max_error_mm"].as_f64().unwrap() < 3.0, "{r:#}");
    let views = r["views"].as_u64().unwrap() as usize;
    let msgs = mcap_messages(&rec);
    let images = msgs
        .iter()
        .filter(|(t, ..)| t == "/camera/image/compressed")
        .count();
    let notes = msgs
        .iter()
        .filter(|(t, ..)| t == "/camera/annotations")
        .count();
    assert_eq!(images, views);
    assert_eq!(notes, views);
    let img: arm::record::msgs::CompressedImage = cdr::deserialize(
        &msgs
            .iter()
            .find(|(t, ..)| t == "/camera/image/compressed")
            .unwrap()
            .3,
    )
    .unwrap();
    assert_eq!(img.format, "jpeg");
    assert_eq!(&img.data[..2], &[0xFF, 0xD8]);
}

/// The any-surface detector (issue 21) in the probe: the size from the camera pose, every
/// red touched once, none wrong, over a few scenes.
#[test]
fn probe_with_the_any_surface_detector_touches_every_red() {
    for seed in [5u64, 21, 33] {
        let r = probe_json(seed, &["--candies", "14", "--detector", "any-surface"]);
        let reds = r["reds"].as_u64().unwrap();
        assert_eq!(hits(&r), reds, "seed {seed}: {r:#}");
        assert_eq!(r["wrong"], 0, "seed {seed}");
        assert!(r["missed"].as_array().unwrap().is_empty(), "seed {seed}");
    }
    let err = stderr_fail(&["probe", "--fast", "--detector", "hsv"]);
    assert!(err.contains("detector (--detector)"), "{err}");
}

#[test]
fn probe_touches_touching_reds_once_each_over_ten_seeds() {
    // The scene puts most reds in touching rows of up to four.
    for seed in 20..30 {
        let r = probe_json(seed, &[]);
        let reds = r["reds"].as_u64().unwrap();
        assert_eq!(hits(&r), reds, "seed {seed}: {r:#}");
        assert_eq!(
            r["touches"].as_array().unwrap().len() as u64,
            reds,
            "seed {seed}: a red touched twice"
        );
        assert_eq!(r["wrong"], 0, "seed {seed}");
        assert!(r["missed"].as_array().unwrap().is_empty(), "seed {seed}");
        assert!(
            r["max_error_mm"].as_f64().unwrap() < 3.0,
            "seed {seed}: {r:#}"
        );
    }
}

/// `detect --learn` (issue 21): a colour model fitted to another set-up from counts alone
/// does at least as well on the half it was not fitted on, is written once, and is used
/// by `--colour-model`; `--eval --method any-surface` prints MARPE.
#[test]
fn detect_learn_fits_a_colour_model_that_holds_on_the_other_half() {
    let dir = repo().join("../shared/photos/put-candies");
    let d = tmp("learn");
    let out = d.join("lab.toml");
    let dirs = dir.to_str().unwrap();
    let outs = out.to_str().unwrap();
    let palette = "red,yellow,green,purple";
    let text = stdout_ok(&[
        "detect",
        "--learn",
        dirs,
        "--out",
        outs,
        "--palette",
        palette,
    ]);
    // "... red exact B of N before, A after; MARPE X % before, Y % after"
    let nums: Vec<f64> = text
        .lines()
        .next()
        .unwrap()
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .filter_map(|w| w.parse().ok())
        .collect();
    let [_, _, before, n, after, m_before, m_after] = nums[..] else {
        panic!("{text}");
    };
    assert!(n >= 9.0 && after >= before && m_after <= m_before, "{text}");
    let err = stderr_fail(&["detect", "--learn", dirs, "--out", outs]);
    assert!(err.contains("does not write over a file"), "{err}");
    let eval = stdout_ok(&[
        "detect",
        "--eval",
        dirs,
        "--method",
        "any-surface",
        "--colour-model",
        outs,
        "--palette",
        palette,
    ]);
    let last = eval.lines().last().unwrap();
    assert!(
        last.starts_with("19 photos: red count exact on ") && last.contains("MARPE"),
        "{last}"
    );
}

#[test]
fn detect_eval_prints_the_counts_and_the_summary() {
    let dir = repo().join("../shared/photos/skittles");
    let out = stdout_ok(&["detect", "--eval", dir.to_str().unwrap()]);
    assert!(out.contains("1.jpg"), "{out}");
    let last = out.lines().last().unwrap();
    assert!(
        last.starts_with("100 photos: red count exact on "),
        "{last}"
    );
    let all = stdout_ok(&[
        "detect",
        dir.join("1.jpg").to_str().unwrap(),
        "--colour",
        "all",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_str(&all).unwrap();
    let rows = rows.as_array().unwrap();
    assert!(rows.len() > 40, "{} candies", rows.len());
    assert!(
        rows.iter()
            .all(|r| r["colour"].is_string() && r["group"].is_u64())
    );
    let err = stderr_fail(&[
        "detect",
        dir.join("1.jpg").to_str().unwrap(),
        "--colour",
        "teal",
    ]);
    assert!(err.contains("--colour"), "{err}");
}

#[test]
fn probe_refuses_bad_counts() {
    let err = stderr_fail(&["probe", "--fast", "--candies", "0"]);
    assert!(err.contains("--candies"), "{err}");
}

#[test]
fn report_answers_every_problem() {
    let d = tmp("report");
    stdout_ok(&["report", "--out", d.to_str().unwrap(), "--seed", "3"]);
    let text = std::fs::read_to_string(d.join("report.md")).unwrap();
    for p in 1..=10 {
        assert!(text.contains(&format!("## Problem {p}:")), "problem {p}");
    }
    assert!(text.contains("## Problem 11b"));
    // Table 1, row 0, as the seed report has it (4 decimals).
    let row0 = &vectors("seed-problems.json")["problem3_table1_seed_4dp"][0];
    let cells: Vec<String> = (0..4)
        .map(|i| format!("{:.4}", row0[i].as_f64().unwrap()))
        .collect();
    assert!(
        text.contains(&format!("| 0 | 0.0000 | {} |", cells.join(" | "))),
        "row 0"
    );
    for f in [
        "tip_path.png",
        "condition.png",
        "probe_map.png",
        "probe_view_01.png",
    ] {
        assert!(d.join("figures").join(f).exists(), "{f}");
    }
}

#[test]
fn probe_with_image_files_instead_of_a_camera_finds_the_same_candies() {
    let d = tmp("probe-files");
    let plots = d.join("plots");
    let sim = probe_json(8, &["--candies", "10", "--plots", plots.to_str().unwrap()]);
    // The annotated views of the simulated run stand in for the camera's pictures.
    let frames = d.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for e in std::fs::read_dir(&plots).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_str().unwrap().to_owned();
        if name.starts_with("probe_view_") && name.ends_with(".png") {
            std::fs::copy(&p, frames.join(&name)).unwrap();
        }
    }
    let cam = probe_json(
        8,
        &["--candies", "10", "--camera", frames.to_str().unwrap()],
    );
    assert_eq!(cam["ground_truth"], false);
    let pos = |r: &serde_json::Value| -> Vec<(f64, f64)> {
        r["located"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| {
                (
                    l["position"][0].as_f64().unwrap(),
                    l["position"][1].as_f64().unwrap(),
                )
            })
            .collect()
    };
    let (a, b) = (pos(&sim), pos(&cam));
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(&b) {
        assert!((p.0 - q.0).hypot(p.1 - q.1) < 0.002, "{p:?} vs {q:?}");
    }
    let err = stderr_fail(&[
        "probe",
        "--fast",
        "--camera",
        d.join("empty").to_str().unwrap(),
    ]);
    assert!(err.contains("camera") || err.contains("frames"), "{err}");
}

#[test]
fn circle_takes_a_model_file_for_the_tables_the_plan_and_the_run() {
    let d = tmp("circle-model");
    let file = repo().join("models/dtu.toml");
    let file = file.to_str().unwrap();
    let default = arm_cli_json(&["circle", "--json", "--no-run"]);
    let same = arm_cli_json(&["circle", "--json", "--no-run", "--model", file]);
    // The example file is the built-in arm: the same answers, another arm description.
    assert_eq!(default["problem3_8_9"], same["problem3_8_9"]);
    let (a, b) = (&default["problems_6_7_8_10"], &same["problems_6_7_8_10"]);
    assert_eq!(a["torques"], b["torques"]);
    assert_eq!(a["i0"], 6.515e-5);
    assert!(b["i0"].is_null(), "{b}");
    assert_eq!(b["model"], file);
    // A heavier wrist link raises the gravity torques of the plan.
    let text = std::fs::read_to_string(file).unwrap();
    let heavy = text.replacen("mass_kg = 0.04", "mass_kg = 0.08", 1);
    assert_ne!(heavy, text, "the example file's wrist mass line changed");
    let heavy_path = d.join("heavy.toml");
    std::fs::write(&heavy_path, heavy).unwrap();
    let h = arm_cli_json(&[
        "circle",
        "--json",
        "--no-run",
        "--model",
        heavy_path.to_str().unwrap(),
    ]);
    let peak = |v: &serde_json::Value| {
        v["problems_6_7_8_10"]["torques"]["peak_gravity_nmm"][1]
            .as_f64()
            .expect("peak gravity torque of joint 2")
    };
    assert!(
        peak(&h) > peak(&same) + 1.0,
        "{} vs {}",
        peak(&h),
        peak(&same)
    );
    // And it runs on the simulated arm with that model.
    let out = stdout_ok(&["circle", "--fast", "--model", heavy_path.to_str().unwrap()]);
    assert!(out.contains("tracking"), "{out}");
    // --i0 belongs to the built-in arm.
    let e = stderr_fail(&["circle", "--no-run", "--model", file, "--i0", "1e-5"]);
    assert!(e.contains("--i0") && e.contains("drop one"), "{e}");
}

#[test]
fn detect_refuses_an_image_over_the_pixel_budget_before_decoding_it() {
    // A 74-byte PNG that declares 20000x20000 px, 8-bit RGB (1.2 GB of pixels if decoded):
    // signature, IHDR, an IDAT with the first 1000 bytes of rows, IEND (made with Python's
    // zlib).
    const HUGE_PNG: [u8; 74] = [
        0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44,
        0x52, 0x00, 0x00, 0x4e, 0x20, 0x00, 0x00, 0x4e, 0x20, 0x08, 0x02, 0x00, 0x00, 0x00, 0x6c,
        0x12, 0xd1, 0x6e, 0x00, 0x00, 0x00, 0x11, 0x49, 0x44, 0x41, 0x54, 0x78, 0xda, 0x63, 0x60,
        0x18, 0x05, 0xa3, 0x60, 0x14, 0x0c, 0x77, 0x00, 0x00, 0x03, 0xe8, 0x00, 0x01, 0xce, 0x49,
        0x4c, 0x58, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82,
    ];
    let d = tmp("huge-image");
    let png = d.join("huge.png");
    std::fs::write(&png, HUGE_PNG).expect("write");
    let err = stderr_fail(&["detect", png.to_str().expect("utf-8 path")]);
    assert!(
        err.contains("20000x20000") && err.contains("megapixels"),
        "{err}"
    );
    let err = stderr_fail(&["detect", d.to_str().expect("utf-8 path")]);
    assert!(err.contains("folder"), "{err}");
}
