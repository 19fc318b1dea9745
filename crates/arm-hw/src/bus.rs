//! The bus: request/response transactions over a [`Transport`], with timeouts computed
//! from the wire, bounded retries and typed errors.

use std::time::Duration;

use crate::error::Error;
use crate::protocol::stream::StreamDecoder;
use crate::protocol::{
    BROADCAST_ID, BulkReadEntry, CodecError, Protocol, instruction as ins, v1, v2,
};
use crate::tables::{Model, Register};
use crate::transport::Transport;

/// Bus settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusConfig {
    /// Retries after a lost or corrupted packet (0 = try once).
    pub retries: u8,
    /// The servos' return delay (the longest on the bus); the AX-12A and XL430 default is
    /// 500 us.
    pub return_delay: Duration,
    /// Slack added to every reply timeout.
    pub margin: Duration,
    /// Whether writes are answered (Status Return Level 2, the default).
    pub write_replies: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            retries: 3,
            return_delay: Duration::from_micros(500),
            margin: Duration::from_micros(300),
            write_replies: true,
        }
    }
}

/// Counters of the bus's work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Transactions started (requests that expect replies).
    pub transactions: u64,
    /// Requests sent, retries included.
    pub attempts: u64,
    /// Transactions that failed at first and succeeded on a retry.
    pub recovered: u64,
    /// Transactions that failed after every retry.
    pub failed: u64,
    /// Timeouts seen (each attempt).
    pub timeouts: u64,
    /// Corrupted replies seen.
    pub corrupt: u64,
    /// Replies from an unexpected ID seen.
    pub wrong_id: u64,
    /// Instructions refused by a servo.
    pub servo_errors: u64,
    /// Packets sent without a reply (sync writes, broadcasts).
    pub unanswered_writes: u64,
    /// Echoes of our own requests received (an adapter with TX and RX bridged), skipped.
    pub echoes: u64,
}

/// A servo's answer to a ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ping {
    /// Its ID.
    pub id: u8,
    /// Its model number (Protocol 2.0 pings carry it).
    pub model_number: Option<u16>,
    /// Its firmware version (Protocol 2.0).
    pub firmware: Option<u8>,
}

/// A servo found by a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Found {
    /// Its ID.
    pub id: u8,
    /// The bus protocol it answered on.
    pub protocol: Protocol,
    /// The baud rate it answered at.
    pub baud: u32,
    /// Its model number.
    pub model_number: u16,
    /// The model, if this crate knows it.
    pub model: Option<Model>,
}

/// How to read one range from several servos.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroupRead {
    /// The fastest the protocol offers: fast sync read on 2.0, one read each on 1.0.
    Auto,
    /// One read instruction per servo.
    Each,
    /// Sync read (2.0 only).
    Sync,
    /// Fast sync read (2.0 only).
    FastSync,
}

/// A Dynamixel bus over a transport.
#[derive(Debug)]
pub struct Bus<T: Transport> {
    transport: T,
    protocol: Protocol,
    config: BusConfig,
    tx: Vec<u8>,
    rx: Vec<u8>,
    decoder: StreamDecoder<2048>,
    /// Bytes of the last request sent (`tx[..sent]`), to tell its echo.
    sent: usize,
    stats: BusStats,
    alarms: [u8; 256],
    pending_alarm: Option<(u8, u8)>,
}

/// Whether a Protocol 1.0 frame is the request `sent`, byte for byte
/// (`FF FF ID LEN INST PARAMS.. CHK`).
fn is_echo(sent: &[u8], id: u8, instruction: u8, params: &crate::protocol::Params<'_>) -> bool {
    let n = sent.len();
    n >= 6
        && id == sent[2]
        && instruction == sent[4]
        && params.len() == n - 6
        && params.iter().eq(sent[5..n - 1].iter().copied())
}

/// Where received data goes.
enum Sink<'a> {
    /// No data expected (write status, ping on 1.0).
    None,
    /// Exactly `out.len()` bytes.
    Exact(&'a mut [u8]),
}

fn v1_addr(address: u16) -> Result<u8, Error> {
    u8::try_from(address).map_err(|_| {
        Error::Encode(CodecError::InvalidArgument {
            reason: "Protocol 1.0 addresses are 0..=255",
        })
    })
}

fn v1_len(len: usize) -> Result<u8, Error> {
    u8::try_from(len).map_err(|_| {
        Error::Encode(CodecError::InvalidArgument {
            reason: "Protocol 1.0 lengths are 0..=255",
        })
    })
}

fn v2_len(len: usize) -> Result<u16, Error> {
    u16::try_from(len).map_err(|_| {
        Error::Encode(CodecError::InvalidArgument {
            reason: "Protocol 2.0 lengths are 0..=65535",
        })
    })
}

impl<T: Transport> Bus<T> {
    /// A bus speaking `protocol` over `transport`, default settings.
    pub fn new(transport: T, protocol: Protocol) -> Self {
        Self::with_config(transport, protocol, BusConfig::default())
    }

    /// A bus with explicit settings.
    pub fn with_config(transport: T, protocol: Protocol, config: BusConfig) -> Self {
        Bus {
            transport,
            protocol,
            config,
            tx: vec![0; 2048],
            sent: 0,
            rx: vec![0; 512],
            decoder: StreamDecoder::new(protocol),
            stats: BusStats::default(),
            alarms: [0; 256],
            pending_alarm: None,
        }
    }

    /// The protocol.
    pub fn protocol(&self) -> Protocol {
        self.protocol
    }

    /// Switch protocol (for scans).
    pub fn set_protocol(&mut self, protocol: Protocol) {
        self.protocol = protocol;
        self.decoder = StreamDecoder::new(protocol);
    }

    /// The settings.
    pub fn config(&self) -> &BusConfig {
        &self.config
    }

    /// Change the settings.
    pub fn config_mut(&mut self) -> &mut BusConfig {
        &mut self.config
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (e.g. to reach the simulator behind it).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Give the transport back.
    pub fn into_transport(self) -> T {
        self.transport
    }

    /// Counters.
    pub fn stats(&self) -> BusStats {
        self.stats
    }

    /// The alarm bits of the last status from `id` (1.0: the error byte's hardware bits;
    /// 2.0: the alert bit 0x80, details in Hardware Error Status).
    pub fn alarm(&self, id: u8) -> u8 {
        self.alarms[usize::from(id)]
    }

    /// The first alarm (servo, bits) seen since the last call, if any.
    pub fn take_alarm(&mut self) -> Option<(u8, u8)> {
        self.pending_alarm.take()
    }

    /// Seconds per byte on the wire.
    fn byte_time(&self) -> Duration {
        Duration::from_nanos(10_000_000_000 / u64::from(self.transport.baud().max(1)))
    }

    /// The timeout for a request of `n_tx` bytes answered by `replies` packets of
    /// `reply_bytes` bytes in all.
    pub fn timeout_for(&self, n_tx: usize, replies: usize, reply_bytes: usize) -> Duration {
        let b = self.byte_time();
        b * (n_tx + reply_bytes) as u32
            + self.config.return_delay * replies as u32
            + self.transport.latency()
            + self.config.margin
    }

    fn status_len(&self, data: usize) -> usize {
        match self.protocol {
            Protocol::V1 => v1::OVERHEAD + data,
            // One stuffing byte per three data bytes at worst.
            Protocol::V2 => v2::OVERHEAD + 1 + data + data / 3,
        }
    }

    fn note_alarm(&mut self, id: u8, bits: u8) {
        self.alarms[usize::from(id)] = bits;
        if bits != 0 && self.pending_alarm.is_none() {
            self.pending_alarm = Some((id, bits));
        }
    }

    /// Split a status error byte into a failure (Err) and alarm bits.
    fn check_status(&mut self, id: u8, error: u8) -> Result<(), Error> {
        let (fail, alarm) = match self.protocol {
            Protocol::V1 => (
                error & v1::error::INSTRUCTION_FAILED,
                error & v1::error::HARDWARE,
            ),
            Protocol::V2 => (error & v2::error::NUMBER_MASK, error & v2::error::ALERT),
        };
        self.note_alarm(id, alarm);
        if fail != 0 {
            self.stats.servo_errors += 1;
            return Err(Error::Servo {
                id,
                protocol: self.protocol,
                error,
            });
        }
        Ok(())
    }

    /// Wait for one status packet from `id` before `deadline`.
    fn recv_status(
        &mut self,
        id: u8,
        deadline: Duration,
        mut sink: Sink<'_>,
        started: Duration,
    ) -> Result<(), Error> {
        let mut wrong = None;
        let mut received = 0usize;
        loop {
            let got = match self.decoder.next_frame() {
                Some(Ok(f)) => {
                    let status = match self.protocol {
                        // An adapter that echoes what it sends (TX and RX bridged, a
                        // half-duplex converter without echo suppression): the request comes
                        // back first and would read as a status whose error byte is the
                        // instruction. Not for us: the servo's status follows.
                        Protocol::V1 if is_echo(&self.tx[..self.sent], f.id, f.instruction, &f.params) => {
                            self.stats.echoes += 1;
                            None
                        }
                        Protocol::V1 => Some((f.id, f.instruction)),
                        Protocol::V2 if f.instruction == ins::STATUS => {
                            f.params.get(0).map(|e| (f.id, e))
                        }
                        // An echo of a request (some adapters echo): not for us.
                        Protocol::V2 => None,
                    };
                    match status {
                        None => continue,
                        Some((sid, _)) if sid != id => {
                            wrong = Some(sid);
                            continue;
                        }
                        Some((sid, error)) => {
                            let params = if self.protocol == Protocol::V2 {
                                f.params.skip(1)
                            } else {
                                f.params
                            };
                            let mut bad = None;
                            match sink {
                                Sink::None => {}
                                Sink::Exact(ref mut out) => {
                                    let n = params.len();
                                    if n != out.len() || params.copy_to(out).is_err() {
                                        bad = Some(n);
                                    }
                                }
                            }
                            Some((sid, error, bad))
                        }
                    }
                }
                Some(Err(error)) => {
                    self.stats.corrupt += 1;
                    return Err(Error::Corrupt { id, error });
                }
                None => None,
            };
            if let Some((sid, error, bad)) = got {
                // A refused instruction has no data: report the refusal first.
                self.check_status(sid, error)?;
                if let Some(n) = bad {
                    let expected = match sink {
                        Sink::Exact(out) => out.len(),
                        Sink::None => 0,
                    };
                    self.stats.corrupt += 1;
                    return Err(Error::BadReply {
                        id,
                        expected,
                        got: n,
                    });
                }
                return Ok(());
            }
            let n = self.transport.read(&mut self.rx, deadline)?;
            if n == 0 {
                if let Some(got) = wrong {
                    self.stats.wrong_id += 1;
                    return Err(Error::WrongId { expected: id, got });
                }
                self.stats.timeouts += 1;
                let waited_us = (self.transport.now().saturating_sub(started)).as_micros() as u64;
                return Err(Error::Timeout {
                    id,
                    waited_us,
                    received,
                });
            }
            received += n;
            self.feed(n);
        }
    }

    /// Hand the first `n` received bytes to the decoder.
    fn feed(&mut self, n: usize) {
        let mut rest = &self.rx[..n];
        while !rest.is_empty() {
            let k = self.decoder.push(rest);
            rest = &rest[k..];
            if k == 0 {
                // Buffer full of garbage: start over.
                self.decoder.clear();
            }
        }
    }

    fn send(&mut self, n: usize) -> Result<(), Error> {
        self.transport.discard_input()?;
        self.decoder.clear();
        self.transport.write_all(&self.tx[..n])?;
        self.sent = n;
        Ok(())
    }

    /// Send `tx[..n]` and run `recv` until it succeeds, retrying transient failures.
    fn transact<R>(
        &mut self,
        n: usize,
        timeout: Duration,
        mut recv: impl FnMut(&mut Self, Duration, Duration) -> Result<R, Error>,
    ) -> Result<R, Error> {
        self.stats.transactions += 1;
        let mut attempt = 0u8;
        loop {
            self.stats.attempts += 1;
            let started = self.transport.now();
            self.send(n)?;
            let deadline = self.transport.now() + timeout;
            match recv(self, deadline, started) {
                Ok(r) => {
                    if attempt > 0 {
                        self.stats.recovered += 1;
                    }
                    return Ok(r);
                }
                Err(e) if e.is_transient() && attempt < self.config.retries => {
                    attempt += 1;
                    // Let the rest of a corrupted reply pass before asking again.
                    let quiet =
                        self.transport.now() + self.config.return_delay + self.byte_time() * 16;
                    self.transport.sleep_until(quiet);
                }
                Err(e) => {
                    self.stats.failed += 1;
                    return Err(e);
                }
            }
        }
    }

    fn encode(
        &mut self,
        f: impl FnOnce(&mut [u8]) -> Result<usize, CodecError>,
    ) -> Result<usize, Error> {
        f(&mut self.tx).map_err(Error::Encode)
    }

    /// Ping one servo.
    ///
    /// # Errors
    /// [`Error::Timeout`] if it does not answer, after the retries.
    pub fn ping(&mut self, id: u8) -> Result<Ping, Error> {
        let n = match self.protocol {
            Protocol::V1 => self.encode(|b| v1::encode_ping(b, id))?,
            Protocol::V2 => self.encode(|b| v2::encode_ping(b, id))?,
        };
        let data_len = if self.protocol == Protocol::V2 { 3 } else { 0 };
        let timeout = self.timeout_for(n, 1, self.status_len(data_len));
        let mut data = [0u8; 3];
        self.transact(n, timeout, |bus, deadline, started| {
            let sink = if data_len == 3 {
                Sink::Exact(&mut data)
            } else {
                Sink::None
            };
            bus.recv_status(id, deadline, sink, started)
        })?;
        Ok(match self.protocol {
            Protocol::V1 => Ping {
                id,
                model_number: None,
                firmware: None,
            },
            Protocol::V2 => Ping {
                id,
                model_number: Some(u16::from_le_bytes([data[0], data[1]])),
                firmware: Some(data[2]),
            },
        })
    }

    /// Ping every servo at once (Protocol 2.0): the answers in ID order.
    ///
    /// # Errors
    /// [`Error::Unsupported`] on Protocol 1.0; transport errors.
    pub fn broadcast_ping(&mut self) -> Result<Vec<Ping>, Error> {
        if self.protocol == Protocol::V1 {
            return Err(Error::Unsupported {
                what: "broadcast ping",
                protocol: self.protocol,
            });
        }
        let n = self.encode(|b| v2::encode_ping(b, BROADCAST_ID))?;
        self.send(n)?;
        let deadline = self.transport.now() + self.timeout_for(n, 253, 253 * self.status_len(3));
        let mut found = Vec::new();
        loop {
            while let Some(r) = self.decoder.next_frame() {
                if let Ok(f) = r {
                    let mut d = [0u8; 4];
                    if f.instruction == ins::STATUS
                        && f.params.len() == 4
                        && f.params.copy_to(&mut d).is_ok()
                    {
                        found.push(Ping {
                            id: f.id,
                            model_number: Some(u16::from_le_bytes([d[1], d[2]])),
                            firmware: Some(d[3]),
                        });
                    }
                }
            }
            let k = self.transport.read(&mut self.rx, deadline)?;
            if k == 0 {
                break;
            }
            self.feed(k);
        }
        found.sort_by_key(|p| p.id);
        found.dedup_by_key(|p| p.id);
        Ok(found)
    }

    /// Find the servos among `ids` at the transport's baud rate (no retries: a missing
    /// servo costs one timeout).
    ///
    /// # Errors
    /// Transport errors only; servos that do not answer are simply not listed.
    pub fn scan(&mut self, ids: impl IntoIterator<Item = u8>) -> Result<Vec<Found>, Error> {
        let retries = self.config.retries;
        self.config.retries = 0;
        let mut found = Vec::new();
        let mut result = Ok(());
        for id in ids {
            if id >= BROADCAST_ID {
                continue;
            }
            match self.ping(id) {
                Ok(p) => {
                    let model_number = match p.model_number {
                        Some(m) => Some(m),
                        None => self.read_u16(id, 0).ok(),
                    };
                    if let Some(mn) = model_number {
                        found.push(Found {
                            id,
                            protocol: self.protocol,
                            baud: self.transport.baud(),
                            model_number: mn,
                            model: Model::from_model_number(mn),
                        });
                    }
                }
                Err(Error::Transport(e)) => {
                    result = Err(Error::Transport(e));
                    break;
                }
                Err(_) => {}
            }
        }
        self.config.retries = retries;
        result.map(|()| found)
    }

    /// Read `out.len()` bytes at `address` of servo `id`.
    ///
    /// # Errors
    /// [`Error::Timeout`], [`Error::Corrupt`], [`Error::WrongId`] after the retries;
    /// [`Error::Servo`] if the servo refuses (e.g. an address outside its table).
    pub fn read(&mut self, id: u8, address: u16, out: &mut [u8]) -> Result<(), Error> {
        let len = out.len();
        let n = match self.protocol {
            Protocol::V1 => {
                let (a, l) = (v1_addr(address)?, v1_len(len)?);
                self.encode(|b| v1::encode_read(b, id, a, l))?
            }
            Protocol::V2 => {
                let l = v2_len(len)?;
                self.encode(|b| v2::encode_read(b, id, address, l))?
            }
        };
        let timeout = self.timeout_for(n, 1, self.status_len(len));
        self.transact(n, timeout, |bus, deadline, started| {
            bus.recv_status(id, deadline, Sink::Exact(out), started)
        })
    }

    fn read_u16(&mut self, id: u8, address: u16) -> Result<u16, Error> {
        let mut b = [0u8; 2];
        self.read(id, address, &mut b)?;
        Ok(u16::from_le_bytes(b))
    }

    /// Read one register (sign-extended if signed).
    ///
    /// # Errors
    /// As [`Bus::read`].
    pub fn read_reg(&mut self, id: u8, reg: &Register) -> Result<i32, Error> {
        let mut b = [0u8; 4];
        let n = usize::from(reg.size);
        self.read(id, reg.address, &mut b[..n])?;
        Ok(reg.decode(&b[..n]))
    }

    /// Write `data` at `address` of servo `id` (broadcast: no reply).
    ///
    /// # Errors
    /// As [`Bus::read`]; [`Error::Servo`] if the servo refuses (read-only register, out of
    /// range, EEPROM with torque on).
    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), Error> {
        self.write_inst(id, address, data, false)
    }

    /// Hold a write until [`Bus::action`].
    ///
    /// # Errors
    /// As [`Bus::write`].
    pub fn reg_write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), Error> {
        self.write_inst(id, address, data, true)
    }

    fn write_inst(&mut self, id: u8, address: u16, data: &[u8], reg: bool) -> Result<(), Error> {
        let n = match self.protocol {
            Protocol::V1 => {
                let a = v1_addr(address)?;
                if reg {
                    self.encode(|b| v1::encode_reg_write(b, id, a, data))?
                } else {
                    self.encode(|b| v1::encode_write(b, id, a, data))?
                }
            }
            Protocol::V2 => {
                if reg {
                    self.encode(|b| v2::encode_reg_write(b, id, address, data))?
                } else {
                    self.encode(|b| v2::encode_write(b, id, address, data))?
                }
            }
        };
        self.finish_command(id, n)
    }

    /// Send `tx[..n]`; wait for the status when one is due.
    fn finish_command(&mut self, id: u8, n: usize) -> Result<(), Error> {
        if id == BROADCAST_ID || !self.config.write_replies {
            self.send(n)?;
            self.stats.unanswered_writes += 1;
            return Ok(());
        }
        let timeout = self.timeout_for(n, 1, self.status_len(0));
        self.transact(n, timeout, |bus, deadline, started| {
            bus.recv_status(id, deadline, Sink::None, started)
        })
    }

    /// Write one register.
    ///
    /// # Errors
    /// As [`Bus::write`].
    pub fn write_reg(&mut self, id: u8, reg: &Register, value: i32) -> Result<(), Error> {
        let b = reg.encode(value);
        self.write(id, reg.address, &b[..usize::from(reg.size)])
    }

    /// Carry out held reg writes (broadcast for all).
    ///
    /// # Errors
    /// As [`Bus::write`].
    pub fn action(&mut self, id: u8) -> Result<(), Error> {
        let n = match self.protocol {
            Protocol::V1 => self.encode(|b| v1::encode_action(b, id))?,
            Protocol::V2 => self.encode(|b| v2::encode_action(b, id))?,
        };
        self.finish_command(id, n)
    }

    /// Reboot a servo (clears X-series hardware errors; the AX-12A refuses).
    ///
    /// # Errors
    /// As [`Bus::write`].
    pub fn reboot(&mut self, id: u8) -> Result<(), Error> {
        let n = match self.protocol {
            Protocol::V1 => self.encode(|b| v1::encode_reboot(b, id))?,
            Protocol::V2 => self.encode(|b| v2::encode_reboot(b, id))?,
        };
        self.finish_command(id, n)
    }

    /// Factory reset (AX-12A: every register, so the servo comes back as ID 1 at 1 Mbps;
    /// X-series: every register but the ID and the baud rate).
    ///
    /// # Errors
    /// As [`Bus::write`].
    pub fn factory_reset(&mut self, id: u8) -> Result<(), Error> {
        let n = match self.protocol {
            Protocol::V1 => self.encode(|b| v1::encode_factory_reset(b, id))?,
            Protocol::V2 => self.encode(|b| v2::encode_factory_reset(b, id, 0x02))?,
        };
        self.finish_command(id, n)
    }

    /// Sync write: `len` bytes at `address` on each of `ids`, from `data` (servo after
    /// servo). No reply; not retried (nothing tells that it was lost).
    ///
    /// # Errors
    /// [`Error::Encode`] for inconsistent arguments; transport errors.
    pub fn sync_write(
        &mut self,
        address: u16,
        len: usize,
        ids: &[u8],
        data: &[u8],
    ) -> Result<(), Error> {
        let n = match self.protocol {
            Protocol::V1 => {
                let (a, l) = (v1_addr(address)?, v1_len(len)?);
                self.encode(|b| v1::encode_sync_write(b, a, l, ids, data))?
            }
            Protocol::V2 => {
                let l = v2_len(len)?;
                self.encode(|b| v2::encode_sync_write(b, address, l, ids, data))?
            }
        };
        self.send(n)?;
        self.stats.unanswered_writes += 1;
        Ok(())
    }

    /// Read `len` bytes at `address` from each of `ids` into `out` (`ids.len() * len`
    /// bytes, servo after servo).
    ///
    /// # Errors
    /// [`Error::Unsupported`] for sync modes on Protocol 1.0; as [`Bus::read`].
    pub fn read_group(
        &mut self,
        address: u16,
        len: usize,
        ids: &[u8],
        out: &mut [u8],
        mode: GroupRead,
    ) -> Result<(), Error> {
        if out.len() != ids.len() * len || ids.is_empty() || len == 0 {
            return Err(Error::Encode(CodecError::InvalidArgument {
                reason: "out must hold ids.len() * len bytes, len > 0",
            }));
        }
        let mode = match (mode, self.protocol) {
            (GroupRead::Auto, Protocol::V1) => GroupRead::Each,
            (GroupRead::Auto, Protocol::V2) => GroupRead::FastSync,
            (GroupRead::Sync | GroupRead::FastSync, Protocol::V1) => {
                return Err(Error::Unsupported {
                    what: "sync read",
                    protocol: Protocol::V1,
                });
            }
            (m, _) => m,
        };
        match mode {
            GroupRead::Each | GroupRead::Auto => {
                for (&id, chunk) in ids.iter().zip(out.chunks_exact_mut(len)) {
                    self.read(id, address, chunk)?;
                }
                Ok(())
            }
            GroupRead::Sync => self.sync_read_inst(false, address, len, ids, out),
            GroupRead::FastSync => self.sync_read_inst(true, address, len, ids, out),
        }
    }

    /// Sync read (Protocol 2.0): each servo answers with its own status, in order. The
    /// fast sync read, one packet carrying every servo's block, is
    /// [`Bus::read_group`] with [`GroupRead::FastSync`] (or [`GroupRead::Auto`]).
    ///
    /// # Errors
    /// As [`Bus::read_group`].
    pub fn sync_read(
        &mut self,
        address: u16,
        len: usize,
        ids: &[u8],
        out: &mut [u8],
    ) -> Result<(), Error> {
        self.sync_read_inst(false, address, len, ids, out)
    }

    fn sync_read_inst(
        &mut self,
        fast: bool,
        address: u16,
        len: usize,
        ids: &[u8],
        out: &mut [u8],
    ) -> Result<(), Error> {
        if self.protocol == Protocol::V1 {
            return Err(Error::Unsupported {
                what: if fast { "fast sync read" } else { "sync read" },
                protocol: Protocol::V1,
            });
        }
        let l = v2_len(len)?;
        if fast {
            let n = self.encode(|b| v2::encode_fast_sync_read(b, address, l, ids))?;
            let timeout = self.timeout_for(n, 1, 8 + ids.len() * (4 + len));
            let lens = vec![len; ids.len()];
            return self.transact(n, timeout, |bus, deadline, started| {
                bus.recv_fast(ids, &lens, out, deadline, started)
            });
        }
        let n = self.encode(|b| v2::encode_sync_read(b, address, l, ids))?;
        let timeout = self.timeout_for(n, ids.len(), ids.len() * self.status_len(len));
        self.transact(n, timeout, |bus, deadline, started| {
            for (&id, chunk) in ids.iter().zip(out.chunks_exact_mut(len)) {
                bus.recv_status(id, deadline, Sink::Exact(chunk), started)?;
            }
            Ok(())
        })
    }

    /// Bulk read (Protocol 2.0): a different range from each servo; `out` holds the
    /// ranges one after the other. With `fast`, one packet answers for all.
    ///
    /// # Errors
    /// As [`Bus::read_group`].
    pub fn bulk_read(
        &mut self,
        entries: &[BulkReadEntry],
        out: &mut [u8],
        fast: bool,
    ) -> Result<(), Error> {
        if self.protocol == Protocol::V1 {
            return Err(Error::Unsupported {
                what: "bulk read (the AX-12A has none)",
                protocol: Protocol::V1,
            });
        }
        let total: usize = entries.iter().map(|e| usize::from(e.len)).sum();
        if out.len() != total {
            return Err(Error::Encode(CodecError::InvalidArgument {
                reason: "out must hold the sum of the entries' lengths",
            }));
        }
        let n = if fast {
            self.encode(|b| v2::encode_fast_bulk_read(b, entries))?
        } else {
            self.encode(|b| v2::encode_bulk_read(b, entries))?
        };
        let ids: Vec<u8> = entries.iter().map(|e| e.id).collect();
        let lens: Vec<usize> = entries.iter().map(|e| usize::from(e.len)).collect();
        if fast {
            let timeout = self.timeout_for(n, 1, 8 + 4 * entries.len() + total);
            self.transact(n, timeout, |bus, deadline, started| {
                bus.recv_fast(&ids, &lens, out, deadline, started)
            })
        } else {
            let reply: usize = lens.iter().map(|&l| self.status_len(l)).sum();
            let timeout = self.timeout_for(n, entries.len(), reply);
            self.transact(n, timeout, |bus, deadline, started| {
                let mut rest = &mut out[..];
                for (&id, &l) in ids.iter().zip(&lens) {
                    let (chunk, tail) = rest.split_at_mut(l);
                    bus.recv_status(id, deadline, Sink::Exact(chunk), started)?;
                    rest = tail;
                }
                Ok(())
            })
        }
    }

    fn recv_fast(
        &mut self,
        ids: &[u8],
        lens: &[usize],
        out: &mut [u8],
        deadline: Duration,
        started: Duration,
    ) -> Result<(), Error> {
        let first = ids.first().copied().unwrap_or(BROADCAST_ID);
        let mut received = 0usize;
        loop {
            let mut done: Option<Result<Vec<(u8, u8)>, Error>> = None;
            match self.decoder.next_frame() {
                Some(Ok(f)) if f.id == BROADCAST_ID && f.instruction == ins::STATUS => {
                    let mut off = v2::FAST_FIRST_OFFSET;
                    let mut rest = &mut out[..];
                    let mut errs = Vec::with_capacity(ids.len());
                    let mut res = Ok(());
                    for (&id, &l) in ids.iter().zip(lens) {
                        match v2::decode_fast_entry(f.raw, off, l) {
                            Ok((e, next)) => {
                                if e.id != id {
                                    res = Err(Error::WrongId {
                                        expected: id,
                                        got: e.id,
                                    });
                                    break;
                                }
                                let (chunk, tail) = rest.split_at_mut(l);
                                chunk.copy_from_slice(e.data);
                                rest = tail;
                                errs.push((id, e.error));
                                off = next;
                            }
                            Err(error) => {
                                res = Err(Error::Corrupt { id, error });
                                break;
                            }
                        }
                    }
                    done = Some(res.map(|()| errs));
                }
                Some(Ok(_)) => continue,
                Some(Err(error)) => {
                    self.stats.corrupt += 1;
                    return Err(Error::Corrupt { id: first, error });
                }
                None => {}
            }
            if let Some(r) = done {
                let errs = r.inspect_err(|e| {
                    if matches!(e, Error::Corrupt { .. }) {
                        self.stats.corrupt += 1;
                    }
                })?;
                let mut first_err = Ok(());
                for (id, e) in errs {
                    if let Err(err) = self.check_status(id, e) {
                        if first_err.is_ok() {
                            first_err = Err(err);
                        }
                    }
                }
                return first_err;
            }
            let n = self.transport.read(&mut self.rx, deadline)?;
            if n == 0 {
                self.stats.timeouts += 1;
                let waited_us = (self.transport.now().saturating_sub(started)).as_micros() as u64;
                return Err(Error::Timeout {
                    id: first,
                    waited_us,
                    received,
                });
            }
            received += n;
            self.feed(n);
        }
    }
}

/// Scan `ids` at each of `bauds` with each of `protocols` over one transport; returns
/// every servo found and the transport. A protocol is not tried at a rate none of its
/// servos supports (Protocol 1.0 at 2 Mbps, say).
///
/// # Errors
/// [`Error::Baud`] at once for a rate no servo of any scanned protocol supports; transport
/// errors (a baud rate the adapter cannot do, a lost port).
pub fn scan_all<T: Transport>(
    mut transport: T,
    bauds: &[u32],
    protocols: &[Protocol],
    ids: core::ops::RangeInclusive<u8>,
) -> Result<(Vec<Found>, T), Error> {
    let supports = |baud: u32, protocol: Protocol| {
        Model::ALL
            .iter()
            .any(|m| m.protocol() == protocol && m.supports_baud(baud))
    };
    // Refuse a rate no servo has before trying any: at 1 bit/s each timeout lasts minutes.
    for &baud in bauds {
        if let Some(&protocol) = protocols.first()
            && !protocols.iter().any(|&p| supports(baud, p))
        {
            return Err(Error::Baud { baud, protocol });
        }
    }
    let mut found = Vec::new();
    for &baud in bauds {
        transport.set_baud(baud)?;
        for &p in protocols.iter().filter(|&&p| supports(baud, p)) {
            let mut bus = Bus::new(transport, p);
            let r = bus.scan(ids.clone());
            transport = bus.into_transport();
            found.extend(r?);
        }
    }
    Ok((found, transport))
}
