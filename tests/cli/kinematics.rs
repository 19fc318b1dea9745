//! `arm-cli circle`, `fk`, `ik`, `jacobian` from the outside.

use crate::{arm_cli, arm_cli_json, vectors};

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("number")
}

#[test]
fn circle_json_has_the_37_configurations_of_problem_3() {
    let v = arm_cli_json(&["circle", "--json", "--no-run"]);
    assert!(v["run"].is_null(), "--no-run must not run the arm");
    let rows = v["problem3_8_9"]["rows"].as_array().expect("rows");
    let reference = vectors("seed-problems.json");
    let want = reference["problem3_configurations"].as_array().unwrap();
    assert_eq!(rows.len(), 37);
    for (j, (row, w)) in rows.iter().zip(want).enumerate() {
        for i in 0..4 {
            assert!(
                (f(&row["q"][i]) - f(&w[i])).abs() < 1e-9,
                "row {j} q{}",
                i + 1
            );
        }
        assert!(f(&row["tip_error_mm"]) < 1e-9);
    }
    let tau0 = &rows[0]["static_torque_nmm"];
    let want_tau = &reference["problem9_tau_Nmm_phi0"];
    for i in 0..4 {
        assert!((f(&tau0[i]) - f(&want_tau[i])).abs() < 1e-9);
    }
}

#[test]
fn circle_json_carries_the_run_on_the_simulated_arm() {
    let v = arm_cli_json(&["circle", "--json", "--fast"]);
    let run = &v["run"];
    assert_eq!(run["target"], "simulated");
    assert!(run["cycles"].as_u64().expect("cycles") > 100);
    assert_eq!(run["cycles"], run["planned_cycles"]);
    // The tip follows the plan to within a few millimetres on the simulated servos.
    let err = f(&run["max_tip_error_mm"]);
    assert!(err > 0.0 && err < 10.0, "{err}");
}

#[test]
fn circle_table_is_printed_for_people() {
    let out = arm_cli(&["circle", "--no-run"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Problem 3"));
    // Row 9 of Table 1 to the report's four decimals.
    assert!(
        text.contains("1.4904") && text.contains("-1.3903"),
        "{text}"
    );
}

#[test]
fn fk_of_the_drawn_pose_in_degrees() {
    let v = arm_cli_json(&["fk", "0", "90", "0", "0", "--deg", "--json"]);
    // Pointing straight up: 50 + 93 + 93 + 50 mm above the table.
    let t = &v["t40_mm"];
    assert!(f(&t[0][3]).abs() < 1e-9 && f(&t[1][3]).abs() < 1e-9);
    assert!((f(&t[2][3]) - 286.0).abs() < 1e-9);
    // The camera: 15 mm back along the stylus and 45 mm along y4 (= -x0 here).
    let c = &v["t50_mm"];
    assert!((f(&c[0][3]) + 45.0).abs() < 1e-9 && (f(&c[2][3]) - 271.0).abs() < 1e-9);
}

#[test]
fn ik_lists_branches_and_hits_the_target() {
    let v = arm_cli_json(&["ik", "150", "32", "120", "--json"]);
    let rows = v.as_array().expect("solutions");
    assert!(!rows.is_empty());
    let want = &vectors("seed-problems.json")["problem3_configurations"][0];
    let up = rows
        .iter()
        .find(|r| r["base"] == "front" && r["elbow"] == "up")
        .expect("front elbow-up branch");
    for i in 0..4 {
        assert!((f(&up["q"][i]) - f(&want[i])).abs() < 1e-9);
    }
    assert!(rows.iter().all(|r| f(&r["tip_error_mm"]) < 1e-9));
}

#[test]
fn bad_input_gives_one_line_and_a_failure_code() {
    for args in [
        &["ik", "500", "0", "120"][..],
        &["ik", "150", "0", "120", "--pitch", "nan"][..],
        &["fk", "0", "inf", "0", "0"][..],
    ] {
        let out = arm_cli(args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = arm_cli(&["ik", "500", "0", "120"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unreachable"));
    let out = arm_cli(&["fk", "0", "abc", "0", "0"]);
    assert!(!out.status.success());
}

#[test]
fn jacobian_matches_problem_4() {
    let reference = vectors("seed-problems.json");
    let case = &reference["problem4"]["0"];
    let q: Vec<String> = (0..4).map(|i| f(&case["q"][i]).to_string()).collect();
    for (flag, key) in [
        (None, "jacobian_stylus"),
        (Some("--camera"), "jacobian_camera"),
    ] {
        let mut args = vec!["jacobian", &q[0], &q[1], &q[2], &q[3], "--json"];
        args.extend(flag);
        let v = arm_cli_json(&args);
        for r in 0..6 {
            for c in 0..4 {
                let got = f(&v["jacobian"][r][c]);
                let want = f(&case[key][r][c]);
                assert!((got - want).abs() < 1e-9, "{key}[{r},{c}] {got} vs {want}");
            }
        }
    }
}

#[test]
fn the_lead_and_sag_correction_keep_the_tip_on_the_plan() {
    let with = arm_cli_json(&["circle", "--json", "--fast"]);
    let without = arm_cli_json(&[
        "circle",
        "--json",
        "--fast",
        "--lead-ms",
        "0",
        "--tracking-gain",
        "0",
    ]);
    let (a, b) = (&with["run"], &without["run"]);
    assert_eq!(f(&a["lead_ms"]), 25.0);
    assert_eq!(f(&b["tracking_gain"]), 0.0);
    // The simulated AX-12A servos lag and sag: several mm without the correction, about
    // one tick of their encoders (0.29 deg, ~0.8 mm at the tip) with it.
    let (max_a, max_b) = (f(&a["max_tip_error_mm"]), f(&b["max_tip_error_mm"]));
    let (rms_a, rms_b) = (f(&a["rms_tip_error_mm"]), f(&b["rms_tip_error_mm"]));
    assert!(
        max_b > 3.0 && rms_b > 2.0,
        "uncorrected {max_b} / {rms_b} mm"
    );
    assert!(max_a < 1.5 && rms_a < 0.6, "corrected {max_a} / {rms_a} mm");
    assert!(f(&a["final_correction_rad"]) > 1e-3);
    for bad in [
        ["--lead-ms", "-1"],
        ["--tracking-gain", "NaN"],
        ["--tracking-gain", "100"],
    ] {
        let out = arm_cli(&["circle", "--fast", bad[0], bad[1]]);
        assert!(!out.status.success(), "{bad:?}");
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(e.contains(bad[0]), "{e}");
    }
}

#[test]
fn an_angle_over_a_full_turn_without_deg_gets_a_hint() {
    let out = arm_cli(&["fk", "0", "90", "0", "0"]);
    assert!(out.status.success(), "fk at 90 rad is still a pose");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("q2 is 90 rad") && err.contains("--deg"),
        "{err}"
    );

    let out = arm_cli(&["fk", "0", "90", "0", "0", "--deg"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).is_empty());

    let out = arm_cli(&["ik", "150", "0", "120", "--pitch", "90"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--pitch is 90 rad") && err.contains("--deg"),
        "{err}"
    );
    let out = arm_cli(&["ik", "150", "0", "120", "--pitch", "0.5"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("note:"));
}
