//! Criterion benchmarks of the dynamics and trajectory hot paths (issue 3 goals: D <= 120
//! ns, C <= 250 ns, g <= 60 ns, RNEA <= 150 ns, forward dynamics <= 300 ns) and of the
//! app's whole circle plan (issue 12: under 100 us). D, C and g are measured from the
//! joint angles (every sine and cosine included, as Pinocchio's figures are).

mod common;

use std::hint::black_box;

use arm::plan::{CirclePlan, Interpolant, PlanConfig, plan, plan_into};
use arm_core::dynamics::{
    coriolis_matrix, forward_dynamics, gravity, inverse_dynamics, mass_matrix,
};
use arm_core::trajectory::{Quintic, State};
use arm_core::{ArmModel, Joints};
use common::each;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type Triple = (Joints, Joints, Joints);

/// Configurations inside the limits with rates and accelerations of a few rad/s (and
/// rad/s^2), used as torques for forward dynamics.
fn states(n: usize) -> Vec<Triple> {
    let m = ArmModel::dtu();
    let mut r = StdRng::seed_from_u64(7);
    (0..n)
        .map(|_| {
            let q = Joints::from_fn(|i, _| r.random_range(m.limits[i].min..m.limits[i].max));
            let qd = Joints::from_fn(|_, _| r.random_range(-3.0..3.0));
            let qdd = Joints::from_fn(|_, _| r.random_range(-10.0..10.0));
            (q, qd, qdd)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = ArmModel::dtu();
    let xs = states(1024);
    let qs: Vec<Joints> = xs.iter().map(|x| x.0).collect();
    each(c, "mass_matrix_from_q", &qs, |q| {
        mass_matrix(black_box(&m), &q)
    });
    each(c, "coriolis_matrix_from_q", &xs, |(q, qd, _)| {
        coriolis_matrix(black_box(&m), &q, &qd)
    });
    each(c, "gravity_from_q", &qs, |q| gravity(black_box(&m), &q));
    each(c, "rnea", &xs, |(q, qd, qdd)| {
        inverse_dynamics(black_box(&m), &q, &qd, &qdd)
    });
    each(c, "forward_dynamics", &xs, |(q, qd, tau)| {
        forward_dynamics(black_box(&m), &q, &qd, &tau)
    });
    let (a, bb) = (xs[0], xs[1]);
    let seg = Quintic::new(
        &State {
            q: a.0,
            qd: a.1,
            qdd: a.2,
        },
        &State {
            q: bb.0,
            qd: bb.1,
            qdd: bb.2,
        },
        2.0,
    )
    .expect("finite states");
    let mut t = 0.0;
    c.bench_function("quintic_eval", |b| {
        b.iter_batched(
            || {
                t = (t + 0.013) % 2.0;
                t
            },
            |t| seg.eval(black_box(t)),
            BatchSize::SmallInput,
        )
    });
    let cfg = PlanConfig::default();
    // Each timed plan must be a plan: a failing one would time its early error.
    c.bench_function("circle_plan_default", |b| {
        b.iter(|| {
            plan(black_box(&m), black_box(&cfg))
                .expect("the default plan")
                .deviation
        })
    });
    let mut reused = CirclePlan::empty(&cfg);
    c.bench_function("circle_plan_default_into_reused", |b| {
        b.iter(|| {
            plan_into(black_box(&m), black_box(&cfg), &mut reused).expect("the default plan");
            reused.deviation
        })
    });
    let spline = PlanConfig {
        knots: 21,
        segment_time: 0.4,
        interpolant: Interpolant::JointSpline,
        ..PlanConfig::default()
    };
    c.bench_function("circle_plan_joint_spline_21", |b| {
        b.iter(|| {
            plan(black_box(&m), black_box(&spline))
                .expect("the 21-knot joint-spline plan")
                .deviation
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
