//! The stream decoder never panics or loops on arbitrary bytes fed in arbitrary pieces.
#![no_main]

use arm_hw::protocol::Protocol;
use arm_hw::protocol::stream::StreamDecoder;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&split, rest)) = data.split_first() else {
        return;
    };
    for p in [Protocol::V1, Protocol::V2] {
        let mut d = StreamDecoder::<512>::new(p);
        for chunk in rest.chunks(usize::from(split) + 1) {
            let mut c = chunk;
            while !c.is_empty() {
                let n = d.push(c);
                c = &c[n..];
                let mut guard = 0;
                while let Some(r) = d.next_frame() {
                    if let Ok(f) = r {
                        let _ = f.params.len();
                    }
                    guard += 1;
                    assert!(guard < 100_000);
                }
                if n == 0 {
                    d.clear();
                }
            }
        }
    }
});
