//! Criterion benchmarks of the kinematics hot paths (issue 2 goals: FK <= 50 ns,
//! Jacobian <= 60 ns, IK one branch <= 100 ns on the 2-core CI machine).

use std::hint::black_box;

use arm_core::circle::{Circle, circle_configurations};
use arm_core::ik::{Branch, TipTarget, ik_all, ik_branch};
use arm_core::jacobian::{condition_number, jacobian_stylus};
use arm_core::{ArmModel, Joints, forward, stylus_pose};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn configs(n: usize) -> Vec<Joints> {
    let m = ArmModel::dtu();
    let mut r = StdRng::seed_from_u64(42);
    (0..n)
        .map(|_| Joints::from_fn(|i, _| r.random_range(m.limits[i].min..m.limits[i].max)))
        .collect()
}

fn targets(n: usize) -> Vec<TipTarget> {
    let m = ArmModel::dtu();
    configs(n)
        .iter()
        .map(|q| {
            let k = forward(&m, q);
            TipTarget {
                position: k.tip().translation.vector,
                pitch: k.pitch(),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let m = ArmModel::dtu();
    let qs = configs(1024);
    let ts = targets(1024);
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) & 1023;
        i
    };

    c.bench_function("fk_stylus_pose", |b| {
        b.iter_batched(
            || qs[next()],
            |q| stylus_pose(black_box(&m), black_box(&q)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("fk_all_frames", |b| {
        b.iter_batched(
            || qs[next()],
            |q| forward(black_box(&m), black_box(&q)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("jacobian_stylus", |b| {
        b.iter_batched(
            || forward(&m, &qs[next()]),
            |k| jacobian_stylus(black_box(&m), black_box(&k)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("fk_plus_jacobian", |b| {
        b.iter_batched(
            || qs[next()],
            |q| jacobian_stylus(&m, &forward(black_box(&m), black_box(&q))),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("ik_one_branch", |b| {
        b.iter_batched(
            || ts[next()],
            |t| ik_branch(black_box(&m), black_box(&t), Branch::FRONT_UP),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("ik_all_branches", |b| {
        b.iter_batched(
            || ts[next()],
            |t| ik_all(black_box(&m), black_box(&t)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("condition_number_6x4", |b| {
        b.iter_batched(
            || jacobian_stylus(&m, &forward(&m, &qs[next()])),
            |j| condition_number(black_box(&j)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("problem3_table_37", |b| {
        let circle = Circle::dtu();
        let mut out = [Joints::zeros(); 37];
        b.iter(|| {
            circle_configurations(
                black_box(&m),
                black_box(&circle),
                0.0,
                Branch::FRONT_UP,
                &mut out,
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
