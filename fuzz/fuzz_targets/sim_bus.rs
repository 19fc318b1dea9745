//! The simulated servos survive any bytes from a host (a fuzzing client on the pty).
#![no_main]

use arm_hw::protocol::Protocol;
use arm_hw::sim::ServoBus;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else {
        return;
    };
    let protocol = if sel & 1 == 0 {
        Protocol::V1
    } else {
        Protocol::V2
    };
    let mut bus = ServoBus::course_arm(protocol);
    let mut out = Vec::new();
    let mut t = 0.0;
    for chunk in rest.chunks(usize::from(sel >> 1) + 1) {
        t += 0.002;
        bus.receive(chunk, t, 1_000_000, &mut out);
    }
    assert!(out.iter().all(|&(at, _)| at.is_finite() && at >= 0.0));
});
