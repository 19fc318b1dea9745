//! Whole-process figures of the app: `arm-cli circle --fast --record` (goal <= 50 ms) and
//! `arm-cli probe --fast` on a 20-candy scene (goal <= 2 s), plus the recorder alone.

use std::hint::black_box;
use std::process::Command;

use arm::record::{JointSample, Recorder, RunInfo};
use arm_core::{ArmModel, Joints};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};

fn out_dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("arm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn run(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(args)
        .output()
        .expect("arm-cli runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    black_box(out.stdout.len());
}

fn processes(c: &mut Criterion) {
    let dir = out_dir();
    let rec = dir.join("circle.mcap");
    let rec = rec.to_str().expect("utf-8 temp path").to_owned();
    let mut g = c.benchmark_group("process");
    g.sample_size(20);
    g.bench_function("circle --fast --record", |b| {
        b.iter(|| run(&["circle", "--fast", "--record", &rec]));
    });
    g.sample_size(10);
    g.bench_function("probe --fast (20 candies)", |b| {
        b.iter(|| run(&["probe", "--fast", "--candies", "20", "--seed", "11"]));
    });
    g.finish();
}

fn recorder(c: &mut Criterion) {
    let dir = out_dir();
    let model = ArmModel::dtu();
    let s = JointSample::still(Joints::new(0.2, 1.4, -1.6, 0.2));
    c.bench_function("recorder: 801 cycles + finish", |b| {
        b.iter_batched(
            || {
                Recorder::create(&dir.join("r.mcap"), &model, &RunInfo::default(), 0)
                    .expect("create")
            },
            |mut r| {
                for k in 0..801u64 {
                    r.record_cycle(k * 10_000_000, &s, &s).expect("write");
                }
                black_box(r.finish().expect("finish"));
            },
            BatchSize::PerIteration,
        );
    });
}

criterion_group!(benches, processes, recorder);
criterion_main!(benches);
