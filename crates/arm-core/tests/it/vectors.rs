//! arm-core against the reference values in `shared/vectors/seed-problems.json`.

use arm_core::circle::{Circle, circle_configurations};
use arm_core::ik::Branch;
use arm_core::jacobian::{
    inverse_velocity, jacobian_camera, jacobian_stylus, static_torques_tip_force,
};
use arm_core::{ArmModel, Joints, forward};
use nalgebra::Vector3;

use crate::common::{assert_each_close, floats, joints, rows, vectors};

/// The assignment's circle, from the assignment's text (not from the crate).
fn assignment_circle() -> Circle {
    Circle {
        centre: Vector3::new(0.150, 0.0, 0.120),
        radius: 0.032,
        u: Vector3::new(0.0, 1.0, 0.0),
        v: Vector3::new(0.0, 0.0, 1.0),
    }
}

fn problem3() -> Vec<Joints> {
    let m = ArmModel::dtu();
    let mut qs = vec![Joints::zeros(); 37];
    circle_configurations(&m, &assignment_circle(), 0.0, Branch::FRONT_UP, &mut qs).unwrap();
    qs
}

#[test]
fn problem3_table1_matches_seed_to_4_decimals() {
    let v = vectors("seed-problems.json");
    let seed = rows(&v["problem3_table1_seed_4dp"]);
    assert_eq!(seed.len(), 37);
    for (j, (q, s)) in problem3().iter().zip(&seed).enumerate() {
        assert_each_close(q.as_slice(), s, 0.5e-4 + 1e-12, |i| {
            format!("row {j} q{} against the seed", i + 1)
        });
    }
}

#[test]
fn problem3_matches_precise_values() {
    let v = vectors("seed-problems.json");
    let precise = rows(&v["problem3_configurations"]);
    let targets = rows(&v["problem3_tip_targets_mm"]);
    let circle = assignment_circle();
    for (j, q) in problem3().iter().enumerate() {
        assert_each_close(q.as_slice(), &precise[j], 1e-9, |i| {
            format!("row {j} q{}", i + 1)
        });
        let p = circle.point(Circle::sample_angle(j, 37)) * 1000.0;
        assert_each_close(p.as_slice(), &targets[j], 1e-9, |i| {
            format!("target {j}[{i}]")
        });
    }
}

fn assert_mat_close(got: &[[f64; 4]], want: &[Vec<f64>], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len());
    for (r, (g, w)) in got.iter().zip(want).enumerate() {
        assert_each_close(g, w, tol, |c| format!("{what}[{r},{c}]"));
    }
}

fn mm_rows(j: &arm_core::Jacobian) -> Vec<[f64; 4]> {
    (0..6)
        .map(|r| {
            let s = if r < 3 { 1000.0 } else { 1.0 };
            [j[(r, 0)] * s, j[(r, 1)] * s, j[(r, 2)] * s, j[(r, 3)] * s]
        })
        .collect()
}

#[test]
fn problem4_jacobians_at_four_points() {
    let v = vectors("seed-problems.json");
    let m = ArmModel::dtu();
    let cam = rows(&v["problem4_camera_from_frame4_mm"]);
    assert!(
        (m.camera.translation.vector * 1000.0 - Vector3::new(cam[0][3], cam[1][3], cam[2][3]))
            .norm()
            < 1e-12
    );
    let cases = v["problem4"].as_object().unwrap();
    assert_eq!(cases.len(), 4);
    for (name, case) in cases {
        let k = forward(&m, &joints(&case["q"]));
        assert_mat_close(
            &mm_rows(&jacobian_stylus(&m, &k)),
            &rows(&case["jacobian_stylus"]),
            1e-9,
            &format!("stylus J at j={name}"),
        );
        assert_mat_close(
            &mm_rows(&jacobian_camera(&m, &k)),
            &rows(&case["jacobian_camera"]),
            1e-9,
            &format!("camera J at j={name}"),
        );
    }
}

#[test]
fn problem5_joint_velocities() {
    let v = vectors("seed-problems.json");
    let want = floats(&v["problem5_qdot_rad_s"]);
    let m = ArmModel::dtu();
    // phi = pi/2 is configuration 9 of the circle.
    let q = problem3()[9];
    let k = forward(&m, &q);
    let qd = inverse_velocity(&m, &k, &Vector3::new(0.0, -0.003, 0.0), 0.0).unwrap();
    assert_each_close(qd.as_slice(), &want, 1e-12, |i| format!("q{}'", i + 1));
}

#[test]
fn problem9_static_torques_at_phi0() {
    let v = vectors("seed-problems.json");
    let want = floats(&v["problem9_tau_Nmm_phi0"]);
    let m = ArmModel::dtu();
    let k = forward(&m, &problem3()[0]);
    let tau = static_torques_tip_force(&m, &k, &Vector3::new(0.0, 0.0, -1.0)) * 1000.0;
    assert_each_close(tau.as_slice(), &want, 1e-9, |i| format!("tau{}", i + 1));
}
