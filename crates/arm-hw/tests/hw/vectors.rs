//! The e-manual packet vectors of ../shared/vectors/dynamixel.json.

use arm_hw::protocol::{v1, v2};

use crate::common::{hex, vector, vectors};

#[test]
fn crc16_check_value() {
    let v = vectors();
    let input = v["crc16_check"]["input_ascii"].as_str().unwrap();
    let crc = u16::from_str_radix(v["crc16_check"]["crc"].as_str().unwrap(), 16).unwrap();
    assert_eq!(v2::crc16(input.as_bytes()), crc);
}

#[test]
fn protocol2_instructions_encode_as_the_manual() {
    let v = vectors();
    let mut b = [0u8; 64];
    let n = v2::encode_ping(&mut b, 1).unwrap();
    assert_eq!(&b[..n], &vector(&v, "protocol2", "ping_id1")[..]);
    let n = v2::encode_read(&mut b, 1, 132, 4).unwrap();
    assert_eq!(
        &b[..n],
        &vector(&v, "protocol2", "read_id1_addr132_len4")[..]
    );
    let data = [150u32.to_le_bytes(), 170u32.to_le_bytes()].concat();
    let n = v2::encode_sync_write(&mut b, 116, 4, &[1, 2], &data).unwrap();
    assert_eq!(
        &b[..n],
        &vector(&v, "protocol2", "sync_write_addr116_len4_id1_150_id2_170")[..]
    );
    let n = v2::encode_write(&mut b, 1, 116, &[0xFF, 0xFF, 0xFD, 0x00]).unwrap();
    assert_eq!(
        &b[..n],
        &vector(&v, "protocol2", "write_id1_addr116_data_FFFFFD00_stuffed")[..]
    );
}

#[test]
fn protocol2_status_packets_decode() {
    let v = vectors();
    let p = vector(&v, "protocol2", "ping_status_id1_model1030_fw38");
    let (s, n) = v2::decode_status(&p).unwrap();
    assert_eq!((s.id, s.error, n), (1, 0, p.len()));
    let d = s.params.as_slice().unwrap();
    assert_eq!((u16::from_le_bytes([d[0], d[1]]), d[2]), (1030, 38));
    let p = vector(&v, "protocol2", "read_status_id1_value166");
    let (s, _) = v2::decode_status(&p).unwrap();
    let d = s.params.as_slice().unwrap();
    assert_eq!(u32::from_le_bytes([d[0], d[1], d[2], d[3]]), 166);
    // Our own status encoder produces the same bytes.
    let mut b = [0u8; 32];
    let n = v2::encode_status(&mut b, 1, 0, &166u32.to_le_bytes()).unwrap();
    assert_eq!(&b[..n], &p[..]);
}

#[test]
fn stuffed_write_decodes_to_the_original_data() {
    let v = vectors();
    let p = vector(&v, "protocol2", "write_id1_addr116_data_FFFFFD00_stuffed");
    let (f, _) = v2::decode_frame(&p).unwrap();
    assert!(
        f.params.as_slice().is_none(),
        "a stuffing byte must be removed"
    );
    let mut out = [0u8; 16];
    let n = f.params.copy_to(&mut out).unwrap();
    assert_eq!(&out[..n], &hex("7400FFFFFD00")[..]);
}

#[test]
fn protocol1_ping_and_status() {
    let v = vectors();
    let mut b = [0u8; 16];
    let n = v1::encode_ping(&mut b, 1).unwrap();
    assert_eq!(&b[..n], &vector(&v, "protocol1", "ping_id1")[..]);
    let p = vector(&v, "protocol1", "ping_status_id1");
    let (s, n) = v1::decode_status(&p).unwrap();
    assert_eq!((s.id, s.error, s.params.len(), n), (1, 0, 0, p.len()));
}
