//! Criterion benchmarks of the Dynamixel hot paths (issue 4 goals: encode and decode of a
//! 4-servo sync write and of a status packet <= 100 ns each; host CPU per control cycle on
//! the in-process simulated bus <= 20 us). Also prints the loop rate in virtual time
//! against the wire's limit.

use std::hint::black_box;

use arm_core::Joints;
use arm_hw::arm::Arm;
use arm_hw::protocol::{Protocol, v1, v2};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const IDS: [u8; 4] = [1, 2, 3, 4];

fn goals(n: usize, bytes: usize) -> Vec<Vec<u8>> {
    let mut r = StdRng::seed_from_u64(34753);
    (0..n)
        .map(|_| (0..4 * bytes).map(|_| r.random()).collect())
        .collect()
}

fn codecs(c: &mut Criterion) {
    let mut buf = [0u8; 64];
    let g1 = goals(256, 2);
    let g2 = goals(256, 4);
    let mut k = 0usize;
    c.bench_function("v1 encode sync write 4 servos", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            black_box(v1::encode_sync_write(
                &mut buf,
                30,
                2,
                black_box(&IDS),
                black_box(&g1[k]),
            ))
        })
    });
    c.bench_function("v2 encode sync write 4 servos", |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            black_box(v2::encode_sync_write(
                &mut buf,
                116,
                4,
                black_box(&IDS),
                black_box(&g2[k]),
            ))
        })
    });
    let mut sw1 = [0u8; 64];
    let n1 = v1::encode_sync_write(&mut sw1, 30, 2, &IDS, &g1[0]).unwrap_or(0);
    c.bench_function("v1 decode sync write 4 servos", |b| {
        b.iter(|| {
            black_box(v1::decode_frame(black_box(&sw1[..n1])).map(|(f, n)| (f.params.len(), n)))
        })
    });
    let mut sw2 = [0u8; 64];
    let n2 = v2::encode_sync_write(&mut sw2, 116, 4, &IDS, &g2[0]).unwrap_or(0);
    c.bench_function("v2 decode sync write 4 servos", |b| {
        b.iter(|| {
            black_box(v2::decode_frame(black_box(&sw2[..n2])).map(|(f, n)| (f.params.len(), n)))
        })
    });
    let mut st1 = [0u8; 16];
    let m1 = v1::encode_status(&mut st1, 3, 0, &[0x00, 0x02]).unwrap_or(0);
    c.bench_function("v1 encode status", |b| {
        b.iter(|| {
            black_box(v1::encode_status(
                &mut buf,
                black_box(3),
                0,
                black_box(&[0x00, 0x02]),
            ))
        })
    });
    c.bench_function("v1 decode status", |b| {
        b.iter(|| {
            black_box(v1::decode_status(black_box(&st1[..m1])).map(|(s, _)| {
                let d = s.params.as_slice().unwrap_or(&[0, 0]);
                u16::from_le_bytes([d[0], d[1]])
            }))
        })
    });
    let mut st2 = [0u8; 32];
    let m2 = v2::encode_status(&mut st2, 3, 0, &2048u32.to_le_bytes()).unwrap_or(0);
    c.bench_function("v2 encode status", |b| {
        b.iter(|| {
            black_box(v2::encode_status(
                &mut buf,
                black_box(3),
                0,
                black_box(&[0x00, 0x08, 0, 0]),
            ))
        })
    });
    c.bench_function("v2 decode status", |b| {
        b.iter(|| {
            black_box(v2::decode_status(black_box(&st2[..m2])).map(|(s, _)| {
                let mut d = [0u8; 4];
                let _ = s.params.copy_to(&mut d);
                u32::from_le_bytes(d)
            }))
        })
    });
}

fn control_cycle(c: &mut Criterion) {
    for protocol in [Protocol::V1, Protocol::V2] {
        let Ok(mut arm) = Arm::simulated(protocol) else {
            return;
        };
        if arm.torque_on().is_err() {
            return;
        }
        let home = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let mut r = StdRng::seed_from_u64(7);
        let name = format!("control cycle (sync write + position read), simulated {protocol}");
        c.bench_function(&name, |b| {
            b.iter_batched(
                || home + Joints::from_fn(|_, _| r.random_range(-0.05..0.05)),
                |q| {
                    let _ = arm.command(&q);
                    black_box(arm.positions().ok())
                },
                BatchSize::SmallInput,
            )
        });
        // Loop rate in virtual time, back to back.
        let t0 = arm.now();
        let n = 1000;
        for _ in 0..n {
            let _ = arm.command(&home);
            let _ = arm.positions();
        }
        let per = (arm.now() - t0) / f64::from(n);
        eprintln!(
            "{protocol}: virtual time per cycle {:.1} us, loop rate {:.1} Hz",
            per * 1e6,
            1.0 / per
        );
    }
}

criterion_group!(benches, codecs, control_cycle);
criterion_main!(benches);
