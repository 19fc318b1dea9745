//! Protocol 2.0: `FF FF FD 00 ID LEN_L LEN_H INST PARAMS.. CRC_L CRC_H`, LEN = bytes after
//! it (instruction, parameters, CRC), CRC-16/BUYPASS over header..last parameter, and byte
//! stuffing: after each `FF FF FD` in the instruction and parameters an extra `FD` is sent.
//!
//! ```
//! use arm_hw::protocol::v2;
//! let mut buf = [0u8; 16];
//! let n = v2::encode_ping(&mut buf, 1).unwrap();
//! let (frame, used) = v2::decode_frame(&buf[..n]).unwrap();
//! assert_eq!((frame.id, frame.instruction, used), (1, 0x01, n));
//! ```

use super::{
    BROADCAST_ID, BulkReadEntry, BulkWriteEntry, CodecError, Frame, Params, Status,
    instruction as ins, out_slice, stuff_step,
};

/// The status error byte of Protocol 2.0: bit 7 is the hardware alert (read Hardware Error
/// Status), bits 0-6 an error number.
pub mod error {
    /// The servo has a hardware error (see its Hardware Error Status register).
    pub const ALERT: u8 = 0x80;
    /// Mask of the error number.
    pub const NUMBER_MASK: u8 = 0x7F;
    /// The instruction failed.
    pub const RESULT_FAIL: u8 = 1;
    /// Undefined instruction, or action without reg write.
    pub const INSTRUCTION: u8 = 2;
    /// The instruction packet's CRC was wrong.
    pub const CRC: u8 = 3;
    /// The value is outside the register's range.
    pub const DATA_RANGE: u8 = 4;
    /// The data is shorter than the register.
    pub const DATA_LENGTH: u8 = 5;
    /// The value exceeds a limit.
    pub const DATA_LIMIT: u8 = 6;
    /// Read-only or undefined address, or an EEPROM write while torque is on.
    pub const ACCESS: u8 = 7;
}

/// Header bytes of every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// Bytes of a packet around its (stuffed) parameters: header 4, ID, LEN 2, INST, CRC 2.
pub const OVERHEAD: usize = 10;
/// Offset of the first servo's block in a fast sync/bulk read reply.
pub const FAST_FIRST_OFFSET: usize = 8;
/// Parameters of the Clear instruction that reset the multi-turn count.
pub const CLEAR_MULTI_TURN: [u8; 5] = [0x01, 0x44, 0x58, 0x4C, 0x22];

// Slice-by-16 tables: a 4-servo sync write is CRC-bound.
const CRC16: crc::Crc<u16, crc::Table<16>> =
    crc::Crc::<u16, crc::Table<16>>::new(&crc::CRC_16_UMTS);

/// CRC-16/BUYPASS (polynomial 0x8005, init 0, not reflected), as Protocol 2.0 uses.
#[must_use]
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

fn check_id(id: u8) -> Result<(), CodecError> {
    if id > 252 && id != BROADCAST_ID {
        Err(CodecError::InvalidArgument {
            reason: "servo ID must be 0..=252, or 254 for broadcast",
        })
    } else {
        Ok(())
    }
}

/// Writes parameter bytes, stuffing as it goes.
pub(super) struct Writer<'b> {
    buf: &'b mut [u8],
    pos: usize,
    m: u8,
    stuff: bool,
}

impl Writer<'_> {
    /// Append one byte as it is (room for the CRC is checked at the end).
    #[inline]
    fn push(&mut self, b: u8) -> Result<(), CodecError> {
        let available = self.buf.len();
        let slot = self
            .buf
            .get_mut(self.pos)
            .ok_or(CodecError::BufferTooSmall {
                needed: self.pos + 3,
                available,
            })?;
        *slot = b;
        self.pos += 1;
        Ok(())
    }

    #[inline]
    fn put(&mut self, b: u8) -> Result<(), CodecError> {
        self.push(b)?;
        if self.stuff {
            self.m = stuff_step(self.m, b);
            if self.m == 3 {
                self.m = 0;
                self.push(0xFD)?;
            }
        }
        Ok(())
    }

    pub(super) fn put_all(&mut self, bytes: &[u8]) -> Result<(), CodecError> {
        // Without 0xFF no pattern can complete (unless one is pending): copy at once.
        if !(bytes.is_empty() || bytes.contains(&0xFF) || self.m == 2 && bytes[0] == 0xFD) {
            let end = self.pos + bytes.len();
            let available = self.buf.len();
            self.buf
                .get_mut(self.pos..end)
                .ok_or(CodecError::BufferTooSmall {
                    needed: end + 2,
                    available,
                })?
                .copy_from_slice(bytes);
            self.pos = end;
            self.m = 0;
            return Ok(());
        }
        bytes.iter().try_for_each(|&b| self.put(b))
    }

    fn put_u16(&mut self, v: u16) -> Result<(), CodecError> {
        self.put_all(&v.to_le_bytes())
    }
}

/// Write the header, ID and instruction of a packet of at least `needed` bytes (the
/// length field is left to the caller).
fn put_header(buf: &mut [u8], needed: usize, id: u8, inst: u8) -> Result<(), CodecError> {
    let out = out_slice(buf, needed)?;
    out[..4].copy_from_slice(&HEADER);
    out[4] = id;
    out[7] = inst;
    Ok(())
}

pub(super) fn encode_with(
    buf: &mut [u8],
    id: u8,
    inst: u8,
    stuff: bool,
    fill: impl FnOnce(&mut Writer<'_>) -> Result<(), CodecError>,
) -> Result<usize, CodecError> {
    check_id(id)?;
    put_header(buf, OVERHEAD, id, inst)?;
    let mut w = Writer {
        buf,
        pos: 8,
        m: 0,
        stuff,
    };
    fill(&mut w)?;
    let pos = w.pos;
    let len = pos - 8 + 3;
    let len16 = u16::try_from(len).map_err(|_| CodecError::TooLong {
        len: pos - 8,
        max: 65532,
    })?;
    let total = pos + 2;
    if buf.len() < total {
        return Err(CodecError::BufferTooSmall {
            needed: total,
            available: buf.len(),
        });
    }
    buf[5..7].copy_from_slice(&len16.to_le_bytes());
    let crc = crc16(&buf[..pos]);
    buf[pos..total].copy_from_slice(&crc.to_le_bytes());
    Ok(total)
}

/// Encode any instruction with its parameters (stuffed as the protocol requires).
///
/// # Errors
/// [`CodecError::BufferTooSmall`], an invalid ID.
pub fn encode(buf: &mut [u8], id: u8, inst: u8, params: &[u8]) -> Result<usize, CodecError> {
    encode_with(buf, id, inst, true, |w| w.put_all(params))
}

/// Encode without byte stuffing, as ROBOTIS's Python SDK 4.1.0 does (not conforming; for
/// tests of receivers that must cope with it).
///
/// # Errors
/// As [`encode`].
pub fn encode_unstuffed(
    buf: &mut [u8],
    id: u8,
    inst: u8,
    params: &[u8],
) -> Result<usize, CodecError> {
    encode_with(buf, id, inst, false, |w| w.put_all(params))
}

/// Ping (broadcast ping: every servo answers, in ID order).
///
/// # Errors
/// As [`encode`].
pub fn encode_ping(buf: &mut [u8], id: u8) -> Result<usize, CodecError> {
    encode(buf, id, ins::PING, &[])
}

/// Read `len` bytes at `address`.
///
/// # Errors
/// As [`encode`].
pub fn encode_read(buf: &mut [u8], id: u8, address: u16, len: u16) -> Result<usize, CodecError> {
    encode_with(buf, id, ins::READ, true, |w| {
        w.put_u16(address)?;
        w.put_u16(len)
    })
}

fn encode_addr_data(
    buf: &mut [u8],
    id: u8,
    inst: u8,
    address: u16,
    data: &[u8],
) -> Result<usize, CodecError> {
    if data.is_empty() {
        return Err(CodecError::InvalidArgument {
            reason: "a write needs at least one data byte",
        });
    }
    encode_with(buf, id, inst, true, |w| {
        w.put_u16(address)?;
        w.put_all(data)
    })
}

/// Write `data` at `address`.
///
/// # Errors
/// As [`encode`]; empty data.
pub fn encode_write(
    buf: &mut [u8],
    id: u8,
    address: u16,
    data: &[u8],
) -> Result<usize, CodecError> {
    encode_addr_data(buf, id, ins::WRITE, address, data)
}

/// Reg write: held until an action.
///
/// # Errors
/// As [`encode_write`].
pub fn encode_reg_write(
    buf: &mut [u8],
    id: u8,
    address: u16,
    data: &[u8],
) -> Result<usize, CodecError> {
    encode_addr_data(buf, id, ins::REG_WRITE, address, data)
}

/// Action: carry out held reg writes.
///
/// # Errors
/// As [`encode`].
pub fn encode_action(buf: &mut [u8], id: u8) -> Result<usize, CodecError> {
    encode(buf, id, ins::ACTION, &[])
}

/// Factory reset; `mode` 0xFF resets everything, 0x01 all but the ID, 0x02 all but the
/// ID and baud rate.
///
/// # Errors
/// As [`encode`]; another mode.
pub fn encode_factory_reset(buf: &mut [u8], id: u8, mode: u8) -> Result<usize, CodecError> {
    if !matches!(mode, 0xFF | 0x01 | 0x02) {
        return Err(CodecError::InvalidArgument {
            reason: "factory reset mode must be 0xFF, 0x01 or 0x02",
        });
    }
    encode(buf, id, ins::FACTORY_RESET, &[mode])
}

/// Reboot.
///
/// # Errors
/// As [`encode`].
pub fn encode_reboot(buf: &mut [u8], id: u8) -> Result<usize, CodecError> {
    encode(buf, id, ins::REBOOT, &[])
}

/// Clear (e.g. [`CLEAR_MULTI_TURN`]).
///
/// # Errors
/// As [`encode`].
pub fn encode_clear(buf: &mut [u8], id: u8, params: &[u8; 5]) -> Result<usize, CodecError> {
    encode(buf, id, ins::CLEAR, params)
}

fn check_ids(ids: &[u8]) -> Result<(), CodecError> {
    if ids.is_empty() || ids.iter().any(|&id| id > 252) {
        return Err(CodecError::InvalidArgument {
            reason: "give at least one servo ID, each 0..=252",
        });
    }
    Ok(())
}

fn encode_sync_read_inst(
    buf: &mut [u8],
    inst: u8,
    address: u16,
    len: u16,
    ids: &[u8],
) -> Result<usize, CodecError> {
    check_ids(ids)?;
    if len == 0 {
        return Err(CodecError::InvalidArgument {
            reason: "sync read length must be > 0",
        });
    }
    encode_with(buf, BROADCAST_ID, inst, true, |w| {
        w.put_u16(address)?;
        w.put_u16(len)?;
        w.put_all(ids)
    })
}

/// Sync read: `len` bytes at `address` from each servo; each replies with its own status
/// packet, in the order of `ids`.
///
/// # Errors
/// As [`encode`]; no IDs, `len` 0.
pub fn encode_sync_read(
    buf: &mut [u8],
    address: u16,
    len: u16,
    ids: &[u8],
) -> Result<usize, CodecError> {
    encode_sync_read_inst(buf, ins::SYNC_READ, address, len, ids)
}

/// Fast sync read: as [`encode_sync_read`], answered by one packet (see
/// [`decode_fast_entry`]).
///
/// # Errors
/// As [`encode_sync_read`].
pub fn encode_fast_sync_read(
    buf: &mut [u8],
    address: u16,
    len: u16,
    ids: &[u8],
) -> Result<usize, CodecError> {
    encode_sync_read_inst(buf, ins::FAST_SYNC_READ, address, len, ids)
}

/// Sync write: `len` bytes at `address` on each servo; `data` holds `ids.len() * len`
/// bytes, servo after servo. No reply.
///
/// # Errors
/// As [`encode`]; `data` of the wrong length, no IDs, `len` 0.
pub fn encode_sync_write(
    buf: &mut [u8],
    address: u16,
    len: u16,
    ids: &[u8],
    data: &[u8],
) -> Result<usize, CodecError> {
    check_ids(ids)?;
    let l = usize::from(len);
    if l == 0 || data.len() != ids.len() * l {
        return Err(CodecError::InvalidArgument {
            reason: "sync write needs len > 0 and ids.len() * len data bytes",
        });
    }
    encode_with(buf, BROADCAST_ID, ins::SYNC_WRITE, true, |w| {
        w.put_u16(address)?;
        w.put_u16(len)?;
        for (&id, chunk) in ids.iter().zip(data.chunks_exact(l)) {
            w.put(id)?;
            w.put_all(chunk)?;
        }
        Ok(())
    })
}

fn encode_bulk_read_inst(
    buf: &mut [u8],
    inst: u8,
    entries: &[BulkReadEntry],
) -> Result<usize, CodecError> {
    if entries.is_empty() || entries.iter().any(|e| e.id > 252 || e.len == 0) {
        return Err(CodecError::InvalidArgument {
            reason: "bulk read needs servos with IDs 0..=252 and lengths > 0",
        });
    }
    encode_with(buf, BROADCAST_ID, inst, true, |w| {
        for e in entries {
            w.put(e.id)?;
            w.put_u16(e.address)?;
            w.put_u16(e.len)?;
        }
        Ok(())
    })
}

/// Bulk read: a different range from each servo, one status packet each, in order.
///
/// # Errors
/// As [`encode`]; no entries, an ID above 252, a zero length.
pub fn encode_bulk_read(buf: &mut [u8], entries: &[BulkReadEntry]) -> Result<usize, CodecError> {
    encode_bulk_read_inst(buf, ins::BULK_READ, entries)
}

/// Fast bulk read: as [`encode_bulk_read`], answered by one packet.
///
/// # Errors
/// As [`encode_bulk_read`].
pub fn encode_fast_bulk_read(
    buf: &mut [u8],
    entries: &[BulkReadEntry],
) -> Result<usize, CodecError> {
    encode_bulk_read_inst(buf, ins::FAST_BULK_READ, entries)
}

/// Bulk write: a different range on each servo. No reply.
///
/// # Errors
/// As [`encode`]; no entries, an ID above 252, empty or over-long data.
pub fn encode_bulk_write(
    buf: &mut [u8],
    entries: &[BulkWriteEntry<'_>],
) -> Result<usize, CodecError> {
    if entries.is_empty()
        || entries
            .iter()
            .any(|e| e.id > 252 || e.data.is_empty() || e.data.len() > 0xFFFF)
    {
        return Err(CodecError::InvalidArgument {
            reason: "bulk write needs servos with IDs 0..=252 and 1..=65535 data bytes",
        });
    }
    encode_with(buf, BROADCAST_ID, ins::BULK_WRITE, true, |w| {
        for e in entries {
            w.put(e.id)?;
            w.put_u16(e.address)?;
            w.put_u16(e.data.len() as u16)?;
            w.put_all(e.data)?;
        }
        Ok(())
    })
}

/// A status packet: `error` is the alert bit | error number ([`error`]).
///
/// # Errors
/// As [`encode`].
pub fn encode_status(buf: &mut [u8], id: u8, error: u8, data: &[u8]) -> Result<usize, CodecError> {
    encode_with(buf, id, ins::STATUS, true, |w| {
        w.put(error)?;
        w.put_all(data)
    })
}

/// Builds the single reply to a fast sync read or fast bulk read: each servo appends its
/// block `ERR ID DATA CRC`, where each CRC is the running CRC of the packet so far and the
/// last one is the packet's CRC. Blocks are not stuffed.
#[derive(Debug)]
pub struct FastStatusWriter<'b> {
    buf: &'b mut [u8],
    pos: usize,
    total: usize,
}

impl<'b> FastStatusWriter<'b> {
    /// Start a reply with `count` blocks and `data_total` data bytes in all.
    ///
    /// # Errors
    /// [`CodecError::BufferTooSmall`], [`CodecError::TooLong`], `count` 0.
    pub fn new(buf: &'b mut [u8], count: usize, data_total: usize) -> Result<Self, CodecError> {
        if count == 0 {
            return Err(CodecError::InvalidArgument {
                reason: "a fast reply needs at least one servo",
            });
        }
        let len = 1 + 4 * count + data_total;
        let len16 = u16::try_from(len).map_err(|_| CodecError::TooLong { len, max: 65535 })?;
        let total = 7 + len;
        put_header(buf, total, BROADCAST_ID, ins::STATUS)?;
        buf[5..7].copy_from_slice(&len16.to_le_bytes());
        Ok(FastStatusWriter {
            buf,
            pos: FAST_FIRST_OFFSET,
            total,
        })
    }

    /// Append one servo's block.
    ///
    /// # Errors
    /// [`CodecError::InvalidArgument`] if the block does not fit the announced sizes.
    pub fn push(&mut self, id: u8, error: u8, data: &[u8]) -> Result<(), CodecError> {
        let end = self.pos + 2 + data.len() + 2;
        if end > self.total {
            return Err(CodecError::InvalidArgument {
                reason: "fast reply block larger than announced",
            });
        }
        self.buf[self.pos] = error;
        self.buf[self.pos + 1] = id;
        self.buf[self.pos + 2..end - 2].copy_from_slice(data);
        let crc = crc16(&self.buf[..end - 2]);
        self.buf[end - 2..end].copy_from_slice(&crc.to_le_bytes());
        self.pos = end;
        Ok(())
    }

    /// Bytes written so far (a servo that fails to answer leaves the reply cut here).
    #[must_use]
    pub fn written(&self) -> usize {
        self.pos
    }

    /// Finish; returns the packet length.
    ///
    /// # Errors
    /// [`CodecError::InvalidArgument`] if fewer bytes were pushed than announced.
    pub fn finish(self) -> Result<usize, CodecError> {
        if self.pos != self.total {
            return Err(CodecError::InvalidArgument {
                reason: "fast reply shorter than announced",
            });
        }
        Ok(self.total)
    }
}

/// One servo's block in a fast sync/bulk read reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FastEntry<'a> {
    /// The servo.
    pub id: u8,
    /// Its error byte (as in a status packet).
    pub error: u8,
    /// Its data.
    pub data: &'a [u8],
}

/// Decode the block at `offset` (first: [`FAST_FIRST_OFFSET`]) of a fast reply `packet`
/// (the whole frame, header included) holding `data_len` data bytes; returns it and the
/// offset of the next block.
///
/// # Errors
/// [`CodecError::Incomplete`] if the packet ends early, [`CodecError::Crc`] on a bad
/// block CRC, [`CodecError::NotStatus`] for another packet kind.
pub fn decode_fast_entry(
    packet: &[u8],
    offset: usize,
    data_len: usize,
) -> Result<(FastEntry<'_>, usize), CodecError> {
    if packet.len() < FAST_FIRST_OFFSET || packet[..4] != HEADER {
        return Err(CodecError::BadHeader);
    }
    if packet[7] != ins::STATUS {
        return Err(CodecError::NotStatus {
            instruction: packet[7],
        });
    }
    let end = offset.saturating_add(4).saturating_add(data_len);
    if offset < FAST_FIRST_OFFSET || end > packet.len() {
        return Err(CodecError::Incomplete { needed: end });
    }
    let computed = crc16(&packet[..end - 2]);
    let received = u16::from_le_bytes([packet[end - 2], packet[end - 1]]);
    if computed != received {
        return Err(CodecError::Crc { computed, received });
    }
    Ok((
        FastEntry {
            error: packet[offset],
            id: packet[offset + 1],
            data: &packet[offset + 2..end - 2],
        },
        end,
    ))
}

/// Decode the packet at the start of `buf`; returns it and its length in bytes.
///
/// # Errors
/// [`CodecError::Incomplete`] when more bytes are needed, [`CodecError::BadHeader`],
/// [`CodecError::BadLength`], [`CodecError::Crc`].
pub fn decode_frame(buf: &[u8]) -> Result<(Frame<'_>, usize), CodecError> {
    let k = buf.len().min(4);
    if buf[..k] != HEADER[..k] {
        return Err(CodecError::BadHeader);
    }
    if buf.len() < 7 {
        return Err(CodecError::Incomplete { needed: OVERHEAD });
    }
    let id = buf[4];
    if id == 0xFF || id == 0xFD {
        return Err(CodecError::BadHeader);
    }
    let len = usize::from(u16::from_le_bytes([buf[5], buf[6]]));
    if len < 3 {
        return Err(CodecError::BadLength { len });
    }
    let total = 7 + len;
    if buf.len() < total {
        return Err(CodecError::Incomplete { needed: total });
    }
    let computed = crc16(&buf[..total - 2]);
    let received = u16::from_le_bytes([buf[total - 2], buf[total - 1]]);
    if computed != received {
        return Err(CodecError::Crc { computed, received });
    }
    let frame = Frame {
        id,
        instruction: buf[7],
        params: Params::stuffed(&buf[8..total - 2]),
        raw: &buf[..total],
    };
    Ok((frame, total))
}

/// Decode a status packet at the start of `buf`: the error byte split from the data.
///
/// # Errors
/// As [`decode_frame`]; [`CodecError::NotStatus`] for an instruction packet.
pub fn decode_status(buf: &[u8]) -> Result<(Status<'_>, usize), CodecError> {
    let (f, n) = decode_frame(buf)?;
    if f.instruction != ins::STATUS {
        return Err(CodecError::NotStatus {
            instruction: f.instruction,
        });
    }
    let error = f
        .params
        .raw()
        .first()
        .copied()
        .ok_or(CodecError::BadLength { len: 3 })?;
    Ok((
        Status {
            id: f.id,
            error,
            params: f.params.skip(1),
            raw: f.raw,
        },
        n,
    ))
}

/// Where the next packet header can start in `buf` (`FF FF FD 00`, or a prefix of it at
/// the very end).
#[must_use]
pub fn find_header(buf: &[u8]) -> Option<usize> {
    (0..buf.len()).find(|&i| {
        let rest = &buf[i..];
        let k = rest.len().min(4);
        rest[..k] == HEADER[..k]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stuffing_round_trip_and_unstuffed_sender() {
        let data = [0xFF, 0xFF, 0xFD, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01];
        let mut b = [0u8; 64];
        let n = encode_write(&mut b, 3, 116, &data).unwrap();
        // Two stuffing bytes added.
        assert_eq!(n, OVERHEAD + 2 + data.len() + 2);
        let (f, _) = decode_frame(&b[..n]).unwrap();
        let mut out = [0u8; 32];
        let k = f.params.copy_to(&mut out).unwrap();
        assert_eq!(
            &out[..k],
            &[116, 0, 0xFF, 0xFF, 0xFD, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01]
        );
        assert!(!f.params.sent_unstuffed());

        let n = encode_unstuffed(&mut b, 3, ins::WRITE, &[116, 0, 0xFF, 0xFF, 0xFD, 0x00]).unwrap();
        let (f, _) = decode_frame(&b[..n]).unwrap();
        assert!(f.params.sent_unstuffed());
        let k = f.params.copy_to(&mut out).unwrap();
        assert_eq!(&out[..k], &[116, 0, 0xFF, 0xFF, 0xFD, 0x00]);
    }

    #[test]
    fn fast_reply_blocks() {
        let mut b = [0u8; 64];
        let mut w = FastStatusWriter::new(&mut b, 2, 8).unwrap();
        w.push(1, 0, &[1, 2, 3, 4]).unwrap();
        w.push(2, 0x80, &[5, 6, 7, 8]).unwrap();
        let n = w.finish().unwrap();
        let (f, used) = decode_frame(&b[..n]).unwrap();
        assert_eq!((f.id, used), (BROADCAST_ID, n));
        let (e1, next) = decode_fast_entry(f.raw, FAST_FIRST_OFFSET, 4).unwrap();
        let (e2, end) = decode_fast_entry(f.raw, next, 4).unwrap();
        assert_eq!((e1.id, e1.error, e1.data), (1, 0, &[1u8, 2, 3, 4][..]));
        assert_eq!(
            (e2.id, e2.error, e2.data, end),
            (2, 0x80, &[5u8, 6, 7, 8][..], n)
        );
        let mut bad = b;
        bad[10] ^= 0x40;
        assert!(matches!(
            decode_fast_entry(&bad[..n], FAST_FIRST_OFFSET, 4),
            Err(CodecError::Crc { .. })
        ));
    }
}
