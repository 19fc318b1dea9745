//! Trajectories (problems 6 and 7): quintic boundary conditions, problem 6 against the
//! seed's segments A and D, B and C rebuilt right, splines, capacities and bad input.

use arm_core::circle::Circle;
use arm_core::ik::{Branch, TipTarget};
use arm_core::jacobian::jacobian_stylus;
use arm_core::trajectory::{
    CubicSpline, JointState, Quintic, QuinticTrajectory, SplineEnds, State, TipKnot,
    inverse_acceleration, joint_knots,
};
use arm_core::{ArmModel, Error, Joints, forward};
use nalgebra::{SVector, Vector3};
use rand::Rng;

use crate::alloc_free::count_allocs;
use crate::common::{assert_each_close, rng, rows, vectors};

fn random_state(r: &mut impl Rng) -> JointState {
    State {
        q: Joints::from_fn(|_, _| r.random_range(-2.0..2.0)),
        qd: Joints::from_fn(|_, _| r.random_range(-1.0..1.0)),
        qdd: Joints::from_fn(|_, _| r.random_range(-3.0..3.0)),
    }
}

/// A random configuration with the elbow bent (q3 in -2 .. `q3_max` rad, `q3_max` < 0),
/// away from the straight-elbow singularity.
fn bent_elbow(r: &mut impl Rng, q3_max: f64) -> Joints {
    Joints::new(
        r.random_range(-1.0..1.0),
        r.random_range(0.8..2.0),
        r.random_range(-2.0..q3_max),
        r.random_range(-1.0..1.0),
    )
}

fn close(a: &Joints, b: &Joints, tol: f64) -> bool {
    (a - b).abs().max() <= tol
}

#[test]
fn quintic_boundary_conditions_hold() {
    let mut r = rng(201);
    for _ in 0..1000 {
        let (a, b) = (random_state(&mut r), random_state(&mut r));
        let t = r.random_range(0.1..5.0);
        let seg = Quintic::new(&a, &b, t).unwrap();
        let (s0, s1) = (seg.eval(0.0), seg.eval(t));
        // t = 0 is exact by construction; at t = T only rounding remains.
        assert_eq!((s0.q, s0.qd, s0.qdd), (a.q, a.qd, a.qdd));
        assert!(close(&s1.q, &b.q, 1e-12), "q(T) {:?} vs {:?}", s1.q, b.q);
        assert!(close(&s1.qd, &b.qd, 1e-12));
        assert!(close(&s1.qdd, &b.qdd, 1e-11));
        // velocity is the derivative of position
        let h = 1e-6;
        let tm = t * 0.37;
        let fd = (seg.eval(tm + h).q - seg.eval(tm - h).q) / (2.0 * h);
        assert!(close(&fd, &seg.eval(tm).qd, 1e-7));
    }
}

/// The assignment's circle and problem 6's knots, written out from the assignment.
fn problem6_knots() -> [TipKnot; 5] {
    let c = Vector3::new(0.150, 0.0, 0.120);
    let r = 0.032;
    let v = 0.027; // 27 mm/s
    let p = |y: f64, z: f64| TipTarget::new(c.x, c.y + y, c.z + z, 0.0);
    let k = |target, velocity| TipKnot {
        target,
        velocity,
        pitch_rate: 0.0,
    };
    [
        k(p(r, 0.0), Vector3::zeros()),
        k(p(0.0, r), Vector3::new(0.0, -v, 0.0)),
        k(p(-r, 0.0), Vector3::new(0.0, 0.0, -v)),
        k(p(0.0, -r), Vector3::new(0.0, v, 0.0)),
        k(p(r, 0.0), Vector3::zeros()),
    ]
}

fn problem6() -> ([JointState; 5], QuinticTrajectory<4>) {
    let m = ArmModel::dtu();
    let mut knots = [State::rest(Joints::zeros()); 5];
    joint_knots(&m, &problem6_knots(), Branch::FRONT_UP, &mut knots).unwrap();
    let traj = QuinticTrajectory::<4>::through(&knots, 2.0).unwrap();
    (knots, traj)
}

#[test]
fn problem6_segments_a_and_d_equal_the_seed() {
    let v = vectors("seed-problems.json");
    let segs = &v["problem6_segments_coefficients_c0_to_c5_per_joint"];
    let (_, traj) = problem6();
    assert_eq!(traj.segments().len(), 4);
    for (name, index) in [("A", 0), ("D", 3)] {
        let want = rows(&segs[name]);
        assert_eq!(want.len(), 4);
        for (joint, w) in want.iter().enumerate() {
            let got = traj.segments()[index].coefficients(joint);
            assert_each_close(&got, w, 1e-9, |k| {
                format!("segment {name} joint {} c{k} against the seed", joint + 1)
            });
        }
    }
    // the report's printed form of A, joint 1: -0.0056592 t^5 + 0.039546 t^4 - 0.082728 t^3 + 0.21018
    let a1 = traj.segments()[0].coefficients(0);
    assert!((a1[5] + 0.0056592).abs() < 5e-8 && (a1[4] - 0.039546).abs() < 5e-7);
    assert!((a1[3] + 0.082728).abs() < 5e-7 && (a1[0] - 0.21018).abs() < 5e-6);
}

#[test]
fn problem6_segments_b_and_c_keep_the_stylus_horizontal() {
    let m = ArmModel::dtu();
    let (knots, traj) = problem6();
    let knots_spec = problem6_knots();
    for (k, (state, spec)) in knots.iter().zip(&knots_spec).enumerate() {
        // the seed's error: at knot 18 its rates did not keep q2' + q3' + q4' = 0
        let pitch_rate = state.qd[1] + state.qd[2] + state.qd[3];
        assert!(
            pitch_rate.abs() < 1e-12,
            "knot {k}: pitch rate {pitch_rate}"
        );
        // the joint rates give the specified tip velocity
        let j = jacobian_stylus(&m, &forward(&m, &state.q));
        let v = j.fixed_view::<3, 4>(0, 0) * state.qd;
        assert!(
            (v - spec.velocity).norm() < 1e-12,
            "knot {k}: tip velocity {v:?}"
        );
        assert_eq!(state.qdd, Joints::zeros());
    }
    // consecutive segments meet in position, velocity and acceleration at the knots
    let segs = traj.segments();
    for k in 0..3 {
        let end = segs[k].eval(2.0);
        let start = segs[k + 1].eval(0.0);
        assert!(close(&end.q, &start.q, 1e-12) && close(&end.qd, &start.qd, 1e-12));
        assert!(close(&end.qdd, &Joints::zeros(), 1e-11));
        assert!(close(&start.q, &knots[k + 1].q, 0.0));
    }
    // B ends at knot 18 with the tip at the circle's far side, moving down
    let tip = forward(&m, &segs[1].eval(2.0).q).tip().translation.vector;
    assert!((tip - Vector3::new(0.150, -0.032, 0.120)).norm() < 1e-12);
}

#[test]
fn trajectory_sampling_spans_the_segments() {
    let (knots, traj) = problem6();
    assert_eq!(traj.duration(), 8.0);
    for (k, knot) in knots.iter().enumerate() {
        let s = traj.sample(2.0 * k as f64).unwrap();
        assert!(
            close(&s.q, &knot.q, 1e-12) && close(&s.qd, &knot.qd, 1e-12),
            "knot {k}"
        );
    }
    assert!(matches!(traj.sample(-0.1), Err(Error::InvalidInput { .. })));
    assert!(matches!(traj.sample(8.1), Err(Error::InvalidInput { .. })));
    assert!(matches!(
        traj.sample(f64::NAN),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn cubic_spline_is_c2_and_meets_its_ends() {
    let mut r = rng(202);
    let pts: Vec<Joints> = (0..9)
        .map(|_| Joints::from_fn(|_, _| r.random_range(-1.0..1.0)))
        .collect();
    let v0 = Joints::new(0.1, -0.2, 0.3, 0.0);
    let v1 = Joints::new(-0.5, 0.0, 0.2, 0.1);
    let h = 0.5;
    let sp =
        CubicSpline::<16>::through(&pts, h, SplineEnds::Clamped { start: v0, end: v1 }).unwrap();
    assert_eq!(sp.len(), 9);
    assert!((sp.duration() - 4.0).abs() < 1e-15);
    assert!(close(&sp.eval(0.0).qd, &v0, 1e-12));
    assert!(close(&sp.eval(4.0).qd, &v1, 1e-12));
    let e = 1e-9;
    for (k, p) in pts.iter().enumerate() {
        let t = k as f64 * h;
        assert!(close(&sp.eval(t).q, p, 1e-12), "passes through point {k}");
        if k > 0 && k < pts.len() - 1 {
            let (a, b) = (sp.eval(t - e), sp.eval(t + e));
            assert!(
                close(&a.q, &b.q, 1e-8) && close(&a.qd, &b.qd, 1e-7) && close(&a.qdd, &b.qdd, 1e-6)
            );
        }
    }
    let nat = CubicSpline::<16>::through(&pts, h, SplineEnds::Natural).unwrap();
    assert!(close(&nat.eval(0.0).qdd, &Joints::zeros(), 1e-12));
    assert!(close(&nat.eval(4.0).qdd, &Joints::zeros(), 1e-12));
    // a spline through points of a cubic with matching end slopes is that cubic
    let f = |t: f64| SVector::<f64, 1>::new(t * t * t - 2.0 * t);
    let df = |t: f64| SVector::<f64, 1>::new(3.0 * t * t - 2.0);
    let cub: Vec<_> = (0..6).map(|k| f(k as f64 * 0.3)).collect();
    let s1 = CubicSpline::<8, 1>::through(
        &cub,
        0.3,
        SplineEnds::Clamped {
            start: df(0.0),
            end: df(1.5),
        },
    )
    .unwrap();
    for t in [0.05, 0.4, 0.77, 1.2, 1.49] {
        assert!((s1.eval(t).q[0] - f(t)[0]).abs() < 1e-12, "t {t}");
    }
}

#[test]
fn capacities_and_bad_inputs_are_clear_errors() {
    let (knots, _) = problem6();
    assert_eq!(
        QuinticTrajectory::<2>::through(&knots, 2.0).unwrap_err(),
        Error::Capacity {
            needed: 4,
            capacity: 2
        }
    );
    let pts: Vec<Joints> = knots.iter().map(|k| k.q).collect();
    assert_eq!(
        CubicSpline::<3>::through(&pts, 1.0, SplineEnds::Natural).unwrap_err(),
        Error::Capacity {
            needed: 5,
            capacity: 3
        }
    );
    let m = ArmModel::dtu();
    let mut short = [State::rest(Joints::zeros()); 3];
    assert_eq!(
        joint_knots(&m, &problem6_knots(), Branch::FRONT_UP, &mut short).unwrap_err(),
        Error::Capacity {
            needed: 5,
            capacity: 3
        }
    );
    assert!(matches!(
        QuinticTrajectory::<4>::through(&knots, 0.0),
        Err(Error::InvalidInput { .. })
    ));
    assert!(matches!(
        QuinticTrajectory::<4>::through(&knots[..1], 1.0),
        Err(Error::InvalidInput { .. })
    ));
    assert!(matches!(
        Quintic::new(&knots[0], &knots[1], -1.0),
        Err(Error::InvalidInput { .. })
    ));
    let mut bad = knots[1];
    bad.qd[2] = f64::INFINITY;
    assert!(matches!(
        Quintic::new(&knots[0], &bad, 1.0),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        CubicSpline::<8>::through(
            &[pts[0], Joints::repeat(f64::NAN)],
            1.0,
            SplineEnds::Natural
        ),
        Err(Error::AtPoint { index: 1, .. })
    ));
    // an unreachable knot names its index
    let mut far = problem6_knots();
    far[3].target.position = Vector3::new(1.0, 0.0, 0.1);
    let mut out = [State::rest(Joints::zeros()); 5];
    assert!(matches!(
        joint_knots(&m, &far, Branch::FRONT_UP, &mut out),
        Err(Error::AtPoint { index: 3, .. })
    ));
}

#[test]
fn inverse_acceleration_matches_differentiated_kinematics() {
    let m = ArmModel::dtu();
    let mut r = rng(203);
    for _ in 0..200 {
        let q = bent_elbow(&mut r, -0.5);
        let qd = Joints::from_fn(|_, _| r.random_range(-1.0..1.0));
        let qdd = Joints::from_fn(|_, _| r.random_range(-2.0..2.0));
        // tip acceleration along q(t) = q + qd t + qdd t^2 / 2, by central differences
        let tip = |t: f64| {
            forward(&m, &(q + qd * t + qdd * (t * t / 2.0)))
                .tip()
                .translation
                .vector
        };
        let h = 1e-4;
        let a = (tip(h) - tip(0.0) * 2.0 + tip(-h)) / (h * h);
        let pitch_acc = qdd[1] + qdd[2] + qdd[3];
        let got = inverse_acceleration(&m, &forward(&m, &q), &qd, &a, pitch_acc).unwrap();
        assert!(
            close(&got, &qdd, 1e-4 * (1.0 + qdd.abs().max())),
            "{got:?} vs {qdd:?}"
        );
    }
}

#[test]
fn circle_knots_follow_the_circle_tangent() {
    // joint knots from tangent velocities reproduce the tangent through the Jacobian
    let m = ArmModel::dtu();
    let c = Circle::dtu();
    let knots: Vec<TipKnot> = (0..9)
        .map(|k| {
            let phi = Circle::sample_angle(k, 9);
            TipKnot {
                target: TipTarget {
                    position: c.point(phi),
                    pitch: 0.0,
                },
                velocity: c.tangent(phi) * 0.5,
                pitch_rate: 0.0,
            }
        })
        .collect();
    let mut out = [State::rest(Joints::zeros()); 9];
    joint_knots(&m, &knots, Branch::FRONT_UP, &mut out).unwrap();
    for (k, s) in out.iter().enumerate() {
        let j = jacobian_stylus(&m, &forward(&m, &s.q));
        let v = j.fixed_view::<3, 4>(0, 0) * s.qd;
        assert!((v - knots[k].velocity).norm() < 1e-12);
    }
}

#[test]
fn trajectories_do_not_allocate() {
    let (knots, traj) = problem6();
    let pts: [Joints; 5] = core::array::from_fn(|k| knots[k].q);
    let n = count_allocs(|| {
        let t = QuinticTrajectory::<8>::through(&knots, 2.0).unwrap();
        let sp = CubicSpline::<8>::through(&pts, 2.0, SplineEnds::Natural).unwrap();
        let mut acc = Joints::zeros();
        for i in 0..100 {
            let ti = 8.0 * i as f64 / 99.0;
            acc += t.eval(ti).q + sp.eval(ti).qdd + traj.sample(ti).unwrap().qd;
        }
        std::hint::black_box(acc);
    });
    assert_eq!(n, 0);
}

#[test]
fn task_solver_agrees_with_inverse_velocity_and_refuses_singularities() {
    use arm_core::jacobian::inverse_velocity;
    use arm_core::trajectory::TaskSolver;
    let m = ArmModel::dtu();
    let mut r = rng(204);
    for _ in 0..200 {
        let q = bent_elbow(&mut r, -0.3);
        let kin = forward(&m, &q);
        let v = Vector3::new(
            r.random_range(-0.05..0.05),
            r.random_range(-0.05..0.05),
            r.random_range(-0.05..0.05),
        );
        let w = r.random_range(-0.5..0.5);
        let a = TaskSolver::new(&m, &kin).unwrap().solve(&v, w).unwrap();
        let b = inverse_velocity(&m, &kin, &v, w).unwrap();
        assert!(
            close(&a, &b, 1e-10 * (1.0 + b.abs().max())),
            "{a:?} vs {b:?}"
        );
    }
    // elbow straight: tip position and pitch no longer fix the joint rates
    let straight = forward(&m, &Joints::new(0.3, 0.5, 0.0, 0.2));
    assert!(matches!(
        TaskSolver::new(&m, &straight),
        Err(Error::Singular { .. })
    ));
    assert!(matches!(
        inverse_acceleration(&m, &straight, &Joints::zeros(), &Vector3::zeros(), 0.0),
        Err(Error::Singular { .. })
    ));
    let ok = TaskSolver::new(&m, &forward(&m, &Joints::new(0.0, 1.4, -1.5, 0.1))).unwrap();
    assert!(matches!(
        ok.solve(&Vector3::new(f64::NAN, 0.0, 0.0), 0.0),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn refill_in_place_equals_a_new_trajectory_and_an_error_leaves_it_empty() {
    use arm_core::trajectory::{QuinticTrajectory, State};
    let knots: Vec<State<4>> = (0..6)
        .map(|k| {
            let x = k as f64;
            State {
                q: Joints::new(x, -x, 0.5 * x, 1.0),
                qd: Joints::new(0.1 * x, 0.0, -0.2, 0.3),
                qdd: Joints::zeros(),
            }
        })
        .collect();
    let mut t: QuinticTrajectory<8> = QuinticTrajectory::through(&knots[..3], 0.5).unwrap();
    t.refill(&knots, 1.5).unwrap();
    assert_eq!(t, QuinticTrajectory::<8>::through(&knots, 1.5).unwrap());
    assert_eq!(t.segments().len(), 5);
    // Too many knots for the capacity: an error, and nothing left to mistake for a result.
    let many: Vec<State<4>> = (0..10).map(|_| knots[0]).collect();
    assert!(matches!(
        t.refill(&many, 1.0),
        Err(arm_core::Error::Capacity {
            needed: 9,
            capacity: 8
        })
    ));
    assert!(t.segments().is_empty() && t.duration() == 0.0);
}
