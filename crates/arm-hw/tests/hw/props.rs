//! Property tests (fixed seeds via proptest's deterministic runner): decoders never panic,
//! encode -> decode round-trips, the stream decoder resyncs after garbage.

use arm_hw::protocol::stream::StreamDecoder;
use arm_hw::protocol::{Protocol, decode_frame, decode_status, v1, v2};
use proptest::prelude::*;

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 512,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn decoders_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        for p in [Protocol::V1, Protocol::V2] {
            let _ = decode_frame(p, &bytes);
            let _ = decode_status(p, &bytes);
            let mut d = StreamDecoder::<256>::new(p);
            let mut rest = &bytes[..];
            let mut guard = 0;
            while !rest.is_empty() {
                let n = d.push(rest);
                rest = &rest[n..];
                while let Some(r) = d.next_frame() {
                    if let Ok(f) = r { let _ = f.params.len(); }
                    guard += 1;
                    prop_assert!(guard < 10_000, "decoder loops");
                }
                if n == 0 { d.clear(); }
            }
        }
        let _ = v2::decode_fast_entry(&bytes, v2::FAST_FIRST_OFFSET, 4);
    }

    #[test]
    fn v1_round_trip(id in 0u8..=253, inst in any::<u8>(), params in proptest::collection::vec(any::<u8>(), 0..=253)) {
        let mut b = [0u8; 300];
        let n = v1::encode(&mut b, id, inst, &params).unwrap();
        let (f, used) = v1::decode_frame(&b[..n]).unwrap();
        prop_assert_eq!(used, n);
        prop_assert_eq!((f.id, f.instruction), (id, inst));
        prop_assert_eq!(f.params.as_slice().unwrap(), &params[..]);
    }

    #[test]
    fn v2_round_trip_with_stuffing(
        id in 0u8..=252,
        inst in 1u8..0x55,
        params in proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFD), Just(0x00), any::<u8>()], 0..200),
    ) {
        let mut b = [0u8; 600];
        let n = v2::encode(&mut b, id, inst, &params).unwrap();
        let (f, used) = v2::decode_frame(&b[..n]).unwrap();
        prop_assert_eq!(used, n);
        prop_assert_eq!((f.id, f.instruction), (id, inst));
        let got: Vec<u8> = f.params.iter().collect();
        prop_assert_eq!(&got, &params);
        prop_assert_eq!(f.params.len(), params.len());
        prop_assert!(!f.params.sent_unstuffed());
        // No header pattern inside a stuffed packet body.
        let body = &b[7..n - 2];
        prop_assert!(!body.windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]));
    }

    #[test]
    fn v2_status_round_trip(id in 0u8..=252, err in any::<u8>(), data in proptest::collection::vec(any::<u8>(), 0..64)) {
        let mut b = [0u8; 200];
        let n = v2::encode_status(&mut b, id, err, &data).unwrap();
        let (s, _) = v2::decode_status(&b[..n]).unwrap();
        prop_assert_eq!((s.id, s.error), (id, err));
        prop_assert_eq!(s.params.iter().collect::<Vec<_>>(), data);
    }

    #[test]
    fn stream_finds_packets_between_garbage(
        garbage in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..20), 1..6),
        ids in proptest::collection::vec(0u8..=252, 1..6),
    ) {
        for p in [Protocol::V1, Protocol::V2] {
            let mut stream = Vec::new();
            let mut b = [0u8; 64];
            for (k, &id) in ids.iter().enumerate() {
                stream.extend_from_slice(&garbage[k % garbage.len()]);
                let n = match p {
                    Protocol::V1 => v1::encode_status(&mut b, id, 0, &[id, 7]).unwrap(),
                    Protocol::V2 => v2::encode_status(&mut b, id, 0, &[id, 7]).unwrap(),
                };
                stream.extend_from_slice(&b[..n]);
            }
            let mut d = StreamDecoder::<1024>::new(p);
            d.push(&stream);
            let mut found = Vec::new();
            let mut guard = 0;
            while let Some(r) = d.next_frame() {
                guard += 1;
                prop_assert!(guard < 1000);
                if let Ok(f) = r {
                    let data: Vec<u8> = f.params.iter().collect();
                    let data = if p == Protocol::V2 { data[1..].to_vec() } else { data };
                    if data == [f.id, 7] { found.push(f.id); }
                }
            }
            // Garbage may hide a packet only by forming a header that swallows it; every
            // packet after clean garbage is found. Here: every ID is found in order when
            // the garbage has no 0xFF (no false header).
            if garbage.iter().all(|g| !g.contains(&0xFF)) {
                prop_assert_eq!(&found, &ids);
            } else {
                // A false header may swallow a packet, but nothing is invented.
                let mut it = ids.iter();
                prop_assert!(found.iter().all(|f| it.any(|i| i == f)), "{found:?} not a subsequence of {ids:?}");
            }
        }
    }

    #[test]
    fn fast_reply_round_trip(blocks in proptest::collection::vec((0u8..=252, any::<u8>(), proptest::collection::vec(any::<u8>(), 4)), 1..6)) {
        let mut b = [0u8; 256];
        let total: usize = blocks.iter().map(|x| x.2.len()).sum();
        let mut w = v2::FastStatusWriter::new(&mut b, blocks.len(), total).unwrap();
        for (id, e, d) in &blocks { w.push(*id, *e, d).unwrap(); }
        let n = w.finish().unwrap();
        let (f, _) = v2::decode_frame(&b[..n]).unwrap();
        let mut off = v2::FAST_FIRST_OFFSET;
        for (id, e, d) in &blocks {
            let (entry, next) = v2::decode_fast_entry(f.raw, off, d.len()).unwrap();
            prop_assert_eq!((entry.id, entry.error, entry.data), (*id, *e, &d[..]));
            off = next;
        }
        prop_assert_eq!(off, n);
    }
}
