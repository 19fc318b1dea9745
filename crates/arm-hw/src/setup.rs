//! Setting up servos one at a time: find the one servo on the bus (any protocol, any
//! standard baud rate), read its settings, and write what differs from the arm's profile
//! (ID, baud rate, return delay 0, angle limits), each EEPROM write only with consent.
//!
//! ```
//! use arm_hw::{arm::Calibration, bus::Bus, protocol::Protocol, setup, tables::Model};
//! use arm_hw::sim::{ServoBus, SimTransport};
//! let mut sim = ServoBus::factory_fresh(Model::Ax12a, 4);
//! sim.plug_only(Some(2));
//! let cal = Calibration::course(Protocol::V1);
//! let (mut bus, info) = setup::find_one(SimTransport::new(sim, 57_600), setup::STANDARD_BAUDS).unwrap();
//! assert_eq!((info.id, info.baud), (1, 1_000_000));
//! let plan = setup::changes(&info, &setup::target(&cal, 2));
//! assert!(plan.iter().any(|c| c.register.name == "ID" && c.to == 3));
//! ```

use std::time::Duration;

use crate::arm::{ArmError, Calibration};
use crate::bus::{Bus, Found};
use crate::error::Error;
use crate::protocol::Protocol;
use crate::tables::{Model, Register};
use crate::transport::{Transport, TransportError};

/// Baud rates a search tries, most likely first: both models' defaults, then the rest of
/// the standard rates of the AX-12A and the X-series.
pub const STANDARD_BAUDS: &[u32] = &[
    1_000_000, 57_600, 115_200, 2_000_000, 3_000_000, 4_000_000, 500_000, 400_000, 250_000,
    200_000, 19_200, 9_600,
];

/// One servo's settings as read from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoInfo {
    /// Protocol it answered on.
    pub protocol: Protocol,
    /// Baud rate it answered at, bit/s.
    pub baud: u32,
    /// ID.
    pub id: u8,
    /// Model.
    pub model: Model,
    /// Firmware version.
    pub firmware: u8,
    /// Baud Rate register (raw).
    pub baud_raw: i32,
    /// Return Delay Time register (raw, 2 us units).
    pub return_delay_raw: i32,
    /// Lower position limit, ticks.
    pub min_ticks: i32,
    /// Upper position limit, ticks.
    pub max_ticks: i32,
}

impl ServoInfo {
    /// Return delay, us.
    #[must_use]
    pub fn return_delay_us(&self) -> u32 {
        self.model.return_delay_us(self.return_delay_raw)
    }
}

/// What a servo should be set to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    /// ID.
    pub id: u8,
    /// Baud rate, bit/s.
    pub baud: u32,
    /// Return delay, us (0: reply at once).
    pub return_delay_us: u32,
    /// Lower position limit, ticks.
    pub min_ticks: i32,
    /// Upper position limit, ticks.
    pub max_ticks: i32,
    /// Centre position for fitting the horn, ticks.
    pub centre_ticks: i32,
}

/// Joint `j`'s (0-based) servo as the profile `cal` wants it: its ID, the arm's baud rate,
/// return delay 0, the joint limits as position limits.
#[must_use]
pub fn target(cal: &Calibration, j: usize) -> Target {
    let c = &cal.joints[j];
    let (a, b) = (cal.ticks(j, c.min), cal.ticks(j, c.max));
    Target {
        id: c.id,
        baud: cal.baud,
        return_delay_us: 0,
        min_ticks: a.min(b).round() as i32,
        max_ticks: a.max(b).round() as i32,
        centre_ticks: c.centre_ticks.round() as i32,
    }
}

/// One EEPROM write a set-up would make.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Change {
    /// The register.
    pub register: Register,
    /// Its value now (raw).
    pub from: i32,
    /// The value to write (raw).
    pub to: i32,
}

/// Find the one servo plugged in: every protocol at every baud rate of `bauds`, until one
/// answers. First the factory's ID 1 on Protocol 1.0 and a broadcast ping (every ID) on
/// Protocol 2.0 at each rate, so a fresh servo is found in well under a second; then every
/// ID 0..=252 on Protocol 1.0. A servo found on Protocol 1.0 is confirmed alone by a scan
/// of every ID at its rate. Returns the bus (at that baud rate and protocol) and the
/// servo's settings.
///
/// # Errors
/// [`ArmError::Calibration`] saying what to check when no servo or more than one answers;
/// transport errors.
pub fn find_one<T: Transport>(
    mut transport: T,
    bauds: &[u32],
) -> Result<(Bus<T>, ServoInfo), ArmError> {
    for every_id in [false, true] {
        for &baud in bauds {
            if transport.set_baud(baud).is_err() {
                continue;
            }
            // Only the protocols of a model that has this baud rate; on Protocol 2.0 one
            // broadcast ping asks every ID at once (253 pings would cost 253 timeouts), so
            // the second pass has nothing to add there.
            let protocols = [Protocol::V1, Protocol::V2].into_iter().filter(|&p| {
                (p == Protocol::V1 || !every_id)
                    && Model::ALL
                        .iter()
                        .any(|m| m.protocol() == p && m.supports_baud(baud))
            });
            for protocol in protocols {
                let mut bus = Bus::new(transport, protocol);
                let found = match protocol {
                    Protocol::V1 => {
                        let first = bus.scan(if every_id { 0..=252 } else { 1..=1 })?;
                        if every_id || first.is_empty() {
                            first
                        } else {
                            // Any other servo at this rate would be set up by mistake.
                            bus.scan(0..=252)?
                        }
                    }
                    Protocol::V2 => bus
                        .broadcast_ping()?
                        .into_iter()
                        .filter_map(|p| {
                            let model_number = p.model_number?;
                            Some(Found {
                                id: p.id,
                                protocol,
                                baud: bus.transport().baud(),
                                model_number,
                                model: Model::from_model_number(model_number),
                            })
                        })
                        .collect(),
                };
                match found.as_slice() {
                    [] => transport = bus.into_transport(),
                    [one] => {
                        let info = read_info(&mut bus, one)?;
                        return Ok((bus, info));
                    }
                    more => {
                        let mut ids: Vec<String> =
                            more.iter().take(8).map(|f| f.id.to_string()).collect();
                        if more.len() > 8 {
                            ids.push("...".to_owned());
                        }
                        return Err(ArmError::Calibration {
                            reason: format!(
                                "{} servos answer (IDs {}) at {baud} bps; set-up works on one servo at a time: unplug all but one",
                                more.len(),
                                ids.join(", ")
                            ),
                        });
                    }
                }
            }
        }
    }
    Err(ArmError::Calibration {
        reason: "no servo answers on either protocol at any standard baud rate; check the 12 V supply, that exactly one servo is plugged in, and the cable".to_owned(),
    })
}

/// Read a found servo's settings.
///
/// # Errors
/// [`ArmError::Calibration`] for a model this crate does not know; bus errors.
pub fn read_info<T: Transport>(bus: &mut Bus<T>, found: &Found) -> Result<ServoInfo, ArmError> {
    let Some(model) = found.model else {
        return Err(ArmError::Calibration {
            reason: format!(
                "servo ID {} has model number {}, which this toolkit does not know (AX-12A: 12, XL430-W250: 1060)",
                found.id, found.model_number
            ),
        });
    };
    let r = model.roles();
    let id = found.id;
    let firmware = match model {
        Model::Ax12a => crate::tables::ax12a::FIRMWARE_VERSION,
        Model::Xl430W250 => crate::tables::xl430::FIRMWARE_VERSION,
    };
    Ok(ServoInfo {
        protocol: found.protocol,
        baud: found.baud,
        id,
        model,
        firmware: bus.read_reg(id, &firmware)? as u8,
        baud_raw: bus.read_reg(id, &r.baud_rate)?,
        return_delay_raw: bus.read_reg(id, &r.return_delay)?,
        min_ticks: bus.read_reg(id, &r.min_position)?,
        max_ticks: bus.read_reg(id, &r.max_position)?,
    })
}

/// The EEPROM writes that take `info` to `target`, only those that differ, in a safe
/// order: limits (widening first), return delay, then ID and last the baud rate (after
/// which the host must follow).
#[must_use]
pub fn changes(info: &ServoInfo, target: &Target) -> Vec<Change> {
    let m = info.model;
    let r = m.roles();
    let mut out = Vec::new();
    let mut push = |register: Register, from: i32, to: i32| {
        if from != to {
            out.push(Change { register, from, to });
        }
    };
    let (lo, hi) = (
        target
            .min_ticks
            .clamp(m.position_range_ticks().0, m.position_range_ticks().1),
        target
            .max_ticks
            .clamp(m.position_range_ticks().0, m.position_range_ticks().1),
    );
    if lo < info.min_ticks {
        push(r.min_position, info.min_ticks, lo);
        push(r.max_position, info.max_ticks, hi);
    } else {
        push(r.max_position, info.max_ticks, hi);
        push(r.min_position, info.min_ticks, lo);
    }
    let delay_raw = (target.return_delay_us / 2) as i32;
    push(r.return_delay, info.return_delay_raw, delay_raw);
    push(r.id, i32::from(info.id), i32::from(target.id));
    if let Some(b) = m.baud_raw(target.baud) {
        if m.baud_bps(info.baud_raw) != m.baud_bps(b) {
            push(r.baud_rate, info.baud_raw, b);
        }
    }
    out
}

/// Carry out `change` on the servo now at `id`; returns the ID to talk to afterwards.
/// After a baud-rate change the transport follows.
///
/// # Errors
/// Bus errors; [`ArmError::Calibration`] if the servo does not answer after a change of
/// ID or baud rate.
pub fn apply<T: Transport>(
    bus: &mut Bus<T>,
    model: Model,
    id: u8,
    change: &Change,
) -> Result<u8, ArmError> {
    let r = model.roles();
    // X-series EEPROM is writable only with the torque off.
    if bus.protocol() == Protocol::V2 {
        bus.write_reg(id, &r.torque_enable, 0)?;
    }
    if change.register == r.id || change.register == r.baud_rate {
        let new_id = if change.register == r.id {
            change.to as u8
        } else {
            id
        };
        // The status may come from the new ID or at the new baud rate: check by a ping
        // instead of trusting it.
        let retries = bus.config().retries;
        bus.config_mut().retries = 0;
        let _ = bus.write_reg(id, &change.register, change.to);
        bus.config_mut().retries = retries;
        if change.register == r.baud_rate {
            bus.transport_mut()
                .set_baud(model.baud_bps(change.to))
                .map_err(Error::from)?;
        }
        let quiet = bus.transport().now() + Duration::from_millis(2);
        bus.transport_mut().sleep_until(quiet);
        let _ = bus.transport_mut().discard_input();
        bus.ping(new_id).map_err(|e| ArmError::Calibration {
            reason: format!(
                "the servo does not answer as ID {new_id} at {} bps after setting {} ({e}); power it off and on, then run set-up again",
                bus.transport().baud(),
                change.register.name
            ),
        })?;
        return Ok(new_id);
    }
    bus.write_reg(id, &change.register, change.to)?;
    // An acknowledged write is not a stored one (a locked or worn EEPROM): read it back.
    let back = bus.read_reg(id, &change.register)?;
    if back != change.to {
        return Err(ArmError::Calibration {
            reason: format!(
                "servo ID {id} acknowledged {} = {} but reads back {back}: its EEPROM did not take the write (AX-12A: the Lock register is set until power-off; X-series: the torque must be off); power it off and on, then run set-up again",
                change.register.name, change.to
            ),
        });
    }
    Ok(id)
}

/// Factory-reset the servo at `id` (X-series: everything but ID and baud rate; AX-12A:
/// everything, so it comes back as ID 1 at 1 Mbps) and find it again.
///
/// # Errors
/// Bus errors; as [`find_one`].
pub fn factory_reset<T: Transport>(
    bus: Bus<T>,
    id: u8,
    bauds: &[u32],
) -> Result<(Bus<T>, ServoInfo), ArmError> {
    let mut bus = bus;
    bus.factory_reset(id)?;
    let t = bus.transport().now() + Duration::from_millis(300);
    bus.transport_mut().sleep_until(t);
    let _ = bus.transport_mut().discard_input();
    find_one(bus.into_transport(), bauds)
}

/// Turn the torque on and move the servo at `id` to `centre_ticks`, waiting up to 3 s
/// for it to arrive; returns where it stopped, ticks.
///
/// # Errors
/// Bus errors.
pub fn centre<T: Transport>(
    bus: &mut Bus<T>,
    model: Model,
    id: u8,
    centre_ticks: i32,
) -> Result<i32, ArmError> {
    let r = model.roles();
    bus.write_reg(id, &r.goal_position, centre_ticks)?;
    bus.write_reg(id, &r.torque_enable, 1)?;
    let mut at = bus.read_reg(id, &r.present_position)?;
    for _ in 0..150 {
        let t = bus.transport().now() + Duration::from_millis(20);
        bus.transport_mut().sleep_until(t);
        at = bus.read_reg(id, &r.present_position)?;
        let tolerance = (model.position_range_ticks().1 + 1) / 1024 * 3;
        if (at - centre_ticks).abs() <= tolerance && bus.read_reg(id, &r.moving)? == 0 {
            break;
        }
    }
    // An alarm (every status carries the AX-12A's; the X-series keeps its own register)
    // means it is not "at its centre", whatever the position says.
    let bits = match r.hardware_error {
        Some(hw) => bus.read_reg(id, &hw)? as u8,
        None => {
            let _ = bus.ping(id)?;
            bus.alarm(id)
        }
    };
    if bits != 0 {
        let _ = bus.write_reg(id, &r.torque_enable, 0);
        let what = match r.hardware_error {
            Some(_) => crate::arm::describe_hw_error(bits),
            None => crate::error::describe_servo_error(Protocol::V1, bits),
        };
        return Err(ArmError::Calibration {
            reason: format!(
                "servo ID {id} reports {what} after the centring move (stopped at {at} ticks, wanted {centre_ticks}); its torque is off again: free the horn, then `arm-cli clear-alarms` and run set-up again"
            ),
        });
    }
    Ok(at)
}

/// What set-up asks before it acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Question {
    /// Factory-reset the servo now at this ID?
    FactoryReset {
        /// Its ID.
        id: u8,
    },
    /// Write this EEPROM value?
    Write(Change),
    /// Turn the torque on and move the servo to its centre (to fit the horn)?
    Centre {
        /// The centre, ticks.
        ticks: i32,
    },
}

/// What set-up of one servo did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// The servo as found.
    pub found: ServoInfo,
    /// The servo at the end (read back).
    pub now: ServoInfo,
    /// Writes made.
    pub written: Vec<Change>,
    /// Writes the user declined.
    pub declined: Vec<Change>,
    /// Whether it was factory-reset.
    pub reset: bool,
    /// Where the centring move stopped, ticks.
    pub centred_at: Option<i32>,
}

/// A joint's set-up (the search, the EEPROM writes, the centring move) ends within this on
/// the bus's clock, whatever the bus does (silent, garbage, echoes, late, partial or
/// wrong-ID replies): past it every bus operation fails and [`set_up_joint`] returns an
/// error that names the bound.
pub const SETUP_BOUND: Duration = Duration::from_secs(10);

/// A transport that stops at `deadline` (its own clock) plus the time spent waiting for the
/// user's answers: reads wait no longer, sleeps end there, and after it every read and
/// write fails, so that no sequence of bus operations outlives it.
struct Bounded<T> {
    inner: T,
    deadline: Duration,
    state: std::rc::Rc<BoundState>,
}

#[derive(Default)]
struct BoundState {
    /// Whether the bound was reached.
    tripped: std::cell::Cell<bool>,
    /// Time spent asking the user (not the bus's).
    asking: std::cell::Cell<Duration>,
}

impl<T: Transport> Bounded<T> {
    fn end(&self) -> Duration {
        self.deadline + self.state.asking.get()
    }

    fn check(&self) -> Result<(), TransportError> {
        if self.inner.now() < self.end() {
            return Ok(());
        }
        self.state.tripped.set(true);
        Err(TransportError::Io {
            op: "setting up",
            source: std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "the set-up's time bound has passed",
            ),
        })
    }
}

impl<T: Transport> Transport for Bounded<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.check()?;
        self.inner.write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Duration) -> Result<usize, TransportError> {
        self.check()?;
        self.inner.read(buf, deadline.min(self.end()))
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.inner.discard_input()
    }
    fn baud(&self) -> u32 {
        self.inner.baud()
    }
    fn set_baud(&mut self, baud: u32) -> Result<(), TransportError> {
        self.inner.set_baud(baud)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn sleep_until(&mut self, t: Duration) {
        self.inner.sleep_until(t.min(self.end()));
    }
    fn latency(&self) -> Duration {
        self.inner.latency()
    }
}

/// Set up joint `j` (0-based) of the profile `cal`: find the one servo plugged in, offer a
/// factory reset if `offer_reset`, write what differs from [`target`] (each write only if
/// `ask` says yes), and offer the centring move. A servo already set up is left alone:
/// nothing differs, nothing is written.
///
/// Bounded by [`SETUP_BOUND`] on the transport's clock.
///
/// # Errors
/// As [`find_one`], [`apply`]; [`ArmError::WrongModel`] if the servo is not the profile's
/// model.
pub fn set_up_joint<T: Transport>(
    transport: T,
    cal: &Calibration,
    j: usize,
    offer_reset: bool,
    mut ask: impl FnMut(&Question, &ServoInfo) -> bool,
) -> Result<(T, Outcome), ArmError> {
    let state = std::rc::Rc::new(BoundState::default());
    let bounded = Bounded {
        deadline: transport.now() + SETUP_BOUND,
        inner: transport,
        state: std::rc::Rc::clone(&state),
    };
    // The user's time to answer is not the bus's: the bound waits for it.
    let asking = std::rc::Rc::clone(&state);
    let timed_ask = move |q: &Question, info: &ServoInfo| {
        let t = std::time::Instant::now();
        let yes = ask(q, info);
        asking.asking.set(asking.asking.get() + t.elapsed());
        yes
    };
    match set_up_bounded(bounded, cal, j, offer_reset, timed_ask) {
        Ok((t, out)) => Ok((t.inner, out)),
        Err(_) if state.tripped.get() => Err(ArmError::Calibration {
            reason: format!(
                "joint {}: no servo was set up within the set-up's bound of {} s: no servo answers as one servo should (the bus is silent, or answers with garbage, echoes, late, partial or wrong-ID replies); check the 12 V supply and the cable, that exactly one servo is plugged in, that no other program uses the port and that the adapter does not echo what it sends (TX and RX bridged), then run set-up again",
                j + 1,
                SETUP_BOUND.as_secs()
            ),
        }),
        Err(e) => Err(e),
    }
}

fn set_up_bounded<T: Transport>(
    transport: T,
    cal: &Calibration,
    j: usize,
    offer_reset: bool,
    mut ask: impl FnMut(&Question, &ServoInfo) -> bool,
) -> Result<(T, Outcome), ArmError> {
    let (mut bus, mut info) = find_one(transport, STANDARD_BAUDS)?;
    let found = info;
    let want = cal.joints[j].model;
    if info.model != want {
        return Err(ArmError::WrongModel {
            joint: j + 1,
            id: info.id,
            expected: want,
            found: info.model.model_number(),
        });
    }
    let mut reset = false;
    if offer_reset && ask(&Question::FactoryReset { id: info.id }, &info) {
        (bus, info) = factory_reset(bus, info.id, STANDARD_BAUDS)?;
        reset = true;
    }
    let goal = target(cal, j);
    let (mut written, mut declined) = (Vec::new(), Vec::new());
    let mut id = info.id;
    for c in changes(&info, &goal) {
        if ask(&Question::Write(c), &info) {
            id = apply(&mut bus, info.model, id, &c)?;
            written.push(c);
        } else {
            declined.push(c);
        }
    }
    let found_now = Found {
        id,
        protocol: bus.protocol(),
        baud: bus.transport().baud(),
        model_number: info.model.model_number(),
        model: Some(info.model),
    };
    let now = read_info(&mut bus, &found_now)?;
    let centred_at = if ask(
        &Question::Centre {
            ticks: goal.centre_ticks,
        },
        &now,
    ) {
        Some(centre(&mut bus, now.model, id, goal.centre_ticks)?)
    } else {
        None
    };
    Ok((
        bus.into_transport(),
        Outcome {
            found,
            now,
            written,
            declined,
            reset,
            centred_at,
        },
    ))
}

/// Compare the arm's servos with the profile: for each joint, the EEPROM writes
/// [`set_up_joint`] would make (the servos at the profile's IDs and baud rate).
///
/// # Errors
/// Bus errors (a servo that does not answer).
pub fn eeprom_differences<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
) -> Result<Vec<(usize, Change)>, ArmError> {
    let mut out = Vec::new();
    for (j, c) in cal.joints.iter().enumerate() {
        let found = Found {
            id: c.id,
            protocol: cal.protocol,
            baud: bus.transport().baud(),
            model_number: c.model.model_number(),
            model: Some(c.model),
        };
        let info = read_info(bus, &found)?;
        out.extend(
            changes(&info, &target(cal, j))
                .into_iter()
                .map(|ch| (j, ch)),
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ServoBus, SimTransport};
    use crate::tables::ax12a;

    #[test]
    fn a_set_up_servo_needs_nothing() {
        let cal = Calibration::course(Protocol::V1);
        let mut info = ServoInfo {
            protocol: Protocol::V1,
            baud: 1_000_000,
            id: 2,
            model: Model::Ax12a,
            firmware: 24,
            baud_raw: 1,
            return_delay_raw: 0,
            min_ticks: 0,
            max_ticks: 0,
        };
        let t = target(&cal, 1);
        (info.min_ticks, info.max_ticks) = (t.min_ticks, t.max_ticks);
        assert!(changes(&info, &t).is_empty());
        // A fresh one: ID, return delay and both limits, the ID after the limits.
        info.id = 1;
        info.return_delay_raw = 250;
        (info.min_ticks, info.max_ticks) = (0, 1023);
        let c = changes(&info, &t);
        let names: Vec<&str> = c.iter().map(|c| c.register.name).collect();
        assert_eq!(
            names,
            [
                "CCW Angle Limit",
                "CW Angle Limit",
                "Return Delay Time",
                "ID"
            ]
        );
        assert_eq!(c[3].to, 2);
    }

    #[test]
    fn two_servos_plugged_in_is_an_error_that_says_so() {
        let mut sim = ServoBus::factory_fresh(Model::Ax12a, 2);
        sim.servo_mut(1)
            .map(|s| s.set(&ax12a::ID, 7))
            .expect("a servo");
        let err = find_one(SimTransport::new(sim, 1_000_000), STANDARD_BAUDS).unwrap_err();
        assert!(err.to_string().contains("unplug all but one"), "{err}");
    }
}
