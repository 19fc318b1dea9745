//! Encode -> decode gives back the ID, instruction and parameters, on both protocols.
#![no_main]

use arm_hw::protocol::{v1, v2};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let [id, inst, params @ ..] = data else {
        return;
    };
    let mut buf = vec![0u8; 2 * params.len() + 16];
    if let Ok(n) = v1::encode(&mut buf, *id, *inst, params) {
        let (f, used) = v1::decode_frame(&buf[..n]).expect("v1 decodes what it encodes");
        assert_eq!((f.id, f.instruction, used), (*id, *inst, n));
        assert_eq!(f.params.as_slice(), Some(params));
    }
    if let Ok(n) = v2::encode(&mut buf, *id, *inst, params) {
        let (f, used) = v2::decode_frame(&buf[..n]).expect("v2 decodes what it encodes");
        assert_eq!((f.id, f.instruction, used), (*id, *inst, n));
        assert!(f.params.iter().eq(params.iter().copied()));
        assert!(!f.params.sent_unstuffed());
    }
    if let Ok(n) = v2::encode_status(&mut buf, *id, *inst, params) {
        let (s, _) = v2::decode_status(&buf[..n]).expect("v2 status decodes");
        assert_eq!((s.id, s.error), (*id, *inst));
        assert!(s.params.iter().eq(params.iter().copied()));
    }
});
