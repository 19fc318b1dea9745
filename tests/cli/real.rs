//! The real arm's bring-up commands on the simulated servos: setup, doctor, clear-alarms,
//! arms, ports, calibrate check.

use std::path::PathBuf;
use std::process::Output;

fn run_env(args: &[&str], config: &PathBuf) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(args)
        .env("XDG_CONFIG_HOME", config)
        .env_remove("ARM_PORT")
        .output()
        .expect("arm-cli runs")
}

fn config_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("armkit-real-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn setup_brings_four_factory_fresh_servos_into_the_arm() {
    let cfg = config_dir("setup");
    let o = run_env(&["setup", "--sim", "--yes", "--arm", "lab-3"], &cfg);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("made the arm profile"), "{t}");
    for j in 1..=4 {
        assert!(t.contains(&format!("joint {j}: found AX-12A")), "{t}");
    }
    assert!(t.contains("write ID = 4 (now 1)"), "{t}");
    assert!(t.contains("fit the horn"), "{t}");
    // The profile is listed.
    let o = run_env(&["arms"], &cfg);
    let t = text(&o);
    assert!(
        o.status.success() && t.contains("lab-3") && t.contains("[1, 2, 3, 4]"),
        "{t}"
    );
    // A dry run on fresh servos writes nothing and says what it would.
    let o = run_env(&["setup", "--sim", "--dry-run", "--joint", "2"], &cfg);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("write ID = 2 (now 1) to EEPROM? no"), "{t}");
    assert!(t.contains("0 EEPROM write(s) in all"), "{t}");
    assert!(
        t.contains("declined: those cells still differ") && !t.contains("nothing differed"),
        "{t}"
    );
}

#[test]
fn doctor_passes_a_healthy_arm_and_names_injected_faults() {
    let cfg = config_dir("doctor");
    let o = run_env(&["doctor", "--sim"], &cfg);
    let t = text(&o);
    // The simulated course arm has the factory's return delay (500 us): a warning only.
    assert!(o.status.success(), "{t}");
    assert!(t.contains("1000 pings: 0 failed"), "{t}");
    assert!(t.contains("0 problem(s)"), "{t}");
    let o = run_env(&["doctor", "--sim", "--latency-timer-ms", "16"], &cfg);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("PROBLEM") && t.contains("latency timer"), "{t}");
    let o = run_env(&["doctor", "--sim", "--supply-v", "8"], &cfg);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("8.0 V, outside"), "{t}");
    let o = run_env(&["clear-alarms", "--sim"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn calibrate_check_catches_a_flipped_joint() {
    let cfg = config_dir("check");
    let o = run_env(&["calibrate", "check", "--sim"], &cfg);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert_eq!(t.matches("direction right").count(), 4, "{t}");
    let o = run_env(&["calibrate", "check", "--sim", "--flip-joint", "3"], &cfg);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("joint 3: the direction is wrong"), "{t}");
    assert!(!t.contains("joint 2: the direction is wrong"), "{t}");
}

#[test]
fn ports_and_profiles_say_what_to_do() {
    let cfg = config_dir("ports");
    let o = run_env(&["arms"], &cfg);
    assert!(text(&o).contains("arms --new"), "{}", text(&o));
    let o = run_env(&["arms", "--new", "bad name"], &cfg);
    assert!(
        !o.status.success() && text(&o).contains("letters, digits"),
        "{}",
        text(&o)
    );
    let o = run_env(&["doctor", "--arm", "nope"], &cfg);
    assert!(
        !o.status.success() && text(&o).contains("arm-cli arms"),
        "{}",
        text(&o)
    );
    let o = run_env(&["ports"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn a_servo_heating_during_circle_stops_the_run_naming_it() {
    let cfg = config_dir("heat");
    let o = run_env(
        &["circle", "--fast", "--heat-servo", "3", "--heat-rate", "5"],
        &cfg,
    );
    let t = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("servo ID 3") && t.contains("deg C"), "{t}");
    assert!(t.contains("takes no goal"), "{t}");
    // The same run without the fault completes.
    let o = run_env(
        &["circle", "--fast", "--realistic", "--latency-timer-ms", "1"],
        &cfg,
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn a_circle_that_falls_behind_its_rate_warns_and_names_the_latency_timer() {
    let cfg = config_dir("rate");
    let o = run_env(&["circle", "--fast", "--latency-timer-ms", "16"], &cfg);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("WARNING: the run fell behind its rate") && t.contains("--fix-latency"),
        "{t}"
    );
    let o = run_env(&["circle", "--fast"], &cfg);
    let t = text(&o);
    assert!(o.status.success() && !t.contains("fell behind"), "{t}");
}

/// Per `/servo_health` message: its stamp (ns) and, per status, (name, level,
/// temperature deg C, voltage V).
type Health = Vec<(u64, Vec<(String, u8, f64, f64)>)>;

fn servo_health(path: &std::path::Path) -> Health {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP") {
        let m = m.expect("message");
        if m.channel.topic != "/servo_health" {
            continue;
        }
        let schema = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.name, "diagnostic_msgs/msg/DiagnosticArray");
        let a: arm::record::msgs::DiagnosticArray =
            cdr::deserialize(&m.data).expect("DiagnosticArray");
        let value = |s: &arm::record::msgs::DiagnosticStatus, key: &str| {
            s.values
                .iter()
                .find(|kv| kv.key == key)
                .and_then(|kv| kv.value.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        let statuses = a
            .status
            .iter()
            .map(|s| {
                (
                    s.name.clone(),
                    s.level,
                    value(s, "temperature_c"),
                    value(s, "voltage_v"),
                )
            })
            .collect();
        out.push((m.log_time, statuses));
    }
    out
}

#[test]
fn a_recorded_run_carries_the_servos_temperatures_and_voltages() {
    let cfg = config_dir("health");
    std::fs::create_dir_all(&cfg).expect("temp dir");
    let cold = cfg.join("cold.mcap");
    let hot = cfg.join("hot.mcap");
    for (path, extra) in [
        (&cold, &[][..]),
        (&hot, &["--heat-servo", "3", "--heat-rate", "2"][..]),
    ] {
        let mut args = vec!["circle", "--fast", "--record", path.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = run_env(&args, &cfg);
        assert!(o.status.success(), "{}", text(&o));
    }
    let cold = servo_health(&cold);
    // An 8 s circle, health about once a second.
    assert!(
        (7..=12).contains(&cold.len()),
        "{} health messages",
        cold.len()
    );
    for w in cold.windows(2) {
        let dt = (w[1].0 - w[0].0) as f64 / 1e9;
        assert!((0.9..1.2).contains(&dt), "health {dt} s apart");
    }
    for (_, s) in &cold {
        let names: Vec<&str> = s.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(names, ["joint1", "joint2", "joint3", "joint4"]);
        for (n, level, t, v) in s {
            // Room temperature and the 12 V supply.
            assert!((20.0..45.0).contains(t), "{n}: {t} deg C");
            assert!((11.0..=12.5).contains(v), "{n}: {v} V");
            assert_eq!(*level, 0, "{n}");
        }
    }
    // Servo 3 warms by 2 deg C a second; the others stay as cold as before.
    let hot = servo_health(&hot);
    let (first, last) = (&hot[0].1, &hot[hot.len() - 1].1);
    let span_s = (hot[hot.len() - 1].0 - hot[0].0) as f64 / 1e9;
    assert!(span_s > 6.0, "{span_s}");
    let rise = last[2].2 - first[2].2;
    assert!(
        (rise - 2.0 * span_s).abs() < 3.0,
        "joint 3 rose {rise} deg C in {span_s} s"
    );
    assert!((last[0].2 - first[0].2).abs() < 3.0, "{last:?}");
}
