//! The e-manual packet vectors of ../shared/vectors/dynamixel.json.

use arm_hw::protocol::{
    BulkReadEntry, BulkWriteEntry, CodecError, Instruction, Protocol, decode_instruction, v1, v2,
};

use crate::common::{hex, vector, vectors};

/// The packet `encode` writes.
fn encoded(encode: impl FnOnce(&mut [u8]) -> Result<usize, CodecError>) -> Vec<u8> {
    let mut b = [0u8; 64];
    let n = encode(&mut b).unwrap();
    b[..n].to_vec()
}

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
    let manual = |name| vector(&v, "protocol2", name);
    assert_eq!(encoded(|b| v2::encode_ping(b, 1)), manual("ping_id1"));
    assert_eq!(
        encoded(|b| v2::encode_read(b, 1, 132, 4)),
        manual("read_id1_addr132_len4")
    );
    let data = [150u32.to_le_bytes(), 170u32.to_le_bytes()].concat();
    assert_eq!(
        encoded(|b| v2::encode_sync_write(b, 116, 4, &[1, 2], &data)),
        manual("sync_write_addr116_len4_id1_150_id2_170")
    );
    assert_eq!(
        encoded(|b| v2::encode_write(b, 1, 116, &[0xFF, 0xFF, 0xFD, 0x00])),
        manual("write_id1_addr116_data_FFFFFD00_stuffed")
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
    assert_eq!(
        encoded(|b| v2::encode_status(b, 1, 0, &166u32.to_le_bytes())),
        p
    );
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
    assert_eq!(
        encoded(|b| v1::encode_ping(b, 1)),
        vector(&v, "protocol1", "ping_id1")
    );
    let p = vector(&v, "protocol1", "ping_status_id1");
    let (s, n) = v1::decode_status(&p).unwrap();
    assert_eq!((s.id, s.error, s.params.len(), n), (1, 0, 0, p.len()));
}

// The packet examples of the ROBOTIS e-Manual, "DYNAMIXEL Protocol 2.0"
// (emanual.robotis.com/docs/en/dxl/protocol2): Fast Sync Read, Bulk Read, Fast Bulk Read
// and Bulk Write, instruction and status packets, byte for byte.

/// Fast Sync Read of Present Position (132, 4 bytes) from IDs 3, 7, 4 (XC330-T288).
const FAST_SYNC_READ: &str = "FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2";
/// Its one reply: 166, 2079 and 1023, one block per servo with running CRCs.
const FAST_SYNC_READ_REPLY: &str = "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 \
     00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E";
/// Bulk Read: Present Voltage (144, 2 bytes) of ID 1, Present Temperature (146, 1) of ID 2.
const BULK_READ: &str = "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05";
const BULK_READ_REPLY_1: &str = "FF FF FD 00 01 06 00 55 00 77 00 C3 69";
const BULK_READ_REPLY_2: &str = "FF FF FD 00 02 05 00 55 00 24 8B A9";
/// Fast Bulk Read: Present Position of ID 3, Present PWM (124, 2) of ID 7, Present
/// Temperature of ID 4.
const FAST_BULK_READ: &str = "FF FF FD 00 FE 12 00 9A 03 84 00 04 00 07 7C 00 02 00 04 92 00 01 00";
const FAST_BULK_READ_REPLY: &str = "FF FF FD 00 FE 14 00 55 00 03 A6 00 00 00 67 A4 \
     00 07 A5 01 24 74 00 04 1F D9 C1";
/// Bulk Write: Max Voltage Limit (32, 2 bytes) 160 on ID 1, Temperature Limit (31) 80 on 2.
const BULK_WRITE: &str = "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68";

/// The instruction a whole Protocol 2.0 packet carries.
fn decoded<'a>(packet: &'a [u8], scratch: &'a mut [u8]) -> Instruction<'a> {
    let (f, n) = v2::decode_frame(packet).unwrap();
    assert_eq!(n, packet.len());
    decode_instruction(Protocol::V2, &f, scratch).unwrap()
}

/// A packet's instruction encoded again, and its byte.
fn instruction_of(packet: &[u8]) -> (Vec<u8>, u8) {
    let (f, n) = v2::decode_frame(packet).unwrap();
    assert_eq!(n, packet.len());
    let mut scratch = [0u8; 64];
    let inst = decode_instruction(Protocol::V2, &f, &mut scratch).unwrap();
    let mut again = [0u8; 64];
    let m = inst.encode(Protocol::V2, f.id, &mut again).unwrap();
    (again[..m].to_vec(), inst.byte())
}

#[test]
fn fast_sync_read_as_the_manual() {
    let request = hex(FAST_SYNC_READ);
    let mut b = [0u8; 64];
    let n = v2::encode_fast_sync_read(&mut b, 132, 4, &[3, 7, 4]).unwrap();
    assert_eq!(&b[..n], &request[..]);
    let mut scratch = [0u8; 16];
    let Instruction::FastSyncRead(r) = decoded(&request, &mut scratch) else {
        panic!("not a fast sync read");
    };
    assert_eq!((r.address, r.len, r.ids), (132, 4, &[3, 7, 4][..]));

    let reply = hex(FAST_SYNC_READ_REPLY);
    let (f, n) = v2::decode_frame(&reply).unwrap();
    assert_eq!(n, reply.len());
    let mut off = v2::FAST_FIRST_OFFSET;
    let mut got = Vec::new();
    for _ in 0..3 {
        let (e, next) = v2::decode_fast_entry(f.raw, off, 4).unwrap();
        got.push((
            e.id,
            e.error,
            u32::from_le_bytes(e.data.try_into().unwrap()),
        ));
        off = next;
    }
    assert_eq!(got, [(3, 0, 166), (7, 0, 2079), (4, 0, 1023)]);
    // Our writer builds the same reply.
    let mut w = v2::FastStatusWriter::new(&mut b, 3, 12).unwrap();
    for (id, _, v) in got {
        w.push(id, 0, &v.to_le_bytes()).unwrap();
    }
    let n = w.finish().unwrap();
    assert_eq!(&b[..n], &reply[..]);
}

#[test]
fn bulk_read_as_the_manual() {
    let entries = [
        BulkReadEntry {
            id: 1,
            address: 144,
            len: 2,
        },
        BulkReadEntry {
            id: 2,
            address: 146,
            len: 1,
        },
    ];
    let request = hex(BULK_READ);
    assert_eq!(encoded(|b| v2::encode_bulk_read(b, &entries)), request);
    let mut scratch = [0u8; 16];
    let Instruction::BulkRead(r) = decoded(&request, &mut scratch) else {
        panic!("not a bulk read");
    };
    assert!(r.entries().eq(entries));
    let r1 = hex(BULK_READ_REPLY_1);
    let (s, _) = v2::decode_status(&r1).unwrap();
    assert_eq!(
        (s.id, s.error, s.params.as_slice().unwrap()),
        (1, 0, &[0x77, 0x00][..])
    );
    let r2 = hex(BULK_READ_REPLY_2);
    let (s, _) = v2::decode_status(&r2).unwrap();
    assert_eq!(
        (s.id, s.error, s.params.as_slice().unwrap()),
        (2, 0, &[36][..])
    );
    assert_eq!(instruction_of(&request), (request.clone(), 0x92));
}

#[test]
fn fast_bulk_read_as_the_manual() {
    let entries = [
        BulkReadEntry {
            id: 3,
            address: 132,
            len: 4,
        },
        BulkReadEntry {
            id: 7,
            address: 124,
            len: 2,
        },
        BulkReadEntry {
            id: 4,
            address: 146,
            len: 1,
        },
    ];
    let packet = encoded(|b| v2::encode_fast_bulk_read(b, &entries));
    // The manual prints the Fast Sync Read example's CRC (20 F2) under this packet too; the
    // bytes before the CRC are as printed.
    let request = hex(FAST_BULK_READ);
    assert_eq!(&packet[..packet.len() - 2], &request[..]);
    match instruction_of(&packet) {
        (again, 0x9A) => assert_eq!(again, packet),
        other => panic!("{other:?}"),
    }
    let reply = hex(FAST_BULK_READ_REPLY);
    let (f, n) = v2::decode_frame(&reply).unwrap();
    assert_eq!(n, reply.len());
    let (e3, next) = v2::decode_fast_entry(f.raw, v2::FAST_FIRST_OFFSET, 4).unwrap();
    let (e7, next) = v2::decode_fast_entry(f.raw, next, 2).unwrap();
    let (e4, end) = v2::decode_fast_entry(f.raw, next, 1).unwrap();
    assert_eq!(
        (e3.id, e3.data, e7.id, e7.data, e4.id, e4.data, end),
        (
            3,
            &[0xA6, 0, 0, 0][..],
            7,
            &[0xA5, 0x01][..],
            4,
            &[31][..],
            reply.len()
        )
    );
}

#[test]
fn bulk_write_as_the_manual() {
    let request = hex(BULK_WRITE);
    let entries = [
        BulkWriteEntry {
            id: 1,
            address: 32,
            data: &160u16.to_le_bytes(),
        },
        BulkWriteEntry {
            id: 2,
            address: 31,
            data: &[80],
        },
    ];
    assert_eq!(encoded(|b| v2::encode_bulk_write(b, &entries)), request);
    let mut scratch = [0u8; 16];
    let Instruction::BulkWrite(w) = decoded(&request, &mut scratch) else {
        panic!("not a bulk write");
    };
    assert!(w.entries().eq(entries));
}
