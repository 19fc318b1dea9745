//! Every setting of a task reaches what runs: for each circle setting the commanded
//! trajectory recorded in `/joint_commands`, the recording's metadata and the figures
//! change as the setting says; task files; moves that do not arrive.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arm::plan::{Interpolant, PlanConfig, plan};
use arm_core::{ArmModel, Circle, Joints};
use nalgebra::Vector3;

use crate::app::{self, stderr_fail as fails, stdout_ok as ok};

fn tmp(name: &str) -> PathBuf {
    app::tmp(&format!("tasks-{name}"))
}

/// What a recording holds: the commanded joint states and the metadata.
struct Recording {
    /// Per cycle: position, effort.
    commands: Vec<(Joints, Joints)>,
    metadata: BTreeMap<String, String>,
}

fn read_recording(path: &Path) -> Recording {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut commands = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP") {
        let m = m.expect("message");
        if m.channel.topic == "/joint_commands" {
            let s: arm::record::msgs::JointState = cdr::deserialize(&m.data).expect("JointState");
            commands.push((
                Joints::from_column_slice(&s.position),
                Joints::from_column_slice(&s.effort),
            ));
        }
    }
    let mut metadata = BTreeMap::new();
    for r in mcap::read::LinearReader::new(&bytes).expect("MCAP") {
        if let mcap::records::Record::Metadata(m) = r.expect("record") {
            metadata.extend(m.metadata);
        }
    }
    Recording { commands, metadata }
}

/// The plan the test expects, sampled at the 100 Hz control rate.
fn expected(cfg: &PlanConfig) -> Vec<(Joints, Joints)> {
    let total = cfg.segment_time * (cfg.knots - 1) as f64;
    let samples = (total * 100.0).round() as usize + 1;
    let cfg = PlanConfig { samples, ..*cfg };
    // A plan this size is a few MB on the stack of an unoptimised build.
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(move || {
            let p = Box::new(plan(&ArmModel::dtu(), &cfg).expect("plan"));
            p.samples()
                .iter()
                .map(|s| (s.state.q, s.tau_total()))
                .collect()
        })
        .expect("thread")
        .join()
        .expect("plan thread")
}

/// Run the circle with `extra` flags, with neither lead nor correction (so that the goals
/// are the plan), recorded and plotted.
fn run(name: &str, extra: &[&str]) -> (Recording, PathBuf) {
    let d = tmp(name);
    let rec = d.join("c.mcap");
    let plots = d.join("plots");
    let mut args = vec![
        "circle",
        "--fast",
        "--lead-ms",
        "0",
        "--tracking-gain",
        "0",
        "--record",
        rec.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&args);
    (read_recording(&rec), plots)
}

fn assert_commands(r: &Recording, want: &[(Joints, Joints)], what: &str) {
    assert_eq!(r.commands.len(), want.len(), "{what}: cycles");
    for (k, ((q, tau), (wq, wtau))) in r.commands.iter().zip(want).enumerate() {
        assert!(
            (q - wq).amax() < 1e-9,
            "{what}: position at cycle {k}: {q} vs {wq}"
        );
        assert!((tau - wtau).amax() < 1e-9, "{what}: effort at cycle {k}");
    }
}

fn svg(plots: &Path, name: &str) -> String {
    std::fs::read_to_string(plots.join(format!("{name}.svg"))).expect("figure written")
}

/// Point counts of the figure's polylines.
fn polyline_points(svg: &str) -> Vec<usize> {
    svg.split("<polyline")
        .skip(1)
        .filter_map(|p| p.split("points=\"").nth(1))
        .filter_map(|p| p.split('"').next())
        .map(|p| p.split_whitespace().count())
        .collect()
}

fn settings(r: &Recording) -> toml::Table {
    r.metadata["settings_toml"]
        .parse::<toml::Table>()
        .expect("settings_toml parses")
}

#[test]
fn knots_and_interpolant_reach_the_arm_the_recording_and_the_plots() {
    let base = PlanConfig::default();
    let (r, plots) = run("knots", &["--knots", "21", "--interpolant", "joint-spline"]);
    let want = expected(&PlanConfig {
        knots: 21,
        segment_time: 8.0 / 20.0,
        interpolant: Interpolant::JointSpline,
        ..base
    });
    assert_commands(&r, &want, "21-knot joint spline");
    // ... and it is not the default 5-knot quintic.
    let five = expected(&base);
    let apart = r
        .commands
        .iter()
        .zip(&five)
        .map(|((q, _), (w, _))| (q - w).amax())
        .fold(0.0, f64::max);
    assert!(apart > 1e-3, "the run is the 5-knot quintic: {apart}");
    let s = settings(&r);
    assert_eq!(s["knots"].as_integer(), Some(21));
    assert_eq!(s["interpolant"].as_str(), Some("joint-spline"));
    assert!(svg(&plots, "tip_path").contains("21 knots, joint-spline"));
    assert!(svg(&plots, "joints").contains("21 knots, joint-spline"));
}

#[test]
fn samples_reach_the_plots_and_the_metadata_not_the_control_rate() {
    let (r, plots) = run("samples", &["--samples", "300"]);
    // The run is sampled at the control rate whatever problem 7's samples are.
    assert_commands(&r, &expected(&PlanConfig::default()), "300 samples");
    assert_eq!(settings(&r)["samples"].as_integer(), Some(300));
    let counts = polyline_points(&svg(&plots, "tip_deviation"));
    assert!(counts.contains(&300), "{counts:?}");
    let (_, default_plots) = run("samples-default", &[]);
    let counts = polyline_points(&svg(&default_plots, "tip_deviation"));
    assert!(
        counts.contains(&100) && !counts.contains(&300),
        "{counts:?}"
    );
}

#[test]
fn the_payload_reaches_the_commanded_torques_and_the_plots() {
    let (r, plots) = run("payload", &["--payload", "3"]);
    let want = expected(&PlanConfig {
        payload: 3.0,
        ..PlanConfig::default()
    });
    assert_commands(&r, &want, "3 N payload");
    // 2 N more at the tip needs more torque at the shoulder than 1 N does.
    let one = expected(&PlanConfig::default());
    assert!((r.commands[0].1[1] - one[0].1[1]).abs() > 0.05);
    assert_eq!(settings(&r)["payload_n"].as_float(), Some(3.0));
    assert!(svg(&plots, "static_torques").contains("holding 3 N"));
    assert!(svg(&plots, "dynamic_torques").contains("holding 3 N"));
}

#[test]
fn pitch_circle_and_timing_reach_the_arm() {
    let base = PlanConfig::default();
    let (r, plots) = run(
        "geometry",
        &[
            "--pitch",
            "-0.3",
            "--radius-mm",
            "25",
            "--centre-mm",
            "160",
            "0",
            "110",
            "--segment-time",
            "1.5",
        ],
    );
    let want = expected(&PlanConfig {
        pitch: -0.3,
        circle: Circle::in_x_plane(Vector3::new(0.160, 0.0, 0.110), 0.025),
        segment_time: 1.5,
        ..base
    });
    assert_commands(&r, &want, "pitch, circle, segment time");
    assert_eq!(r.commands.len(), 601, "4 segments of 1.5 s at 100 Hz");
    let s = settings(&r);
    assert_eq!(s["pitch_rad"].as_float(), Some(-0.3));
    assert_eq!(s["timing"]["segment_time_s"].as_float(), Some(1.5));
    assert!(svg(&plots, "tip_path").contains("R = 25 mm"));
    assert!(svg(&plots, "joints").contains("1.50 s per segment"));
}

#[test]
fn lead_and_tracking_shape_the_goals() {
    let d = tmp("lead");
    let rec = d.join("lead.mcap");
    ok(&[
        "circle",
        "--fast",
        "--lead-ms",
        "40",
        "--tracking-gain",
        "0",
        "--record",
        rec.to_str().unwrap(),
    ]);
    let r = read_recording(&rec);
    let cfg = PlanConfig {
        samples: 801,
        ..PlanConfig::default()
    };
    let p = Box::new(plan(&ArmModel::dtu(), &cfg).unwrap());
    let mut largest_lead = 0.0f64;
    for ((q, _), s) in r.commands.iter().zip(p.samples()) {
        // The goal leads the plan by 40 ms of its velocity (the follower's central
        // differences of the 100 Hz samples).
        let led = s.state.q + s.state.qd * 0.040;
        assert!((q - led).amax() < 2e-4, "{q} vs {led}");
        largest_lead = largest_lead.max((q - s.state.q).amax());
    }
    assert!(largest_lead > 1e-3, "{largest_lead}");
    assert_eq!(settings(&r)["tracking"]["lead_ms"].as_float(), Some(40.0));
    // The sag correction moves the goals away from the plan; its size is reported.
    let rec2 = d.join("gain.mcap");
    let out = ok(&[
        "circle",
        "--fast",
        "--lead-ms",
        "0",
        "--tracking-gain",
        "5",
        "--record",
        rec2.to_str().unwrap(),
    ]);
    assert!(out.contains("gain 5.0/s"), "{out}");
    let r2 = read_recording(&rec2);
    let off = r2
        .commands
        .iter()
        .zip(p.samples())
        .map(|((q, _), s)| (q - s.state.q).amax())
        .fold(0.0, f64::max);
    assert!(off > 1e-3 && off <= 0.2 + 1e-9, "{off}");
}

#[test]
fn a_task_file_sets_the_circle_and_flags_override_it() {
    let d = tmp("file");
    let file = d.join("circle.toml");
    std::fs::write(
        &file,
        "knots = 9\ninterpolant = \"task-spline\"\npayload_n = 2.0\n[tracking]\nlead_ms = 10.0\n",
    )
    .unwrap();
    let j: serde_json::Value = serde_json::from_str(&ok(&[
        "circle",
        "--no-run",
        "--json",
        "--task",
        file.to_str().unwrap(),
        "--samples",
        "50",
    ]))
    .unwrap();
    assert_eq!(j["task"]["knots"], 9);
    assert_eq!(j["task"]["samples"], 50);
    assert_eq!(j["task"]["tracking"]["lead_ms"], 10.0);
    assert_eq!(j["problems_6_7_8_10"]["knots"], 9);
    assert_eq!(j["problems_6_7_8_10"]["interpolant"], "task-spline");
    assert_eq!(j["problem3_8_9"]["payload_n"], 2.0);
    // Unknown and mistyped fields are refused, naming them.
    std::fs::write(&file, "knots = 9\nknot_speed = 3\n").unwrap();
    let e = fails(&["circle", "--no-run", "--task", file.to_str().unwrap()]);
    assert!(
        e.contains("knot_speed") && e.contains("unknown field"),
        "{e}"
    );
    // A bad value names its field and flag.
    let e = fails(&["circle", "--no-run", "--knots", "1"]);
    assert!(e.contains("knots (--knots)"), "{e}");
}

#[test]
fn a_move_on_a_slow_calibration_arrives_or_says_which_joint_lags() {
    let d = tmp("slow");
    let mut cal = arm_hw::arm::Calibration::course(arm_hw::Protocol::V1);
    for j in &mut cal.joints {
        j.max_speed = 0.2;
    }
    let cal_path = d.join("slow.toml");
    cal.save(&cal_path).unwrap();
    let cal_arg = cal_path.to_str().unwrap();
    // The move takes as long as the speed limit needs, and ends on the target.
    let out = ok(&[
        "move",
        "150",
        "0",
        "120",
        "--fast",
        "--calibration",
        cal_arg,
    ]);
    app::assert_tip_at(&out, [150.0, 0.0, 120.0]);
    // A move that ends off its target fails, naming the joint (the encoders' ticks are
    // 5 mrad apart: no reading is within a micro-radian of this target).
    let e = fails(&[
        "move",
        "150",
        "0",
        "120",
        "--fast",
        "--tolerance-rad",
        "1e-6",
    ]);
    assert!(e.contains("did not arrive") && e.contains("joint "), "{e}");
    let e = fails(&["home", "--fast", "--tolerance-rad", "0"]);
    assert!(e.contains("tolerance_rad (--tolerance-rad)"), "{e}");
}

#[test]
fn a_circle_through_the_table_is_refused_before_anything_moves() {
    let d = tmp("table");
    let rec = d.join("low.mcap");
    // Centre 1 mm above the table, radius 32 mm: the lowest point of the circle is 31 mm
    // under it.
    let e = fails(&[
        "circle",
        "--centre-mm",
        "150",
        "0",
        "1",
        "--fast",
        "--record",
        rec.to_str().unwrap(),
    ]);
    assert!(
        e.contains("the circle goes")
            && e.contains("below the table")
            && e.contains("nothing moved"),
        "{e}"
    );
    assert!(e.contains("the stylus tip"), "{e}");
    let below: f64 = e
        .split("goes ")
        .nth(1)
        .and_then(|t| t.split(" mm").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no depth in {e}"));
    assert!((below - 31.0).abs() < 1.0, "{below} mm: {e}");
    // Nothing was recorded: the refusal came before the first motion.
    assert!(!rec.exists());
    // The same circle high above the table runs.
    ok(&["circle", "--centre-mm", "150", "0", "100", "--fast"]);
}

/// `task show NAME` (issue 24): the file it prints is every default setting; read back
/// with `--task` it runs exactly as no file does, and a setting changed in it reaches
/// the run; an unknown task name is refused with the list.
#[test]
fn task_show_writes_a_file_that_runs_as_the_defaults() {
    let d = tmp("show");
    for name in ["circle", "probe", "trace", "rings"] {
        let text = ok(&["task", "show", name]);
        assert!(text.starts_with("# The "), "{name}: {text}");
        let file = d.join(format!("{name}.toml"));
        std::fs::write(&file, &text).unwrap();
        let with = ok(&[name, "--fast", "--json", "--task", file.to_str().unwrap()]);
        let without = ok(&[name, "--fast", "--json"]);
        fn strip(v: &mut serde_json::Value) {
            // Wall-clock figures differ from run to run.
            if let Some(o) = v.as_object_mut() {
                o.retain(|k, _| !k.starts_with("wall") && k != "run_time_s");
                o.values_mut().for_each(strip);
            } else if let Some(a) = v.as_array_mut() {
                a.iter_mut().for_each(strip);
            }
        }
        let strip = |s: &str| -> serde_json::Value {
            let mut v: serde_json::Value = serde_json::from_str(s).unwrap();
            strip(&mut v);
            v
        };
        assert!(
            strip(&with) == strip(&without),
            "{name}: --task with the shown file runs otherwise"
        );
    }
    let circle = ok(&["task", "show", "circle"]).replace("knots = 5", "knots = 9");
    let file = d.join("circle9.toml");
    std::fs::write(&file, circle).unwrap();
    let r: serde_json::Value = serde_json::from_str(&ok(&[
        "circle",
        "--fast",
        "--json",
        "--task",
        file.to_str().unwrap(),
    ]))
    .unwrap();
    assert!(r.to_string().contains("\"knots\":9"), "{r}");
    let e = fails(&["task", "show", "circel"]);
    assert!(e.contains("circle, probe, trace, rings"), "{e}");
}

/// A bad setting in a task file is named as the file's field, not as an option; the same
/// value given as an option names the option.
#[test]
fn a_bad_setting_in_a_task_file_names_the_file_and_its_field() {
    let d = tmp("file-field");
    let f = d.join("k1.toml");
    std::fs::write(&f, "knots = 1\n").unwrap();
    let e = fails(&["circle", "--fast", "--task", f.to_str().unwrap()]);
    assert!(
        e.contains("task file ") && e.contains("k1.toml: knots: must be"),
        "{e}"
    );
    assert!(!e.contains("--knots"), "{e}");
    let e = fails(&["circle", "--fast", "--knots", "1"]);
    assert!(e.contains("knots (--knots)"), "{e}");
    let p = d.join("p.toml");
    std::fs::write(&p, "candies = 0\n").unwrap();
    let e = fails(&["probe", "--fast", "--task", p.to_str().unwrap()]);
    assert!(e.contains("p.toml: candies: must be"), "{e}");
}
