//! Dynamics (problem 10): against Pinocchio's values in `shared/vectors/dynamics.json`, and
//! the identities between the Lagrangian terms, RNEA and forward dynamics.

use arm_core::circle::{Circle, circle_configurations};
use arm_core::dynamics::{
    ArmState, MassMatrix, coriolis_matrix, forward_dynamics, gravity, inverse_dynamics,
    mass_matrix, mass_matrix_derivatives, rk4_step, simulate, total_energy,
};
use arm_core::ik::Branch;
use arm_core::{ArmModel, Error, Joints};
use nalgebra::{Matrix4, Vector3};
use rand::Rng;

use crate::alloc_free::count_allocs;
use crate::common::{assert_each_close, joints, rng, rows, vectors};

fn matrix(v: &serde_json::Value) -> Matrix4<f64> {
    let r = rows(v);
    assert_eq!(r.len(), 4);
    Matrix4::from_fn(|i, j| r[i][j])
}

/// Largest absolute entry, for relative tolerances.
fn scale(m: &[f64]) -> f64 {
    m.iter().fold(0.0_f64, |a, b| a.max(b.abs()))
}

fn assert_close(what: &str, got: &[f64], want: &[f64], rel: f64, floor: f64) {
    let tol = rel * scale(want).max(floor);
    assert_each_close(got, want, tol, |k| format!("{what}[{k}]"));
}

#[test]
fn matches_pinocchio_at_five_states() {
    let v = vectors("dynamics.json");
    let cases = v["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 5);
    let m = ArmModel::dtu();
    for (n, c) in cases.iter().enumerate() {
        let q = joints(&c["q"]);
        let qd = joints(&c["qd"]);
        let qdd = joints(&c["qdd"]);
        let d_ref = matrix(&c["D"]);
        let c_ref = matrix(&c["C"]);
        let g_ref = joints(&c["g"]);
        let tau_ref = joints(&c["tau"]);
        let w = |s: &str| format!("case {n} {s}");
        // D, C, g, tau are 1e-4 .. 1e-1 in size: tolerance 1e-10 relative to each one's
        // largest entry (a floor keeps the all-zero C of the resting case meaningful).
        assert_close(
            &w("D"),
            mass_matrix(&m, &q).as_slice(),
            d_ref.as_slice(),
            1e-10,
            1e-3,
        );
        assert_close(
            &w("C"),
            coriolis_matrix(&m, &q, &qd).as_slice(),
            c_ref.as_slice(),
            1e-10,
            1e-4,
        );
        assert_close(
            &w("g"),
            gravity(&m, &q).as_slice(),
            g_ref.as_slice(),
            1e-10,
            1e-2,
        );
        assert_close(
            &w("tau Lagrange"),
            lagrange(&m, &q, &qd, &qdd).as_slice(),
            tau_ref.as_slice(),
            1e-10,
            1e-2,
        );
        assert_close(
            &w("tau RNEA"),
            inverse_dynamics(&m, &q, &qd, &qdd).as_slice(),
            tau_ref.as_slice(),
            1e-10,
            1e-2,
        );
    }
}

/// The Lagrangian form of inverse dynamics, `D q'' + C q' + g`.
fn lagrange(m: &ArmModel, q: &Joints, qd: &Joints, qdd: &Joints) -> Joints {
    mass_matrix(m, q) * qdd + coriolis_matrix(m, q, qd) * qd + gravity(m, q)
}

/// `D' = sum_k dD/dq_k q'_k` by the chain rule.
fn mass_matrix_rate(m: &ArmModel, q: &Joints, qd: &Joints) -> MassMatrix {
    let dd = mass_matrix_derivatives(m, q);
    (0..4).fold(MassMatrix::zeros(), |acc, k| acc + dd[k] * qd[k])
}

/// The Christoffel sum over the whole derivative tensor `dd[i] = dD/dq_i`:
/// `c_kj = 1/2 sum_i (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) q'_i`.
fn christoffel_coriolis(dd: &[MassMatrix; 4], qd: &Joints) -> Matrix4<f64> {
    Matrix4::from_fn(|k, j| {
        0.5 * (0..4)
            .map(|i| (dd[i][(k, j)] + dd[j][(k, i)] - dd[k][(i, j)]) * qd[i])
            .sum::<f64>()
    })
}

/// `n` random states drawn from `seed`: positions inside the joint limits of `m`,
/// velocities and accelerations of a few rad/s.
fn random_states(
    m: &ArmModel,
    seed: u64,
    n: usize,
) -> impl Iterator<Item = (Joints, Joints, Joints)> {
    let limits = m.limits;
    let mut r = rng(seed);
    (0..n).map(move |_| {
        let q = Joints::from_fn(|i, _| r.random_range(limits[i].min..limits[i].max));
        let qd = Joints::from_fn(|_, _| r.random_range(-3.0..3.0));
        let qdd = Joints::from_fn(|_, _| r.random_range(-10.0..10.0));
        (q, qd, qdd)
    })
}

/// The step of the central differences, rad.
const H: f64 = 1e-6;

/// The derivative of `f` at `q` along `dir` (a joint velocity, or a unit joint) by
/// central differences.
fn along<T>(q: &Joints, dir: Joints, f: impl Fn(&Joints) -> T) -> T
where
    T: core::ops::Sub<Output = T> + core::ops::Div<f64, Output = T>,
{
    (f(&(q + dir * H)) - f(&(q - dir * H))) / (2.0 * H)
}

/// The partial derivative of `f` at `q` in joint `k`, by central differences.
fn partial<T>(q: &Joints, k: usize, f: impl Fn(&Joints) -> T) -> T
where
    T: core::ops::Sub<Output = T> + core::ops::Div<f64, Output = T>,
{
    let mut unit = Joints::zeros();
    unit[k] = 1.0;
    along(q, unit, f)
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let m = ArmModel::dtu();
    for (q, _, _) in random_states(&m, 101, 500) {
        let d = mass_matrix(&m, &q);
        assert_eq!(d, d.transpose(), "D must be exactly symmetric");
        let eig = d.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "D not positive definite at {q:?}: {eig:?}");
        assert!(d.cholesky().is_some());
    }
}

#[test]
fn mass_matrix_derivatives_match_central_differences() {
    let m = ArmModel::dtu();
    for (q, qd, _) in random_states(&m, 102, 200) {
        let dd = mass_matrix_derivatives(&m, &q);
        for (k, ddk) in dd.iter().enumerate() {
            let fd = partial(&q, k, |x| mass_matrix(&m, x));
            assert!(
                (ddk - fd).abs().max() < 1e-9 * (1.0 + fd.abs().max()) + 1e-12,
                "dD/dq{k} at {q:?}"
            );
        }
        // D' by the chain rule against a central difference along the motion.
        let rate = mass_matrix_rate(&m, &q, &qd);
        let fd = along(&q, qd, |x| mass_matrix(&m, x));
        assert!((rate - fd).abs().max() < 1e-10, "D' at {q:?}");
    }
}

#[test]
fn d_dot_minus_two_c_is_skew_symmetric() {
    let m = ArmModel::dtu();
    for (q, qd, _) in random_states(&m, 103, 500) {
        let n = mass_matrix_rate(&m, &q, &qd) - coriolis_matrix(&m, &q, &qd) * 2.0;
        let s = n + n.transpose();
        assert!(s.abs().max() < 1e-15, "D' - 2C not skew at {q:?}: {s}");
        // and not trivially so: the matrix itself is far from zero
        assert!(n.abs().max() > 1e-6);
    }
}

#[test]
fn inverse_dynamics_at_rest_is_gravity() {
    let m = ArmModel::dtu();
    for (q, _, _) in random_states(&m, 104, 300) {
        let g = gravity(&m, &q);
        let z = Joints::zeros();
        assert!((lagrange(&m, &q, &z, &z) - g).abs().max() <= 1e-16);
        let rnea = inverse_dynamics(&m, &q, &z, &z);
        assert!((rnea - g).abs().max() <= 1e-12 * g.abs().max().max(1e-3));
    }
}

#[test]
fn gravity_is_the_gradient_of_the_potential_energy() {
    let m = ArmModel::dtu();
    let at_rest = Joints::zeros();
    for (q, _, _) in random_states(&m, 105, 100) {
        let g = gravity(&m, &q);
        for k in 0..4 {
            let fd = partial(&q, k, |x| total_energy(&m, x, &at_rest));
            assert!((g[k] - fd).abs() < 1e-9, "g[{k}] {} vs dP/dq {fd}", g[k]);
        }
    }
}

#[test]
fn rnea_equals_lagrangian_to_1e12_relative() {
    let m = ArmModel::dtu();
    // also without gravity, where only the inertial and velocity terms remain
    let weightless = ArmModel {
        gravity: Vector3::zeros(),
        ..m
    };
    let mut worst = 0.0_f64;
    for (q, qd, qdd) in random_states(&m, 106, 1000) {
        for m in [&m, &weightless] {
            let lag = lagrange(m, &q, &qd, &qdd);
            let rec = inverse_dynamics(m, &q, &qd, &qdd);
            worst = worst.max((lag - rec).abs().max() / lag.abs().max());
        }
    }
    assert!(worst <= 1e-12, "worst relative difference {worst:e}");
}

#[test]
fn forward_dynamics_inverts_inverse_dynamics() {
    let m = ArmModel::dtu();
    for (q, qd, qdd) in random_states(&m, 107, 500) {
        let tau = inverse_dynamics(&m, &q, &qd, &qdd);
        let back = forward_dynamics(&m, &q, &qd, &tau).unwrap();
        assert!(
            (back - qdd).abs().max() < 1e-9 * qdd.abs().max(),
            "{back:?} vs {qdd:?}"
        );
    }
}

/// Largest |E(t) - E(0)| / |E(0)| over `seconds` of free motion (tau = 0, gravity on).
fn energy_drift(m: &ArmModel, s0: ArmState, dt: f64, seconds: f64) -> (f64, ArmState) {
    let e0 = total_energy(m, &s0.q, &s0.qd);
    let mut s = s0;
    let mut worst = 0.0_f64;
    for _ in 0..(seconds / dt).round() as usize {
        s = rk4_step(m, &s, &Joints::zeros(), dt).unwrap();
        worst = worst.max((total_energy(m, &s.q, &s.qd) - e0).abs());
    }
    (worst / e0.abs(), s)
}

#[test]
fn free_motion_conserves_energy_with_rk4() {
    let m = ArmModel::dtu();
    // A swing about the hanging posture with the base turning: drift <= 1e-6 over 2 s
    // with 1 ms steps.
    for (amp, w1) in [(0.3, 0.3), (0.5, -0.5), (0.7, 1.0)] {
        let s0 = ArmState {
            q: Joints::new(0.2, -core::f64::consts::FRAC_PI_2 + amp, -0.4, 0.3),
            qd: Joints::new(w1, 0.0, 1.0, -1.0),
        };
        let (drift, s) = energy_drift(&m, s0, 1e-3, 2.0);
        assert!(
            drift <= 1e-6,
            "energy drift {drift:e} over 2 s (amplitude {amp})"
        );
        assert!((s.q - s0.q).abs().max() > 0.1, "the arm did not move");
    }
    // Released from rest anywhere inside the limits the arm falls through its whole
    // range and whips the light wrist to ~100 rad/s: RK4's fourth order shows as a
    // 16-fold smaller drift at half the step.
    for (q, _, _) in random_states(&m, 108, 3) {
        let s0 = ArmState {
            q,
            qd: Joints::zeros(),
        };
        let (coarse, _) = energy_drift(&m, s0, 1e-3, 2.0);
        let (fine, _) = energy_drift(&m, s0, 5e-4, 2.0);
        assert!(coarse <= 5e-6, "1 ms drift {coarse:e}");
        assert!(fine <= 1e-6, "0.5 ms drift {fine:e}");
        assert!(coarse / fine > 8.0, "RK4 order: {coarse:e} / {fine:e}");
    }
}

#[test]
fn simulate_falls_under_gravity() {
    let m = ArmModel::dtu();
    // Stretched out horizontally, released: the shoulder must swing down (q2 decreases).
    let s0 = ArmState {
        q: Joints::new(0.0, 0.5, 0.0, 0.0),
        qd: Joints::zeros(),
    };
    let s = simulate(&m, &s0, 1e-3, 50, |_, _| Joints::zeros()).unwrap();
    assert!(s.q[1] < 0.5 - 1e-3, "q2 {}", s.q[1]);
    // Holding the gravity torque keeps it still.
    let held = simulate(&m, &s0, 1e-3, 50, |_, st| gravity(&m, &st.q)).unwrap();
    assert!((held.q - s0.q).abs().max() < 1e-9);
}

/// Problem 10's sanity check: the report's expected gravity torques on joints 2 and 3.
#[test]
fn gravity_along_the_circle_is_about_a_tenth_of_a_newton_metre() {
    let m = ArmModel::dtu();
    let circle = Circle {
        centre: Vector3::new(0.150, 0.0, 0.120),
        radius: 0.032,
        u: Vector3::new(0.0, 1.0, 0.0),
        v: Vector3::new(0.0, 0.0, 1.0),
    };
    let mut qs = vec![Joints::zeros(); 37];
    circle_configurations(&m, &circle, 0.0, Branch::FRONT_UP, &mut qs).unwrap();
    for q in &qs {
        let g = gravity(&m, q);
        // ARM.md says "about 0.09-0.12 N m"; with its data (the same as Pinocchio's) joint
        // 2 reaches 0.1202 and joint 3 dips to 0.081 N m, hence the bounds' slack.
        for j in [1, 2] {
            assert!(
                (0.08..=0.125).contains(&g[j]),
                "joint {} gravity {} N m at {q:?}",
                j + 1,
                g[j]
            );
        }
    }
}

#[test]
fn inertia_scale_i0_changes_only_the_rotational_part() {
    let q = Joints::new(0.3, 1.2, -1.0, 0.4);
    let a = ArmModel::dtu_with_i0(0.0);
    let b = ArmModel::dtu_with_i0(1e-4);
    let da = mass_matrix(&a, &q);
    let db = mass_matrix(&b, &q);
    assert!((db - da).abs().max() > 1e-5);
    assert_eq!(gravity(&a, &q), gravity(&b, &q));
}

#[test]
fn bad_inputs_are_errors() {
    let m = ArmModel::dtu();
    let q = Joints::new(0.1, 1.0, -1.0, 0.2);
    let z = Joints::zeros();
    let nan = Joints::new(f64::NAN, 0.0, 0.0, 0.0);
    assert!(matches!(
        forward_dynamics(&m, &nan, &z, &z),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        forward_dynamics(&m, &q, &nan, &z),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        forward_dynamics(&m, &q, &z, &nan),
        Err(Error::NonFinite { .. })
    ));
    let s = ArmState { q, qd: z };
    assert!(matches!(
        rk4_step(&m, &s, &z, 0.0),
        Err(Error::InvalidInput { .. })
    ));
    assert!(matches!(
        rk4_step(&m, &s, &z, f64::NAN),
        Err(Error::NonFinite { .. })
    ));
    // A massless arm has a singular mass matrix: an error, not NaN accelerations.
    let mut massless = m;
    for l in &mut massless.links {
        l.mass = 0.0;
        l.inertia = nalgebra::Matrix3::zeros();
    }
    assert!(matches!(
        forward_dynamics(&massless, &q, &z, &z),
        Err(Error::Numerical { .. })
    ));
}

#[test]
fn dynamics_do_not_allocate() {
    let m = ArmModel::dtu();
    let q = Joints::new(0.1, 1.0, -1.0, 0.2);
    let qd = Joints::new(0.5, -0.3, 0.2, 1.0);
    let n = count_allocs(|| {
        let d = mass_matrix(&m, &q);
        let c = coriolis_matrix(&m, &q, &qd);
        let g = gravity(&m, &q);
        let tau = inverse_dynamics(&m, &q, &qd, &qd);
        let a = forward_dynamics(&m, &q, &qd, &tau).unwrap();
        let s = rk4_step(&m, &ArmState { q, qd }, &tau, 1e-3).unwrap();
        std::hint::black_box((d, c, g, a, s));
    });
    assert_eq!(n, 0);
}

#[test]
fn contracted_coriolis_equals_the_christoffel_sum_over_the_tensor() {
    let m = ArmModel::dtu();
    for (q, qd, _) in random_states(&m, 109, 500) {
        let fast = coriolis_matrix(&m, &q, &qd);
        let full = christoffel_coriolis(&mass_matrix_derivatives(&m, &q), &qd);
        let tol = 1e-13 * full.abs().max();
        assert!((fast - full).abs().max() <= tol, "{fast} vs {full}");
    }
}
