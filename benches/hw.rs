//! Criterion benchmarks of the Dynamixel hot paths (issue 4 goals: encode and decode of a
//! 4-servo sync write and of a status packet <= 100 ns each; host CPU per control cycle on
//! the in-process simulated bus <= 20 us). Also prints the loop rate in virtual time, as the
//! simulator models the wire (a modelled figure, not a measurement), and measures the
//! host's real control cycle over a pseudo-terminal served by the simulator. Every call
//! must succeed: an error fails the benchmark instead of being timed.

use std::hint::black_box;

use arm_core::Joints;
use arm_hw::arm::Arm;
use arm_hw::protocol::{CodecError, Frame, Protocol, v1, v2};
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

/// The encoding of a 4-servo sync write in `protocol` ("v1" or "v2"), a different entry
/// of `goals` each call, and its decoding.
fn sync_write(
    c: &mut Criterion,
    protocol: &str,
    goals: &[Vec<u8>],
    encode: impl Fn(&mut [u8], &[u8]) -> Result<usize, CodecError>,
    decode: impl Fn(&[u8]) -> Result<(Frame<'_>, usize), CodecError>,
) {
    let mut buf = [0u8; 64];
    let mut k = 0usize;
    c.bench_function(&format!("{protocol} encode sync write 4 servos"), |b| {
        b.iter(|| {
            k = (k + 1) & 255;
            black_box(encode(&mut buf, black_box(&goals[k])).expect("encodes"))
        })
    });
    let mut packet = [0u8; 64];
    let n = encode(&mut packet, &goals[0]).expect("the sync write encodes");
    c.bench_function(&format!("{protocol} decode sync write 4 servos"), |b| {
        b.iter(|| {
            let (f, n) = decode(black_box(&packet[..n])).expect("decodes");
            black_box((f.params.len(), n))
        })
    });
}

fn codecs(c: &mut Criterion) {
    let encode_v1 = |b: &mut [u8], g: &[u8]| v1::encode_sync_write(b, 30, 2, black_box(&IDS), g);
    sync_write(c, "v1", &goals(256, 2), encode_v1, v1::decode_frame);
    let encode_v2 = |b: &mut [u8], g: &[u8]| v2::encode_sync_write(b, 116, 4, black_box(&IDS), g);
    sync_write(c, "v2", &goals(256, 4), encode_v2, v2::decode_frame);
    let mut buf = [0u8; 64];
    let mut st1 = [0u8; 16];
    let m1 = v1::encode_status(&mut st1, 3, 0, &[0x00, 0x02]).expect("v1 status encodes");
    c.bench_function("v1 encode status", |b| {
        b.iter(|| {
            black_box(
                v1::encode_status(&mut buf, black_box(3), 0, black_box(&[0x00, 0x02]))
                    .expect("encodes"),
            )
        })
    });
    c.bench_function("v1 decode status", |b| {
        b.iter(|| {
            let (s, _) = v1::decode_status(black_box(&st1[..m1])).expect("decodes");
            let d = s.params.as_slice().expect("unstuffed data");
            black_box(u16::from_le_bytes([d[0], d[1]]))
        })
    });
    let mut st2 = [0u8; 32];
    let m2 = v2::encode_status(&mut st2, 3, 0, &2048u32.to_le_bytes()).expect("v2 status encodes");
    c.bench_function("v2 encode status", |b| {
        b.iter(|| {
            black_box(
                v2::encode_status(&mut buf, black_box(3), 0, black_box(&[0x00, 0x08, 0, 0]))
                    .expect("encodes"),
            )
        })
    });
    c.bench_function("v2 decode status", |b| {
        b.iter(|| {
            let (s, _) = v2::decode_status(black_box(&st2[..m2])).expect("decodes");
            let mut d = [0u8; 4];
            s.params.copy_to(&mut d).expect("4 data bytes");
            black_box(u32::from_le_bytes(d))
        })
    });
}

fn control_cycle(c: &mut Criterion) {
    for protocol in [Protocol::V1, Protocol::V2] {
        let mut arm = Arm::simulated(protocol).expect("the simulated arm opens");
        arm.torque_on().expect("torque on");
        let home = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let mut r = StdRng::seed_from_u64(7);
        let name = format!("control cycle (sync write + position read), simulated {protocol}");
        c.bench_function(&name, |b| {
            b.iter_batched(
                || home + Joints::from_fn(|_, _| r.random_range(-0.05..0.05)),
                |q| {
                    arm.command(&q).expect("goals sent");
                    black_box(arm.positions().expect("positions read"))
                },
                BatchSize::SmallInput,
            )
        });
        // Loop rate in virtual time, back to back.
        let t0 = arm.now();
        let n = 1000;
        for _ in 0..n {
            arm.command(&home).expect("goals sent");
            arm.positions().expect("positions read");
        }
        let per = (arm.now() - t0) / f64::from(n);
        eprintln!(
            "{protocol}: modelled (virtual time, the simulator's wire timing) per cycle {:.1} us, loop rate {:.1} Hz",
            per * 1e6,
            1.0 / per
        );
    }
}

/// The host's real control cycle (sync write + position read) over a pseudo-terminal served
/// by the simulator in another thread: wall-clock time, the host's figure (the simulator
/// answers at once; a real bus adds the wire and the servos' return delay).
fn control_cycle_over_a_pty(c: &mut Criterion) {
    use arm_hw::arm::Calibration;
    use arm_hw::bus::Bus;
    use arm_hw::sim::ServoBus;
    use arm_hw::sim::pty::PtyServer;
    use arm_hw::transport::SerialTransport;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    for protocol in [Protocol::V1, Protocol::V2] {
        let mut server = PtyServer::open(ServoBus::course_arm(protocol)).expect("a pty");
        let path = server.path().to_owned();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || server.run(&flag, |_| {}).map(|_| ()));
        let t = SerialTransport::open(&path, 1_000_000).expect("the pty opens");
        let mut bus = Bus::new(t, protocol);
        // A real clock and a busy machine: leave the scheduler room.
        bus.config_mut().margin = std::time::Duration::from_millis(50);
        let mut arm = Arm::new(bus, Calibration::course(protocol)).expect("the arm answers");
        arm.torque_on().expect("torque on");
        let home = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let name = format!("control cycle over a pty (wall clock), simulated {protocol}");
        c.bench_function(&name, |b| {
            b.iter(|| {
                arm.command(&home).expect("goals sent");
                black_box(arm.positions().expect("positions read"))
            })
        });
        stop.store(true, Ordering::Relaxed);
        drop(arm);
        handle
            .join()
            .expect("the server thread")
            .expect("the server ran");
    }
}

criterion_group!(benches, codecs, control_cycle, control_cycle_over_a_pty);
criterion_main!(benches);
