//! The bus: scan, typed errors, retries, timeouts.

use std::time::Duration;

use arm_hw::bus::{Bus, BusConfig};
use arm_hw::protocol::{CodecError, Protocol, v1};
use arm_hw::sim::{Arrivals, Faults, ScriptedTransport, SimTransport};
use arm_hw::tables::Model;
use arm_hw::{Error, Transport};

#[test]
fn scan_finds_the_course_arm() {
    for (protocol, model) in [
        (Protocol::V1, Model::Ax12a),
        (Protocol::V2, Model::Xl430W250),
    ] {
        let mut bus = Bus::new(SimTransport::course_arm(protocol), protocol);
        let found = bus.scan(0..=10).unwrap();
        let ids: Vec<u8> = found.iter().map(|f| f.id).collect();
        assert_eq!(ids, [1, 2, 3, 4], "{protocol}");
        assert!(
            found
                .iter()
                .all(|f| f.model == Some(model) && f.baud == 1_000_000)
        );
    }
    let mut bus = Bus::new(SimTransport::course_arm(Protocol::V2), Protocol::V2);
    let pings = bus.broadcast_ping().unwrap();
    assert_eq!(pings.iter().map(|p| p.id).collect::<Vec<_>>(), [1, 2, 3, 4]);
}

#[test]
fn timeout_is_computed_from_the_wire() {
    let bus = Bus::with_config(
        SimTransport::course_arm(Protocol::V1),
        Protocol::V1,
        BusConfig {
            margin: Duration::ZERO,
            ..BusConfig::default()
        },
    );
    // 8 + 8 bytes at 1 Mbps = 160 us, plus one 500 us return delay.
    assert_eq!(bus.timeout_for(8, 1, 8), Duration::from_micros(660));
}

#[test]
fn missing_servo_is_a_timeout_after_the_retries() {
    let mut bus = Bus::new(SimTransport::course_arm(Protocol::V1), Protocol::V1);
    let t0 = bus.transport().now();
    match bus.ping(9) {
        Err(Error::Timeout {
            id: 9, received: 0, ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let s = bus.stats();
    assert_eq!((s.attempts, s.timeouts, s.failed), (4, 4, 1));
    // Bounded: four timeouts of well under 2 ms each.
    assert!(bus.transport().now() - t0 < Duration::from_millis(8));
}

/// A bus on the simulated course arm with `faults` on its wire.
fn faulty_course_arm(protocol: Protocol, faults: Faults) -> Bus<SimTransport> {
    let mut t = SimTransport::course_arm(protocol);
    t.sim().set_faults(faults);
    Bus::new(t, protocol)
}

#[test]
fn retries_recover_from_a_noisy_wire() {
    let mut bus = faulty_course_arm(
        Protocol::V2,
        Faults {
            drop_byte: 0.01,
            flip_bit: 0.001,
            seed: 7,
            ..Faults::default()
        },
    );
    let mut ok = 0;
    for k in 0..400 {
        let id = (k % 4) as u8 + 1;
        match bus.read_reg(id, &arm_hw::tables::xl430::MODEL_NUMBER) {
            Ok(v) => {
                assert_eq!(v, 1060);
                ok += 1;
            }
            Err(e) => assert!(e.is_transient(), "{e}"),
        }
    }
    let s = bus.stats();
    assert!(s.recovered > 20, "{s:?}");
    assert!(ok >= 392, "{ok} of 400, {s:?}");
}

/// A bus whose every request is answered at once with a canned reply.
fn canned(reply: Vec<u8>) -> Bus<impl Transport> {
    let answer = move |_request: &[u8], t: f64, queue: &mut Arrivals| {
        for &b in &reply {
            queue.push(t, b);
        }
    };
    Bus::new(ScriptedTransport::from_fn(answer), Protocol::V1)
}

#[test]
fn typed_errors_for_bad_replies() {
    let mut b = [0u8; 16];
    // Wrong ID.
    let n = v1::encode_status(&mut b, 5, 0, &[]).unwrap();
    assert!(matches!(
        canned(b[..n].to_vec()).ping(1),
        Err(Error::WrongId {
            expected: 1,
            got: 5
        })
    ));
    // Corrupted checksum.
    let mut p = b[..n].to_vec();
    p[2] = 1;
    assert!(matches!(
        canned(p).ping(1),
        Err(Error::Corrupt {
            id: 1,
            error: CodecError::Checksum { .. }
        })
    ));
    // Wrong data length.
    let n = v1::encode_status(&mut b, 1, 0, &[1, 2, 3]).unwrap();
    let mut out = [0u8; 2];
    assert!(matches!(
        canned(b[..n].to_vec()).read(1, 36, &mut out),
        Err(Error::BadReply {
            id: 1,
            expected: 2,
            got: 3
        })
    ));
    // A servo's refusal carries its bits and is not retried.
    let n = v1::encode_status(&mut b, 1, v1::error::RANGE, &[]).unwrap();
    let mut bus = canned(b[..n].to_vec());
    match bus.write(1, 24, &[3]) {
        Err(Error::Servo {
            id: 1,
            protocol: Protocol::V1,
            error,
        }) => assert_eq!(error, v1::error::RANGE),
        other => panic!("{other:?}"),
    }
    assert_eq!(bus.stats().attempts, 1);
    // Overload is an alarm beside a valid reply, not a failure.
    let n = v1::encode_status(&mut b, 1, v1::error::OVERLOAD, &[0x00, 0x02]).unwrap();
    let mut bus = canned(b[..n].to_vec());
    let mut out = [0u8; 2];
    bus.read(1, 36, &mut out).unwrap();
    assert_eq!(
        (out, bus.take_alarm()),
        ([0, 2], Some((1, v1::error::OVERLOAD)))
    );
    // Garbage only: a timeout.
    let mut bus = canned(vec![0x13, 0x37, 0x00]);
    assert!(matches!(
        bus.ping(1),
        Err(Error::Timeout {
            id: 1,
            received: 3,
            ..
        })
    ));
    // Bad arguments never reach the wire.
    assert!(matches!(
        canned(vec![]).read(1, 300, &mut out),
        Err(Error::Encode(_))
    ));
}

#[test]
fn scan_over_baud_rates_and_protocols() {
    use arm_hw::sim::{ServoBus, SimServo};
    // One AX-12A at its factory 57600 bps (Baud Rate 34), one XL430 at 1 Mbps.
    let mut sim = ServoBus::new(Protocol::V1);
    let mut ax = SimServo::new(Model::Ax12a, 7);
    ax.set(&arm_hw::tables::ax12a::BAUD_RATE, 34);
    sim.add(ax);
    let t = SimTransport::new(sim, 1_000_000);
    let (found, _) = arm_hw::bus::scan_all(
        t,
        &[1_000_000, 57_600],
        &[Protocol::V1, Protocol::V2],
        0..=20,
    )
    .unwrap();
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(
        (
            found[0].id,
            found[0].baud,
            found[0].protocol,
            found[0].model
        ),
        (7, 57_600, Protocol::V1, Some(Model::Ax12a))
    );
}

#[test]
fn late_and_missing_replies_never_hang() {
    let mut bus = faulty_course_arm(
        Protocol::V1,
        Faults {
            late_reply: 0.05,
            missing_reply: 0.05,
            late_by_s: 0.004,
            seed: 11,
            ..Faults::default()
        },
    );
    let t0 = bus.transport().now();
    let mut failures = 0;
    for k in 0..2000 {
        let id = (k % 4) as u8 + 1;
        match bus.read_reg(id, &arm_hw::tables::ax12a::PRESENT_POSITION) {
            Ok(v) => assert!((500..=524).contains(&v), "{v}"),
            Err(e) => {
                assert!(e.is_transient(), "{e}");
                failures += 1;
            }
        }
    }
    // Each attempt waits at most about 1.5 ms: bounded time, and retries cover most losses.
    let elapsed = bus.transport().now() - t0;
    assert!(elapsed < Duration::from_secs(8), "{elapsed:?}");
    assert!(failures <= 4, "{failures} failures, {:?}", bus.stats());
    assert!(bus.stats().recovered > 100);
    // Late replies from a previous attempt show up as replies from the wrong servo.
    assert!(bus.stats().wrong_id > 0 || bus.stats().corrupt > 0 || bus.stats().timeouts > 0);
}

#[test]
fn ftdi_latency_lookup_is_harmless_elsewhere() {
    assert_eq!(arm_hw::transport::ftdi_latency_timer_ms("/dev/null"), None);
    let w = arm_hw::transport::ftdi_warning("/dev/ttyUSB0", 16);
    assert!(
        w.contains("16 ms") && w.contains("latency_timer") && w.contains("echo 1"),
        "{w}"
    );
}

#[test]
fn servos_at_another_baud_rate_do_not_answer() {
    use arm_hw::sim::{ServoBus, SimServo};
    let mut sim = ServoBus::new(Protocol::V2);
    let mut slow = SimServo::new(Model::Xl430W250, 1); // factory 57600 bps
    slow.set(&arm_hw::tables::xl430::ID, 1);
    sim.add(slow);
    let mut fast = SimServo::new(Model::Xl430W250, 2);
    fast.set(&arm_hw::tables::xl430::BAUD_RATE, 3);
    sim.add(fast);
    let (found, _) = arm_hw::bus::scan_all(
        SimTransport::new(sim, 1_000_000),
        &[1_000_000, 57_600],
        &[Protocol::V2],
        0..=3,
    )
    .unwrap();
    let got: Vec<(u8, u32)> = found.iter().map(|f| (f.id, f.baud)).collect();
    assert_eq!(got, [(2, 1_000_000), (1, 57_600)]);
}

#[test]
fn unsupported_baud_rates_are_refused_before_any_io() {
    for (baud, protocol) in [
        (1, Protocol::V1),
        (12_345, Protocol::V2),
        (4_000_000_000, Protocol::V2),
        // The AX-12A's fastest listed rate is 1 Mbps; 4.5 Mbps is an X-series rate.
        (4_500_000, Protocol::V1),
    ] {
        let t = SimTransport::course_arm(Protocol::V1);
        match arm_hw::bus::scan_all(t, &[1_000_000, baud], &[protocol], 0..=4) {
            Err(e @ Error::Baud { .. }) => {
                let text = e.to_string();
                assert!(
                    text.contains(&baud.to_string()) && text.contains("57600"),
                    "{text}"
                );
            }
            other => panic!("{baud} on {protocol}: {other:?}"),
        }
    }
    // The rates of the manuals pass.
    let t = SimTransport::course_arm(Protocol::V2);
    let (found, t) =
        arm_hw::bus::scan_all(t, &[4_500_000, 1_000_000], &[Protocol::V2], 0..=4).unwrap();
    assert_eq!(found.len(), 4);
    assert_eq!(t.baud(), 1_000_000);
    // Both protocols over rates of either: each is tried only where its servos can be.
    let t = SimTransport::course_arm(Protocol::V1);
    let (found, _) = arm_hw::bus::scan_all(
        t,
        &[2_000_000, 1_000_000],
        &[Protocol::V1, Protocol::V2],
        0..=4,
    )
    .unwrap();
    let got: Vec<(u8, u32, Protocol)> = found.iter().map(|f| (f.id, f.baud, f.protocol)).collect();
    assert_eq!(
        got,
        (1..=4)
            .map(|id| (id, 1_000_000, Protocol::V1))
            .collect::<Vec<_>>()
    );
}

#[test]
fn an_adapter_that_echoes_its_requests_is_heard_through() {
    // TX and RX bridged: every request comes back before the servo's status. On Protocol
    // 1.0 the echo reads as a status whose error byte is the instruction ("goal outside
    // the angle limits" for a read); the bus must skip it.
    let mut sim = arm_hw::sim::ServoBus::course_arm(Protocol::V1);
    let answer = move |request: &[u8], t: f64, queue: &mut Arrivals| {
        for &b in request {
            queue.push(t, b);
        }
        let mut out = Vec::new();
        sim.receive(request, t, 1_000_000, &mut out);
        for (at, b) in out {
            queue.push(at, b);
        }
    };
    let mut bus = Bus::new(ScriptedTransport::from_fn(answer), Protocol::V1);
    assert_eq!(bus.ping(2).expect("ping through the echo").id, 2);
    let mut pos = [0u8; 2];
    bus.read(2, 36, &mut pos).expect("a read through the echo");
    assert!(u16::from_le_bytes(pos) <= 1023, "{pos:?}");
    bus.write(2, 30, &500u16.to_le_bytes())
        .expect("a write through the echo");
    assert!(bus.stats().echoes >= 3, "{:?}", bus.stats());
}
