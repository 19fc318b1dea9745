//! Criterion benchmarks of the dynamics and trajectory hot paths (issue 3 goals: D <= 120
//! ns, C <= 250 ns, g <= 60 ns, RNEA <= 150 ns, forward dynamics <= 300 ns, the whole
//! default circle plan <= 20 us). D, C and g are measured from the joint angles (the
//! `*_at` functions: every sine and cosine included, as Pinocchio's figures are) and,
//! separately, from a given `Kinematics`.

use std::hint::black_box;

use arm_core::dynamics::{
    coriolis_matrix_at, forward_dynamics, gravity, gravity_at, lagrangian_at, mass_matrix,
    mass_matrix_at,
};
use arm_core::plan::{CirclePlan, DefaultPlan, Interpolant, PlanConfig, plan, plan_into};
use arm_core::rnea::rnea;
use arm_core::trajectory::{Quintic, State};
use arm_core::{ArmModel, Joints, forward};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type Triple = (Joints, Joints, Joints);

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
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & 1023;
        i
    };

    c.bench_function("mass_matrix_from_q", |b| {
        b.iter_batched(
            || xs[next()].0,
            |q| mass_matrix_at(black_box(&m), black_box(&q)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("mass_matrix_given_kinematics", |b| {
        b.iter_batched(
            || forward(&m, &xs[next()].0),
            |k| mass_matrix(black_box(&m), black_box(&k)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("coriolis_matrix_from_q", |b| {
        b.iter_batched(
            || xs[next()],
            |(q, qd, _)| coriolis_matrix_at(black_box(&m), black_box(&q), black_box(&qd)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("gravity_from_q", |b| {
        b.iter_batched(
            || xs[next()].0,
            |q| gravity_at(black_box(&m), black_box(&q)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("gravity_given_kinematics", |b| {
        b.iter_batched(
            || forward(&m, &xs[next()].0),
            |k| gravity(black_box(&m), black_box(&k)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("lagrangian_d_c_g_from_q", |b| {
        b.iter_batched(
            || xs[next()],
            |(q, qd, _)| lagrangian_at(black_box(&m), black_box(&q), black_box(&qd)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("rnea", |b| {
        b.iter_batched(
            || xs[next()],
            |(q, qd, qdd)| {
                rnea(
                    black_box(&m),
                    black_box(&q),
                    black_box(&qd),
                    black_box(&qdd),
                )
            },
            BatchSize::SmallInput,
        )
    });
    c.bench_function("forward_dynamics", |b| {
        b.iter_batched(
            || xs[next()],
            |(q, qd, tau)| {
                forward_dynamics(
                    black_box(&m),
                    black_box(&q),
                    black_box(&qd),
                    black_box(&tau),
                )
            },
            BatchSize::SmallInput,
        )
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
    c.bench_function("circle_plan_default", |b| {
        b.iter(|| {
            let p: Result<DefaultPlan, _> = plan(black_box(&m), black_box(&cfg));
            p.as_ref().map(|p| p.deviation).ok()
        })
    });
    let mut reused: Box<DefaultPlan> = Box::new(CirclePlan::empty(&cfg));
    c.bench_function("circle_plan_default_into_reused", |b| {
        b.iter(|| plan_into(black_box(&m), black_box(&cfg), &mut reused).map(|()| reused.deviation))
    });
    let spline = PlanConfig {
        knots: 21,
        segment_time: 0.4,
        interpolant: Interpolant::JointSpline,
        ..PlanConfig::default()
    };
    c.bench_function("circle_plan_joint_spline_21", |b| {
        b.iter(|| {
            let p: Result<DefaultPlan, _> = plan(black_box(&m), black_box(&spline));
            p.as_ref().map(|p| p.deviation).ok()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
