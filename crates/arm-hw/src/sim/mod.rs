//! A simulated Dynamixel bus: servos with real control tables, the wire's timing on a
//! virtual clock, a motion model driven by the arm's gravity, and seeded fault injection.
//!
//! [`ServoBus`] is the wire with its servos (bytes in, timed bytes out); [`SimTransport`]
//! puts it behind the [`Transport`] trait in-process, on a virtual clock; [`pty`] serves
//! it on a pseudo-terminal for real clients (Unix only).

mod line;
#[cfg(unix)]
pub mod pty;
mod servo;

pub use line::{Answer, Arrivals, Script, ScriptedTransport};
pub use servo::{Alarm, BOOT_TIME_S, Motion, SimServo, Stuck};

use std::time::Duration;

use arm_core::{ArmModel, Joints};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::protocol::stream::StreamDecoder;
use crate::protocol::{
    BROADCAST_ID, BulkReadEntry, CodecError, Instruction, Protocol, instruction as ins, v1, v2,
};
use crate::tables::{Model, TickMap};

/// Fault rates of the simulated wire and servos; all zero by default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Faults {
    /// Probability that a byte (either direction) is lost.
    pub drop_byte: f64,
    /// Probability that a byte (either direction) has one bit flipped.
    pub flip_bit: f64,
    /// Probability that a reply comes late (by `late_by_s`).
    pub late_reply: f64,
    /// How late a late reply is, s.
    pub late_by_s: f64,
    /// Probability that a reply is not sent at all.
    pub missing_reply: f64,
    /// Probability per status packet that the servo raises an overload alarm.
    pub overload: f64,
    /// Probability per status packet that the servo raises an overheating alarm.
    pub overheating: f64,
    /// Seed of the fault generator.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            drop_byte: 0.0,
            flip_bit: 0.0,
            late_reply: 0.0,
            late_by_s: 0.005,
            missing_reply: 0.0,
            overload: 0.0,
            overheating: 0.0,
            seed: 0x5EED,
        }
    }
}

/// How the servos sit in the arm: joint i is servo `ids[i]`, at joint angle `q_centre[i]`
/// when the servo reads `centre_ticks[i]`, turning by `directions[i]` (+1 or -1). A
/// mis-mounted arm has centres and directions other than the driver's default calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// Servo IDs, base to wrist.
    pub ids: [u8; 4],
    /// Servo reading (ticks) at `q_centre`.
    pub centre_ticks: [f64; 4],
    /// +1 or -1.
    pub directions: [f64; 4],
    /// Joint angles at the centre readings, rad.
    pub q_centre: [f64; 4],
}

impl Mount {
    /// The course arm mounted as the default calibration assumes.
    #[must_use]
    pub fn course(model: Model) -> Self {
        let c = f64::from(model.centre_ticks());
        Mount {
            ids: [1, 2, 3, 4],
            centre_ticks: [c; 4],
            directions: [1.0; 4],
            q_centre: [0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0],
        }
    }

    /// Joint `j`'s angle-to-ticks mapping for a `model` servo.
    #[must_use]
    pub fn tick_map(&self, j: usize, model: Model) -> TickMap {
        TickMap::new(
            model,
            self.centre_ticks[j],
            self.q_centre[j],
            self.directions[j],
        )
    }
}

/// The servos' power supply: its open-circuit voltage and its source resistance (supply,
/// cable and connectors), so that the voltage at the servos sags as they draw current.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supply {
    /// Open-circuit voltage, V (the course arm's supply: 12 V).
    pub volts: f64,
    /// Source resistance, ohm (0: a stiff supply).
    pub ohms: f64,
}

impl Default for Supply {
    fn default() -> Self {
        Supply {
            volts: 12.0,
            ohms: 0.0,
        }
    }
}

/// Joint torques that hold the arm against gravity, N m, at joint angles `q` (rad).
pub trait GravityModel: Send {
    /// g(q).
    fn gravity(&self, q: &Joints) -> Joints;
}

/// Gravity torques of an [`ArmModel`], from `arm_core::dynamics::gravity`.
#[derive(Debug, Clone, Copy)]
pub struct ArmGravity(pub ArmModel);

impl GravityModel for ArmGravity {
    fn gravity(&self, q: &Joints) -> Joints {
        arm_core::dynamics::gravity(&self.0, q)
    }
}

/// No gravity (servos on a bench).
#[derive(Debug, Clone, Copy)]
pub struct NoGravity;

impl GravityModel for NoGravity {
    fn gravity(&self, _q: &Joints) -> Joints {
        Joints::zeros()
    }
}

/// Counters of what happened on the simulated wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    /// Valid instruction packets received.
    pub packets: u64,
    /// Corrupt packets (checksum/CRC/length) received and ignored.
    pub corrupt_packets: u64,
    /// Protocol 2.0 packets that were sent without byte stuffing (accepted).
    pub unstuffed_packets: u64,
    /// Status packets sent.
    pub replies: u64,
    /// Bytes dropped by fault injection.
    pub dropped_bytes: u64,
    /// Bits flipped by fault injection.
    pub flipped_bits: u64,
    /// Replies delayed by fault injection.
    pub late_replies: u64,
    /// Replies suppressed by fault injection.
    pub missing_replies: u64,
    /// Alarms raised by fault injection.
    pub injected_alarms: u64,
    /// Goal Position writes carried out.
    pub goal_writes: u64,
    /// Bytes heard at the wrong baud rate (ignored).
    pub baud_mismatch_bytes: u64,
}

/// A Goal Position a servo accepted (see [`ServoBus::record_goals`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalRecord {
    /// When, s on the simulator's clock.
    pub time: f64,
    /// The servo.
    pub id: u8,
    /// Its Goal Position after the write, ticks.
    pub ticks: i32,
}

/// The simulated wire and its servos. Time is in seconds on the caller's clock.
pub struct ServoBus {
    protocol: Protocol,
    servos: Vec<SimServo>,
    time: f64,
    decoder: StreamDecoder<4096>,
    last_rx: f64,
    idle_reset_s: f64,
    faults: Faults,
    rng: StdRng,
    mount: Option<Mount>,
    gravity: Box<dyn GravityModel>,
    stats: SimStats,
    scheduled: Vec<(f64, u8, Alarm)>,
    goal_log: Option<Vec<GoalRecord>>,
    scratch: Vec<u8>,
    params: Vec<u8>,
    reply: Vec<u8>,
    rx_baud: u32,
    supply: Supply,
}

impl std::fmt::Debug for ServoBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoBus")
            .field("protocol", &self.protocol)
            .field("servos", &self.servos.len())
            .field("time", &self.time)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

/// Which servos the built-in arm has.
fn model_for(protocol: Protocol) -> Model {
    match protocol {
        Protocol::V1 => Model::Ax12a,
        Protocol::V2 => Model::Xl430W250,
    }
}

impl ServoBus {
    /// An empty bus.
    #[must_use]
    pub fn new(protocol: Protocol) -> Self {
        ServoBus {
            protocol,
            servos: Vec::new(),
            time: 0.0,
            decoder: StreamDecoder::new(protocol),
            last_rx: f64::NEG_INFINITY,
            idle_reset_s: 0.001,
            faults: Faults::default(),
            rng: StdRng::seed_from_u64(Faults::default().seed),
            mount: None,
            gravity: Box::new(NoGravity),
            stats: SimStats::default(),
            scheduled: Vec::new(),
            goal_log: None,
            scratch: Vec::with_capacity(256),
            params: Vec::with_capacity(256),
            reply: Vec::with_capacity(256),
            rx_baud: 1_000_000,
            supply: Supply::default(),
        }
    }

    /// The course arm: four AX-12A (Protocol 1.0) or XL430-W250 (2.0), IDs 1-4 at 1 Mbps,
    /// mounted as the default calibration assumes, standing in the pose q = (0, pi/2, 0, 0),
    /// with the DTU arm's gravity.
    #[must_use]
    pub fn course_arm(protocol: Protocol) -> Self {
        let model = model_for(protocol);
        Self::arm(protocol, Mount::course(model))
    }

    /// An arm of the protocol's servo model with the given mount (e.g. mis-mounted).
    #[must_use]
    pub fn arm(protocol: Protocol, mount: Mount) -> Self {
        let model = model_for(protocol);
        let mut bus = ServoBus::new(protocol);
        for &id in &mount.ids {
            let mut s = SimServo::new(model, id);
            let baud = model.baud_raw(1_000_000).unwrap_or(1);
            s.set(&model.roles().baud_rate, baud);
            bus.servos.push(s);
        }
        bus.mount = Some(mount);
        bus.gravity = Box::new(ArmGravity(ArmModel::dtu()));
        bus.place(&Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0));
        bus
    }

    /// `n` servos of `model` as they leave the factory: every one ID 1, at the model's
    /// default baud rate (AX-12A: 1 Mbps; XL430-W250: 57600 bps), return delay 500 us, the
    /// full angle range; on a bench (no gravity). Plug them in one at a time with
    /// [`ServoBus::plug_only`] (on a real bus two servos with one ID garble each other's
    /// replies; the simulator lets the first one answer).
    #[must_use]
    pub fn factory_fresh(model: Model, n: usize) -> Self {
        let mut bus = ServoBus::new(model.protocol());
        for _ in 0..n {
            bus.servos.push(SimServo::new(model, 1));
        }
        bus
    }

    /// Only servo `k` (index in [`ServoBus::servos`]) plugged in, or every servo (`None`).
    pub fn plug_only(&mut self, k: Option<usize>) {
        for (i, s) in self.servos.iter_mut().enumerate() {
            s.set_plugged(k.is_none_or(|k| k == i));
        }
    }

    /// The motion model of every AX-12A on the bus (see [`Motion`]).
    pub fn set_motion(&mut self, motion: Motion) {
        for s in &mut self.servos {
            s.set_motion(motion);
        }
    }

    /// The servos' power supply (the voltage at each servo sags by the total current
    /// times the source resistance).
    pub fn set_supply(&mut self, supply: Supply) {
        self.supply = supply;
        for s in &mut self.servos {
            s.set_supply_v(supply.volts);
        }
    }

    /// The power supply.
    #[must_use]
    pub fn supply(&self) -> Supply {
        self.supply
    }

    /// Inject a heating fault on servo `id`: it warms by `c_per_s` deg C per second until
    /// past its Temperature Limit it raises the overheating alarm. Returns whether the
    /// servo exists.
    pub fn heat(&mut self, id: u8, c_per_s: f64) -> bool {
        self.servo_mut(id)
            .map(|s| s.set_heating_fault(c_per_s))
            .is_some()
    }

    /// Add a servo.
    pub fn add(&mut self, servo: SimServo) {
        self.servos.push(servo);
    }

    /// The servos.
    #[must_use]
    pub fn servos(&self) -> &[SimServo] {
        &self.servos
    }

    /// The servo with `id`, if any.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut SimServo> {
        self.servos.iter_mut().find(|s| s.id() == id)
    }

    /// Remove the servo with `id` (a disconnected cable); returns it.
    pub fn remove(&mut self, id: u8) -> Option<SimServo> {
        let k = self.servos.iter().position(|s| s.id() == id)?;
        Some(self.servos.remove(k))
    }

    /// The protocol.
    #[must_use]
    pub fn protocol(&self) -> Protocol {
        self.protocol
    }

    /// Set the fault rates (and reseed the fault generator).
    pub fn set_faults(&mut self, faults: Faults) {
        self.faults = faults;
        self.rng = StdRng::seed_from_u64(faults.seed);
    }

    /// The fault rates.
    #[must_use]
    pub fn faults(&self) -> Faults {
        self.faults
    }

    /// Replace the gravity model.
    pub fn set_gravity(&mut self, g: Box<dyn GravityModel>) {
        self.gravity = g;
    }

    /// The mount, if this is an arm.
    #[must_use]
    pub fn mount(&self) -> Option<Mount> {
        self.mount
    }

    /// After how long a silence a half-received packet is dropped, s (default 1 ms).
    pub fn set_idle_reset(&mut self, seconds: f64) {
        self.idle_reset_s = seconds;
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> SimStats {
        self.stats
    }

    /// Start (or stop) keeping every Goal Position the servos accept, to check what they
    /// received rather than what the host meant to send.
    pub fn record_goals(&mut self, on: bool) {
        self.goal_log = on.then(|| self.goal_log.take().unwrap_or_default());
    }

    /// The Goal Positions accepted since the last call (empty when not recording).
    pub fn take_goal_log(&mut self) -> Vec<GoalRecord> {
        self.goal_log
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// Raise `alarm` on servo `id` at time `at` (s).
    pub fn schedule_alarm(&mut self, id: u8, at: f64, alarm: Alarm) {
        self.scheduled.push((at, id, alarm));
    }

    /// Put the arm in the pose `q` (rad) at once, as if moved there by hand with torque
    /// off, through the mount; goals follow. Only for an arm.
    pub fn place(&mut self, q: &Joints) {
        let Some(m) = self.mount else { return };
        for j in 0..4 {
            let Some(s) = self.servos.iter_mut().find(|s| s.id() == m.ids[j]) else {
                continue;
            };
            let ticks = m.tick_map(j, s.model()).ticks(q[j]);
            let roles = s.model().roles();
            let te = s.get(&roles.torque_enable);
            s.set(&roles.torque_enable, 0);
            s.move_by_hand(ticks);
            s.set(&roles.torque_enable, te);
            s.set(&roles.goal_position, ticks.round() as i32);
        }
    }

    /// Move the arm by hand to `q` (rad): only joints with torque off move. Returns
    /// whether every joint moved.
    pub fn move_by_hand(&mut self, q: &Joints) -> bool {
        let Some(m) = self.mount else { return false };
        let mut all = true;
        for j in 0..4 {
            let Some(s) = self.servos.iter_mut().find(|s| s.id() == m.ids[j]) else {
                all = false;
                continue;
            };
            let ticks = m.tick_map(j, s.model()).ticks(q[j]);
            all &= s.move_by_hand(ticks);
        }
        all
    }

    /// The arm's true joint angles (rad) through the mount.
    #[must_use]
    pub fn joint_angles(&self) -> Option<Joints> {
        let m = self.mount?;
        let mut q = Joints::zeros();
        for j in 0..4 {
            let s = self.servos.iter().find(|s| s.id() == m.ids[j])?;
            q[j] = m.tick_map(j, s.model()).angle(s.position_ticks());
        }
        Some(q)
    }

    /// The motion model's clock, s.
    #[must_use]
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Run the motion model up to time `t` (s).
    pub fn advance(&mut self, t: f64) {
        if !t.is_finite() {
            return;
        }
        while self.time < t {
            let chunk_end = (self.time + 0.01).min(t);
            self.advance_chunk(chunk_end);
        }
        let now = self.time;
        let mut k = 0;
        while k < self.scheduled.len() {
            if self.scheduled[k].0 <= now {
                let (_, id, alarm) = self.scheduled.swap_remove(k);
                if let Some(s) = self.servo_mut(id) {
                    s.raise(alarm);
                }
            } else {
                k += 1;
            }
        }
    }

    /// Advance up to `t` with the gravity torques of the present pose.
    fn advance_chunk(&mut self, t: f64) {
        if let Some(m) = self.mount {
            if let Some(q) = self.joint_angles() {
                let g = self.gravity.gravity(&q);
                for j in 0..4 {
                    if let Some(s) = self.servos.iter_mut().find(|s| s.id() == m.ids[j]) {
                        s.external_torque = m.directions[j] * g[j];
                    }
                }
            }
        }
        if self.supply.ohms > 0.0 {
            let amps: f64 = self.servos.iter().map(SimServo::current_a).sum();
            let v = self.supply.volts - self.supply.ohms * amps;
            for s in &mut self.servos {
                s.set_supply_v(v);
            }
        }
        const DT: f64 = 0.001;
        while self.time < t {
            let dt = (t - self.time).min(DT);
            for s in &mut self.servos {
                s.step(dt);
            }
            self.time = if dt < DT { t } else { self.time + dt };
        }
    }

    fn corrupt_byte(&mut self, b: u8) -> Option<u8> {
        if self.faults.drop_byte > 0.0
            && self.rng.random_bool(self.faults.drop_byte.clamp(0.0, 1.0))
        {
            self.stats.dropped_bytes += 1;
            return None;
        }
        if self.faults.flip_bit > 0.0 && self.rng.random_bool(self.faults.flip_bit.clamp(0.0, 1.0))
        {
            self.stats.flipped_bits += 1;
            return Some(b ^ (1 << self.rng.random_range(0..8)));
        }
        Some(b)
    }

    /// Bytes from the host, whose last byte arrived at time `t_end` (s) at `baud`; replies
    /// are appended to `out` as (arrival time, byte) pairs.
    pub fn receive(&mut self, bytes: &[u8], t_end: f64, baud: u32, out: &mut Vec<(f64, u8)>) {
        self.advance(t_end);
        if t_end - self.last_rx > self.idle_reset_s {
            self.decoder.clear();
        }
        self.last_rx = t_end;
        self.rx_baud = baud;
        // Servos at another baud rate hear noise.
        if !self.servos.iter().any(|s| baud_matches(s.baud(), baud)) {
            self.stats.baud_mismatch_bytes += bytes.len() as u64;
            return;
        }
        let mut incoming = std::mem::take(&mut self.scratch);
        incoming.clear();
        for &b in bytes {
            if let Some(b) = self.corrupt_byte(b) {
                incoming.push(b);
            }
        }
        let mut params = std::mem::take(&mut self.params);
        let mut wire = Wire {
            now: t_end,
            t: t_end,
            baud,
            out,
        };
        let mut rest = &incoming[..];
        while !rest.is_empty() {
            let n = self.decoder.push(rest);
            rest = &rest[n..];
            while let Some((id, inst)) = self.next_packet(&mut params, &mut wire) {
                self.stats.packets += 1;
                self.execute(id, inst, &params, &mut wire);
            }
        }
        self.params = params;
        self.scratch = incoming;
    }

    /// The next whole packet from the decoder: its ID and instruction byte, its unstuffed
    /// parameters in `params`. Answers corrupt packets as the servos do.
    fn next_packet(&mut self, params: &mut Vec<u8>, wire: &mut Wire<'_>) -> Option<(u8, u8)> {
        loop {
            match self.decoder.next_frame()? {
                Err(e) => {
                    self.stats.corrupt_packets += 1;
                    // A servo answers a request to its ID that fails the checksum.
                    let id = self.decoder.corrupt_id();
                    if matches!(e, CodecError::Checksum { .. } | CodecError::Crc { .. }) {
                        if let Some(k) = id.and_then(|id| self.servo_index(id, wire.now)) {
                            let err = match self.protocol {
                                Protocol::V1 => v1::error::CHECKSUM,
                                Protocol::V2 => v2::error::CRC,
                            };
                            wire.t = wire.now;
                            self.send_status(k, err, &[], wire);
                        }
                    }
                }
                Ok(f) => {
                    if f.params.sent_unstuffed() {
                        self.stats.unstuffed_packets += 1;
                    }
                    params.clear();
                    params.extend(f.params.iter());
                    return Some((f.id, f.instruction));
                }
            }
        }
    }

    /// Whether servo `k` hears the host now (awake, same baud rate).
    fn hears(&self, k: usize, now: f64) -> bool {
        let s = &self.servos[k];
        !s.is_deaf(now) && baud_matches(s.baud(), self.rx_baud)
    }

    fn servo_index(&self, id: u8, now: f64) -> Option<usize> {
        (0..self.servos.len()).find(|&k| self.servos[k].id() == id && self.hears(k, now))
    }

    /// The servos an instruction to `id` reaches: every one that hears for a broadcast.
    fn targets(&self, id: u8, now: f64) -> Vec<usize> {
        if id == BROADCAST_ID {
            (0..self.servos.len())
                .filter(|&k| self.hears(k, now))
                .collect()
        } else {
            self.servo_index(id, now).into_iter().collect()
        }
    }

    /// Queue a status packet from servo `k` starting no earlier than `wire.t`; advances
    /// `wire.t` to the end of it.
    fn send_status(&mut self, k: usize, error: u8, data: &[u8], wire: &mut Wire<'_>) {
        let mut reply = std::mem::take(&mut self.reply);
        let (id, err) = {
            let s = &mut self.servos[k];
            (s.id(), s.status_error(error))
        };
        reply.resize(data.len() * 2 + 16, 0);
        let n = match self.protocol {
            Protocol::V1 => v1::encode_status(&mut reply, id, err, data),
            Protocol::V2 => v2::encode_status(&mut reply, id, err, data),
        };
        if let Ok(n) = n {
            reply.truncate(n);
            let start = wire.t + self.servos[k].return_delay_s();
            wire.t = self.emit(&reply, start, wire.baud, wire.out);
            self.stats.replies += 1;
        }
        self.inject_alarms(k);
        self.reply = reply;
    }

    fn inject_alarms(&mut self, k: usize) {
        if self.faults.overload > 0.0 && self.rng.random_bool(self.faults.overload.clamp(0.0, 1.0))
        {
            self.servos[k].raise(Alarm::Overload);
            self.stats.injected_alarms += 1;
        }
        if self.faults.overheating > 0.0
            && self
                .rng
                .random_bool(self.faults.overheating.clamp(0.0, 1.0))
        {
            self.servos[k].raise(Alarm::Overheating);
            self.stats.injected_alarms += 1;
        }
    }

    /// Put `bytes` on the wire from `start`, with faults; returns when the wire is free.
    fn emit(&mut self, bytes: &[u8], start: f64, baud: u32, out: &mut Vec<(f64, u8)>) -> f64 {
        let byte_s = 10.0 / f64::from(baud.max(1));
        let end = start + byte_s * bytes.len() as f64;
        if self.faults.missing_reply > 0.0
            && self
                .rng
                .random_bool(self.faults.missing_reply.clamp(0.0, 1.0))
        {
            self.stats.missing_replies += 1;
            return end;
        }
        let mut delay = 0.0;
        if self.faults.late_reply > 0.0
            && self.rng.random_bool(self.faults.late_reply.clamp(0.0, 1.0))
        {
            self.stats.late_replies += 1;
            delay = self.faults.late_by_s;
        }
        for (k, &b) in bytes.iter().enumerate() {
            if let Some(b) = self.corrupt_byte(b) {
                out.push((start + delay + byte_s * (k + 1) as f64, b));
            }
        }
        end + delay
    }

    /// Whether servo `k` answers `inst` at its Status Return Level.
    fn replies_to(&self, k: usize, inst: u8) -> bool {
        let srl = self.servos[k].status_return_level();
        match inst {
            ins::PING => true,
            ins::READ
            | ins::SYNC_READ
            | ins::BULK_READ
            | ins::FAST_SYNC_READ
            | ins::FAST_BULK_READ => srl >= 1,
            _ => srl >= 2,
        }
    }

    fn note_goal_write(&mut self, k: usize, address: u16, len: usize) {
        let g = self.servos[k].model().roles().goal_position;
        let end = usize::from(address) + len;
        if address <= g.address && end >= usize::from(g.end()) {
            self.stats.goal_writes += 1;
        }
        if let Some(log) = &mut self.goal_log {
            if usize::from(address) < usize::from(g.end()) && end > usize::from(g.address) {
                let s = &self.servos[k];
                log.push(GoalRecord {
                    time: self.time,
                    id: s.id(),
                    ticks: s.get(&g),
                });
            }
        }
    }

    /// Carry out one instruction packet to `id` (parameters unstuffed).
    fn execute(&mut self, id: u8, inst: u8, params: &[u8], wire: &mut Wire<'_>) {
        if self.protocol == Protocol::V2 && inst == ins::STATUS {
            // Another servo's reply (or an adapter's echo of one): not an instruction.
            return;
        }
        let v2 = self.protocol == Protocol::V2;
        match Instruction::parse(self.protocol, inst, params) {
            Err(CodecError::BadParams { .. }) => {
                let e = if v2 {
                    v2::error::DATA_LENGTH
                } else {
                    v1::error::INSTRUCTION
                };
                self.answer(id, inst, e, wire);
            }
            Err(_) => self.unknown_instruction(id, wire),
            Ok(Instruction::Ping) => self.ping(id, wire),
            Ok(Instruction::Read { address, len }) => self.read(id, address, len, wire),
            Ok(Instruction::Write { address, data }) => self.write(id, inst, address, data, wire),
            Ok(Instruction::RegWrite { address, data }) => {
                self.write(id, inst, address, data, wire);
            }
            Ok(Instruction::Action) => self.action(id, wire),
            Ok(i @ (Instruction::Reboot | Instruction::FactoryReset { .. })) if v2 => {
                self.restart(id, &i, wire);
            }
            Ok(i @ Instruction::FactoryReset { .. }) => self.restart(id, &i, wire),
            Ok(Instruction::Clear { .. }) => self.answer(id, inst, 0, wire),
            Ok(Instruction::SyncWrite(w)) => {
                for (sid, data) in w.servos() {
                    self.write_quietly(sid, w.address(), data, wire.now);
                }
            }
            Ok(Instruction::BulkWrite(w)) => {
                for e in w.entries() {
                    self.write_quietly(e.id, e.address, e.data, wire.now);
                }
            }
            Ok(Instruction::SyncRead(r) | Instruction::FastSyncRead(r)) => {
                let reqs: Vec<BulkReadEntry> = r
                    .ids
                    .iter()
                    .map(|&id| BulkReadEntry {
                        id,
                        address: r.address,
                        len: r.len,
                    })
                    .collect();
                self.multi_read(&reqs, inst == ins::FAST_SYNC_READ, wire);
            }
            Ok(Instruction::BulkRead(b) | Instruction::FastBulkRead(b)) if v2 => {
                let reqs: Vec<BulkReadEntry> = b.entries().collect();
                self.multi_read(&reqs, inst == ins::FAST_BULK_READ, wire);
            }
            // The AX-12A has neither Reboot nor Bulk Read.
            Ok(Instruction::Reboot | Instruction::BulkRead(_) | Instruction::FastBulkRead(_)) => {
                self.unknown_instruction(id, wire);
            }
        }
    }

    /// Answer an instruction to one servo with `error` (0: done), if it answers such
    /// instructions.
    fn answer(&mut self, id: u8, inst: u8, error: u8, wire: &mut Wire<'_>) {
        if let Some(k) = self.servo_index(id, wire.now) {
            if self.replies_to(k, inst) {
                self.send_status(k, error, &[], wire);
            }
        }
    }

    /// An instruction the servo does not have: always answered (unless broadcast).
    fn unknown_instruction(&mut self, id: u8, wire: &mut Wire<'_>) {
        let e = match self.protocol {
            Protocol::V1 => v1::error::INSTRUCTION,
            Protocol::V2 => v2::error::INSTRUCTION,
        };
        if let Some(k) = self.servo_index(id, wire.now) {
            self.send_status(k, e, &[], wire);
        }
    }

    fn ping(&mut self, id: u8, wire: &mut Wire<'_>) {
        let v2 = self.protocol == Protocol::V2;
        if id == BROADCAST_ID && !v2 {
            return;
        }
        let mut ks = self.targets(id, wire.now);
        ks.sort_by_key(|&k| self.servos[k].id());
        for k in ks {
            let s = &self.servos[k];
            let mn = s.model().model_number().to_le_bytes();
            let data = [mn[0], mn[1], s.memory()[6]];
            let data: &[u8] = if v2 { &data } else { &[] };
            self.send_status(k, 0, data, wire);
        }
    }

    fn read(&mut self, id: u8, address: u16, len: u16, wire: &mut Wire<'_>) {
        let Some(k) = self.servo_index(id, wire.now) else {
            return;
        };
        if !self.replies_to(k, ins::READ) {
            return;
        }
        let res = self.servos[k].read(address, len).map(<[u8]>::to_vec);
        match res {
            Ok(d) => self.send_status(k, 0, &d, wire),
            Err(e) => self.send_status(k, e, &[], wire),
        }
    }

    /// Write or reg write (`inst`) `data` at `address` of `id` (or every servo).
    fn write(&mut self, id: u8, inst: u8, address: u16, data: &[u8], wire: &mut Wire<'_>) {
        for k in self.targets(id, wire.now) {
            let r = if inst == ins::WRITE {
                self.servos[k].write(address, data)
            } else {
                self.servos[k].reg_write(address, data)
            };
            if r.is_ok() && inst == ins::WRITE {
                self.note_goal_write(k, address, data.len());
            }
            if id != BROADCAST_ID && self.replies_to(k, inst) {
                self.send_status(k, r.err().unwrap_or(0), &[], wire);
            }
        }
    }

    /// One servo's part of a sync or bulk write: never answered.
    fn write_quietly(&mut self, id: u8, address: u16, data: &[u8], now: f64) {
        if let Some(k) = self.servo_index(id, now) {
            if self.servos[k].write(address, data).is_ok() {
                self.note_goal_write(k, address, data.len());
            }
        }
    }

    fn action(&mut self, id: u8, wire: &mut Wire<'_>) {
        for k in self.targets(id, wire.now) {
            let r = self.servos[k].action();
            if id != BROADCAST_ID && self.replies_to(k, ins::ACTION) {
                self.send_status(k, r.err().unwrap_or(0), &[], wire);
            }
        }
    }

    /// Reboot or factory reset: answered first, then carried out.
    fn restart(&mut self, id: u8, inst: &Instruction<'_>, wire: &mut Wire<'_>) {
        let Some(k) = self.servo_index(id, wire.now) else {
            return;
        };
        if self.replies_to(k, inst.byte()) {
            self.send_status(k, 0, &[], wire);
        }
        match *inst {
            Instruction::FactoryReset { mode } => self.servos[k].factory_reset(
                mode != ins::RESET_ALL,
                mode == ins::RESET_KEEP_ID_AND_BAUD,
                wire.t,
            ),
            _ => self.servos[k].reboot(wire.t),
        }
    }

    /// Sync or bulk read: one status per servo, or with `fast` one packet for all.
    fn multi_read(&mut self, reqs: &[BulkReadEntry], fast: bool, wire: &mut Wire<'_>) {
        if !fast {
            for r in reqs {
                let Some(k) = self.servo_index(r.id, wire.now) else {
                    continue;
                };
                if !self.replies_to(k, ins::SYNC_READ) {
                    continue;
                }
                let res = self.servos[k].read(r.address, r.len).map(<[u8]>::to_vec);
                match res {
                    Ok(d) => self.send_status(k, 0, &d, wire),
                    Err(e) => self.send_status(k, e, &[], wire),
                }
            }
            return;
        }
        // One packet for all: the first servo waits its return delay; a missing servo cuts
        // the packet short where its block would be.
        let total: usize = reqs.iter().map(|r| usize::from(r.len)).sum();
        let mut buf = vec![0u8; 8 + 4 * reqs.len() + total + 2];
        let Ok(mut w) = v2::FastStatusWriter::new(&mut buf, reqs.len(), total) else {
            return;
        };
        let mut first_delay = None;
        let mut cut = false;
        let mut ks = Vec::new();
        for r in reqs {
            let Some(k) = self.servo_index(r.id, wire.now) else {
                cut = true;
                break;
            };
            first_delay.get_or_insert(self.servos[k].return_delay_s());
            let s = &self.servos[k];
            let (err, data) = match s.read(r.address, r.len) {
                Ok(d) => (s.status_error(0), d.to_vec()),
                Err(e) => (s.status_error(e), vec![0u8; usize::from(r.len)]),
            };
            if w.push(r.id, err, &data).is_err() {
                cut = true;
                break;
            }
            ks.push(k);
        }
        let n = w.written();
        let Some(delay) = first_delay else { return };
        let len = if cut { n } else { w.finish().unwrap_or(n) };
        wire.t = self.emit(&buf[..len], wire.t + delay, wire.baud, wire.out);
        self.stats.replies += 1;
        for k in ks {
            self.inject_alarms(k);
        }
    }
}

/// Where the replies to one burst of host bytes go.
struct Wire<'o> {
    /// When the host's bytes arrived, s.
    now: f64,
    /// When the wire is free for the next reply, s.
    t: f64,
    /// The host's baud rate.
    baud: u32,
    /// (arrival time, byte) pairs.
    out: &'o mut Vec<(f64, u8)>,
}

fn baud_matches(a: u32, b: u32) -> bool {
    let (a, b) = (f64::from(a), f64::from(b));
    (a - b).abs() / b.max(1.0) < 0.03
}

/// The simulated bus in-process, behind [`Transport`], on a virtual clock: writing costs
/// 10 bits per byte at the baud rate, replies arrive after the servos' return delay, and
/// waiting advances the clock without sleeping.
pub type SimTransport = ScriptedTransport<SimLine>;

/// The servos' side of [`SimTransport`]: the simulated bus answers each request.
#[derive(Debug)]
pub struct SimLine {
    bus: ServoBus,
    out: Vec<(f64, u8)>,
    latency_s: f64,
    latency_timer_s: f64,
}

impl Answer for SimLine {
    fn answer(&mut self, request: &[u8], t: f64, baud: u32, queue: &mut Arrivals) {
        self.out.clear();
        let mut out = std::mem::take(&mut self.out);
        self.bus.receive(request, t, baud, &mut out);
        for &(at, b) in &out {
            queue.push(latency_tick(at, self.latency_timer_s) + self.latency_s, b);
        }
        self.out = out;
    }

    fn latency(&self) -> Duration {
        Duration::from_secs_f64(self.latency_s + self.latency_timer_s)
    }
}

impl ScriptedTransport<SimLine> {
    /// The course arm (see [`ServoBus::course_arm`]) at 1 Mbps.
    #[must_use]
    pub fn course_arm(protocol: Protocol) -> Self {
        Self::new(ServoBus::course_arm(protocol), 1_000_000)
    }

    /// Any simulated bus, the host at `baud`.
    #[must_use]
    pub fn new(bus: ServoBus, baud: u32) -> Self {
        let line = SimLine {
            bus,
            out: Vec::new(),
            latency_s: 0.0,
            latency_timer_s: 0.0,
        };
        ScriptedTransport::answered_by(line, baud)
    }

    /// The simulated servos (to inject faults, move the arm by hand, inspect).
    pub fn sim(&mut self) -> &mut ServoBus {
        &mut self.answerer_mut().bus
    }

    /// The simulated servos, read-only.
    #[must_use]
    pub fn sim_ref(&self) -> &ServoBus {
        &self.answerer().bus
    }

    /// A fixed host-side latency added to every arriving byte (a USB adapter), s.
    pub fn set_latency(&mut self, seconds: f64) {
        self.answerer_mut().latency_s = seconds.max(0.0);
    }

    /// The USB adapter's latency timer, ms (an FTDI chip holds received bytes until its
    /// timer ticks; 16 ms is the FTDI default, 1 ms the fix). 0 turns it off.
    pub fn set_latency_timer_ms(&mut self, ms: f64) {
        self.answerer_mut().latency_timer_s =
            if ms.is_finite() { ms.max(0.0) } else { 0.0 } / 1000.0;
    }

    /// The latency timer, ms.
    #[must_use]
    pub fn latency_timer_ms(&self) -> f64 {
        self.answerer().latency_timer_s * 1000.0
    }
}

/// When a byte that reached the adapter at `t` (s) reaches the host: at the next tick of
/// the adapter's latency timer of `timer_s` seconds (at once without one).
#[must_use]
pub fn latency_tick(t: f64, timer_s: f64) -> f64 {
    if timer_s > 0.0 {
        (t / timer_s).ceil() * timer_s
    } else {
        t
    }
}
