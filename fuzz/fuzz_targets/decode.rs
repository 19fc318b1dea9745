//! Decoding arbitrary bytes never panics, and whatever decodes is consistent.
#![no_main]

use arm_hw::protocol::{Protocol, decode_frame, decode_status, v2};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for p in [Protocol::V1, Protocol::V2] {
        if let Ok((f, n)) = decode_frame(p, data) {
            assert!(n <= data.len());
            assert_eq!(f.raw.len(), n);
            let mut out = [0u8; 70_000];
            let k = f.params.copy_to(&mut out).expect("params fit");
            assert_eq!(k, f.params.len());
            assert_eq!(f.params.iter().count(), k);
        }
        let _ = decode_status(p, data);
    }
    let mut off = v2::FAST_FIRST_OFFSET;
    while let Ok((_, next)) = v2::decode_fast_entry(data, off, 4) {
        assert!(next > off);
        off = next;
    }
});
