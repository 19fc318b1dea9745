//! Why does my arm not work: every check of the bus and the servos against the arm's
//! profile, each finding with the fix to make.
//!
//! ```
//! use arm_hw::{arm::Calibration, bus::Bus, doctor, protocol::Protocol, sim::SimTransport};
//! let cal = Calibration::course(Protocol::V1);
//! let bus = Bus::new(SimTransport::course_arm(Protocol::V1), Protocol::V1);
//! let (report, _) = doctor::examine(bus, &cal, &doctor::Options::default()).unwrap();
//! assert!(report.problems().next().is_none(), "{:?}", report.findings);
//! ```

use std::time::Duration;

use arm_core::{ArmModel, Joints};

use crate::arm::{ArmError, Calibration, describe_hw_error};
use crate::bus::{Bus, scan_all};
use crate::error::describe_servo_error;
use crate::health::HealthLimits;
use crate::protocol::Protocol;
use crate::setup::{self, STANDARD_BAUDS};
use crate::tables::{Model, Register, ax12a, xl430};
use crate::transport::Transport;

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// All well.
    Ok,
    /// Works, but should be fixed.
    Warning,
    /// Stops the arm from working (or will).
    Problem,
}

/// One finding: what was checked, what was found, and the fix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Finding {
    /// How bad.
    pub severity: Severity,
    /// What was checked (`servo 3`, `latency`, ...).
    pub topic: String,
    /// What was found.
    pub what: String,
    /// What to do (empty when all is well).
    pub fix: String,
}

/// What the doctor does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Pings for the error rate and round-trip time.
    pub pings: usize,
    /// The adapter's latency timer read from the system (FTDI on Linux), ms.
    pub latency_timer_ms: Option<u32>,
    /// Whether the torque may be turned on (holding the present pose) to check the
    /// calibration's directions against gravity.
    pub torque_checks: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            pings: 1000,
            latency_timer_ms: None,
            torque_checks: true,
        }
    }
}

/// The doctor's findings and measurements.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Report {
    /// Every finding, in the order checked.
    pub findings: Vec<Finding>,
    /// Pings sent.
    pub pings: usize,
    /// Pings that failed.
    pub ping_failures: usize,
    /// Mean and largest round-trip time of a ping, us.
    pub rtt_us: (f64, f64),
    /// Control-loop rate the bus can hold (one goal write and one position read of every
    /// joint per cycle), Hz.
    pub loop_rate_hz: f64,
}

impl Report {
    /// The findings that are problems.
    pub fn problems(&self) -> impl Iterator<Item = &Finding> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Problem)
    }

    fn add(&mut self, severity: Severity, topic: &str, what: String, fix: &str) {
        self.findings.push(Finding {
            severity,
            topic: topic.to_owned(),
            what,
            fix: fix.to_owned(),
        });
    }
}

/// Examine the arm of profile `cal` on `bus` (at the profile's baud rate and protocol).
/// Returns the report and the transport.
///
/// # Errors
/// Transport errors only (a lost port); everything else is a finding.
pub fn examine<T: Transport>(
    bus: Bus<T>,
    cal: &Calibration,
    opts: &Options,
) -> Result<(Report, T), ArmError> {
    let mut r = Report::default();
    let mut bus = bus;
    bus.set_protocol(cal.protocol);
    let present = presence(&mut bus, cal, &mut r)?;
    if present.iter().all(|p| !p) {
        let t = look_elsewhere(bus, cal, &mut r)?;
        return Ok((r, t));
    }
    for (j, c) in cal.joints.iter().enumerate() {
        if present[j] {
            let topic = format!("joint {}", j + 1);
            let res = servo_health(&mut bus, cal, j, &mut r);
            soft(res, &topic, &mut r)?;
            let res = eeprom(&mut bus, cal, j, c.model, &mut r);
            soft(res, &topic, &mut r)?;
        }
    }
    latency(&mut bus, cal, &present, opts, &mut r)?;
    if present.iter().all(|&p| p) {
        let res = loop_period(&mut bus, cal).map(|per| judge_loop_rate(per, &mut r));
        soft(res, "loop rate", &mut r)?;
        if opts.torque_checks {
            let res = directions(&mut bus, cal, &mut r);
            soft(res, "directions", &mut r)?;
        }
    }
    Ok((r, bus.into_transport()))
}

/// A check that failed on the bus becomes a finding; only a lost port stops the doctor.
fn soft(res: Result<(), ArmError>, topic: &str, r: &mut Report) -> Result<(), ArmError> {
    match res {
        Err(ArmError::Bus(crate::Error::Transport(e))) => Err(crate::Error::Transport(e).into()),
        Err(e) => {
            r.add(
                Severity::Problem,
                topic,
                format!("the check failed: {e}"),
                "replies are lost or late: see the ping error rate and round trip below; check the cable, the latency timer and the baud rate",
            );
            Ok(())
        }
        Ok(()) => Ok(()),
    }
}

fn presence<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    r: &mut Report,
) -> Result<[bool; 4], ArmError> {
    let mut present = [false; 4];
    for (j, c) in cal.joints.iter().enumerate() {
        let topic = format!("joint {}", j + 1);
        match bus.ping(c.id) {
            Ok(_) => present[j] = true,
            Err(crate::Error::Transport(e)) => return Err(crate::Error::Transport(e).into()),
            Err(_) => r.add(
                Severity::Problem,
                &topic,
                format!(
                    "servo ID {} does not answer at {} bps on {}",
                    c.id,
                    bus.transport().baud(),
                    cal.protocol
                ),
                &format!(
                    "check its cable (daisy chain) and power; a new servo: plug only it in and run `arm-cli setup --joint {}`",
                    j + 1
                ),
            ),
        }
    }
    Ok(present)
}

/// No servo answers as the profile says: find them at another baud rate or protocol.
fn look_elsewhere<T: Transport>(
    bus: Bus<T>,
    cal: &Calibration,
    r: &mut Report,
) -> Result<T, ArmError> {
    let ids = cal.ids();
    let lo = ids.iter().copied().min().unwrap_or(1).min(1);
    let hi = ids.iter().copied().max().unwrap_or(4);
    let bauds: Vec<u32> = STANDARD_BAUDS
        .iter()
        .copied()
        .filter(|&b| b != cal.baud)
        .collect();
    let (found, mut t) = scan_all(
        bus.into_transport(),
        &bauds,
        &[Protocol::V1, Protocol::V2],
        lo..=hi,
    )?;
    let _ = t.set_baud(cal.baud);
    match found.first() {
        Some(f) => r.add(
            Severity::Problem,
            "baud rate",
            format!(
                "no servo answers at the profile's {} bps on {}, but {} servo(s) answer at {} bps on {} (first: ID {})",
                cal.baud,
                cal.protocol,
                found.len(),
                f.baud,
                f.protocol,
                f.id
            ),
            &format!(
                "set `baud = {}` (and `protocol`) in the profile, or set the servos to {} bps with `arm-cli setup`",
                f.baud, cal.baud
            ),
        ),
        None => r.add(
            Severity::Problem,
            "servos",
            "no servo answers on either protocol at any standard baud rate".to_owned(),
            "check the 12 V supply (the servos' LEDs blink once at power-on), the adapter's cable to the first servo, and the port",
        ),
    }
    Ok(t)
}

fn reg<T: Transport>(bus: &mut Bus<T>, id: u8, reg: &Register) -> Result<i32, ArmError> {
    Ok(bus.read_reg(id, reg)?)
}

fn servo_health<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    j: usize,
    r: &mut Report,
) -> Result<(), ArmError> {
    let c = cal.joints[j];
    let (id, m) = (c.id, c.model);
    let roles = m.roles();
    let topic = format!("joint {}", j + 1);
    let model_number = reg(bus, id, &roles.model_number)? as u16;
    if model_number != m.model_number() {
        r.add(
            Severity::Problem,
            &topic,
            format!("servo ID {id} has model number {model_number}, the profile says {m}"),
            "fix the profile's `model` or the wiring (is this the right servo?)",
        );
        return Ok(());
    }
    let (fw, t_lim) = match m {
        Model::Ax12a => (ax12a::FIRMWARE_VERSION, ax12a::TEMPERATURE_LIMIT),
        Model::Xl430W250 => (xl430::FIRMWARE_VERSION, xl430::TEMPERATURE_LIMIT),
    };
    let firmware = reg(bus, id, &fw)?;
    let temp = f64::from(reg(bus, id, &roles.present_temperature)?);
    let limit = f64::from(reg(bus, id, &t_lim)?);
    let volts = m.voltage_v(reg(bus, id, &roles.present_voltage)?);
    let load = m.load_fraction(reg(bus, id, &roles.present_load)?);
    let alarm = match roles.hardware_error {
        Some(hw) => {
            let bits = reg(bus, id, &hw)? as u8;
            (bits != 0).then(|| describe_hw_error(bits))
        }
        None => {
            let bits = bus.alarm(id) & !0x80;
            (bits != 0).then(|| describe_servo_error(Protocol::V1, bits))
        }
    };
    let _ = bus.take_alarm();
    r.add(
        Severity::Ok,
        &topic,
        format!(
            "servo ID {id}: {m} firmware {firmware}, {volts:.1} V, {temp:.0} deg C (limit {limit:.0}), load {:.0} %",
            load * 100.0
        ),
        "",
    );
    let hl = HealthLimits::for_model(m);
    if temp >= limit - hl.temperature_margin_c {
        r.add(
            Severity::Problem,
            &topic,
            format!("servo ID {id} is hot: {temp:.0} deg C, its limit is {limit:.0} deg C"),
            "turn the torque off and let it cool for 10 minutes; then lighten its load (slower or shorter runs); a servo hot at rest has a bad gear or motor",
        );
    } else if temp >= limit - 15.0 {
        r.add(
            Severity::Warning,
            &topic,
            format!("servo ID {id} is warm: {temp:.0} deg C (limit {limit:.0} deg C)"),
            "give it a rest before long runs",
        );
    }
    if volts < hl.min_voltage_v || volts > hl.max_voltage_v {
        r.add(
            Severity::Problem,
            &topic,
            format!(
                "servo ID {id} gets {volts:.1} V, outside {:.1}-{:.1} V",
                hl.min_voltage_v, hl.max_voltage_v
            ),
            "use a 12 V supply of at least 5 A and short, thick power wires; check the connectors of the daisy chain",
        );
    }
    if let Some(d) = alarm {
        r.add(
            Severity::Problem,
            &topic,
            format!("servo ID {id} reports {d}"),
            "remove the cause (a blocked joint, heat), then `arm-cli clear-alarms` (AX-12A: torque on again; X-series: reboot)",
        );
    }
    Ok(())
}

fn eeprom<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    j: usize,
    model: Model,
    r: &mut Report,
) -> Result<(), ArmError> {
    let c = cal.joints[j];
    let found = crate::bus::Found {
        id: c.id,
        protocol: cal.protocol,
        baud: bus.transport().baud(),
        model_number: model.model_number(),
        model: Some(model),
    };
    let info = setup::read_info(bus, &found)?;
    let diff = setup::changes(&info, &setup::target(cal, j));
    // A different ID or baud rate cannot be: the servo answered at the profile's.
    let list: Vec<String> = diff
        .iter()
        .map(|d| {
            format!(
                "{} is {}, the profile wants {}",
                d.register.name, d.from, d.to
            )
        })
        .collect();
    if !list.is_empty() {
        r.add(
            Severity::Warning,
            &format!("joint {}", j + 1),
            format!("EEPROM of servo ID {}: {}", c.id, list.join("; ")),
            &format!(
                "`arm-cli setup --joint {}` writes them (it asks first; EEPROM wears, so once)",
                j + 1
            ),
        );
    }
    Ok(())
}

fn latency<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    present: &[bool; 4],
    opts: &Options,
    r: &mut Report,
) -> Result<(), ArmError> {
    if let Some(ms) = opts.latency_timer_ms {
        if ms > 2 {
            r.add(
                Severity::Problem,
                "latency timer",
                format!("the adapter's latency timer is {ms} ms (FTDI's default is 16)"),
                "`arm-cli ports --fix-latency` sets it to 1 ms now; `arm-cli ports --udev-rule` makes it stick",
            );
        }
    }
    let ids: Vec<u8> = cal
        .ids()
        .iter()
        .zip(present)
        .filter(|(_, p)| **p)
        .map(|(id, _)| *id)
        .collect();
    let retries = bus.config().retries;
    bus.config_mut().retries = 0;
    let (mut sum, mut max, mut fails, mut sent) = (0.0f64, 0.0f64, 0usize, 0usize);
    for k in 0..opts.pings {
        let id = ids[k % ids.len()];
        let t0 = bus.transport().now();
        let ok = bus.ping(id).is_ok();
        let dt = (bus.transport().now().saturating_sub(t0)).as_secs_f64() * 1e6;
        sent += 1;
        if ok {
            sum += dt;
            max = max.max(dt);
        } else {
            fails += 1;
        }
        // Slow replies: a few tell the story, a thousand would take a minute.
        if k == 19 && sum / (sent - fails).max(1) as f64 > 5000.0 {
            break;
        }
    }
    bus.config_mut().retries = retries;
    let _ = bus.take_alarm();
    let mean = sum / (sent - fails).max(1) as f64;
    r.pings = sent;
    r.ping_failures = fails;
    r.rtt_us = (mean, max);
    // A ping's packets on the wire, with a return delay of up to 500 us.
    let wire_us = 10.0 * 22.0 / f64::from(bus.transport().baud().max(1)) * 1e6 + 500.0;
    r.add(
        Severity::Ok,
        "bus",
        format!("{sent} pings: {fails} failed, round trip {mean:.0} us mean, {max:.0} us max"),
        "",
    );
    if fails * 1000 > sent {
        r.add(
            Severity::Warning,
            "bus",
            format!("{:.1} % of pings failed", 100.0 * fails as f64 / sent as f64),
            "check the cable and connectors (a loose daisy chain), keep the bus short; a lower baud rate is more robust",
        );
    }
    if mean > wire_us + 2000.0 {
        r.add(
            Severity::Problem,
            "latency",
            format!(
                "a ping takes {:.1} ms, the wire needs {:.1} ms: the USB adapter holds replies (its latency timer)",
                mean / 1000.0,
                wire_us / 1000.0
            ),
            "set the FTDI latency timer to 1 ms: `arm-cli ports --fix-latency` (or: echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer)",
        );
    }
    Ok(())
}

/// Seconds per control cycle (a goal write and a position read) on `bus`.
fn loop_period<T: Transport>(bus: &mut Bus<T>, cal: &Calibration) -> Result<f64, ArmError> {
    let roles = cal.joints[0].model.roles();
    let ids = cal.ids();
    let pos = roles.present_position;
    let size = usize::from(pos.size);
    let led = match cal.joints[0].model {
        Model::Ax12a => ax12a::LED,
        Model::Xl430W250 => xl430::LED,
    };
    let mut buf = [0u8; 16];
    let cycles = 20;
    let t0 = bus.transport().now();
    for _ in 0..cycles {
        // A write as long as the goals' (the LED stays off), then the positions' read.
        bus.sync_write(led.address, 1, &ids, &[0; 4])?;
        bus.read_group(
            pos.address,
            size,
            &ids,
            &mut buf[..4 * size],
            crate::bus::GroupRead::Auto,
        )?;
    }
    Ok((bus.transport().now().saturating_sub(t0)).as_secs_f64() / f64::from(cycles))
}

/// The loop rate of `per` seconds a cycle, and a finding on it.
fn judge_loop_rate(per: f64, r: &mut Report) {
    r.loop_rate_hz = if per > 0.0 { 1.0 / per } else { f64::INFINITY };
    let rate = r.loop_rate_hz;
    let sev = if rate < 50.0 {
        Severity::Problem
    } else if rate < 100.0 {
        Severity::Warning
    } else {
        Severity::Ok
    };
    r.add(
        sev,
        "loop rate",
        format!(
            "the bus holds a {rate:.0} Hz control loop ({:.2} ms per goal write and position read)",
            per * 1000.0
        ),
        if sev == Severity::Ok {
            ""
        } else {
            "the circle runs at 100 Hz: fix the latency timer, set return delay 0 (`arm-cli setup`), use 1 Mbps"
        },
    );
}

/// Check each joint's direction against gravity: hold the present pose, compare the
/// servos' loads with the model's gravity torques, where the pose can tell a right
/// direction from a wrong one.
fn directions<T: Transport>(
    bus: &mut Bus<T>,
    cal: &Calibration,
    r: &mut Report,
) -> Result<(), ArmError> {
    let model = ArmModel::dtu();
    let roles = cal.joints[0].model.roles();
    let ids = cal.ids();
    let mut q = Joints::zeros();
    for j in 0..4 {
        q[j] = cal.angle(j, f64::from(reg(bus, ids[j], &roles.present_position)?));
    }
    let was_on: Vec<i32> = ids
        .iter()
        .map(|&id| bus.read_reg(id, &roles.torque_enable).unwrap_or(0))
        .collect();
    for (j, &id) in ids.iter().enumerate() {
        let here = cal.ticks(j, q[j]).round() as i32;
        bus.write_reg(id, &roles.goal_position, here)?;
        bus.write_reg(id, &roles.torque_enable, 1)?;
    }
    let settle = bus.transport().now() + Duration::from_millis(500);
    bus.transport_mut().sleep_until(settle);
    let mut load = Joints::zeros();
    for j in 0..4 {
        let raw = reg(bus, ids[j], &roles.present_load)?;
        load[j] = f64::from(cal.joints[j].direction) * cal.joints[j].model.load_fraction(raw);
    }
    for (j, &id) in ids.iter().enumerate() {
        if was_on[j] == 0 {
            bus.write_reg(id, &roles.torque_enable, 0)?;
        }
    }
    let stall = cal.joints[0].model.stall_torque_nm();
    let gravity = |q: &Joints| arm_core::dynamics::gravity(&model, q);
    let g = gravity(&q);
    let mut unchecked = Vec::new();
    for j in 0..4 {
        let mut alt = q;
        alt[j] = 2.0 * cal.joints[j].q_centre - q[j];
        let (right, wrong) = (g[j] / stall, -gravity(&alt)[j] / stall);
        // Loads of a few percent of stall are read reliably; the two hypotheses must
        // differ in sign and by more than that.
        let telling = right.abs().max(wrong.abs()) > 0.03
            && (right - wrong).abs() > 0.04
            && right.signum() != wrong.signum();
        if !telling {
            unchecked.push((j + 1).to_string());
            continue;
        }
        if (load[j] - wrong).abs() < (load[j] - right).abs() {
            r.add(
                Severity::Problem,
                &format!("joint {}", j + 1),
                format!(
                    "the calibration's direction of joint {} is wrong: holding against gravity the servo pushes {:+.0} % where the model needs {:+.0} %",
                    j + 1,
                    load[j] * 100.0,
                    right * 100.0
                ),
                &format!(
                    "flip `direction` of joint {} in the profile, or redo `arm-cli calibrate joints`; then `arm-cli calibrate check`",
                    j + 1
                ),
            );
        }
    }
    if !unchecked.is_empty() {
        r.add(
            Severity::Ok,
            "directions",
            format!(
                "gravity cannot tell the direction of joint(s) {} in this pose",
                unchecked.join(", ")
            ),
            "`arm-cli calibrate check` checks every joint",
        );
    }
    Ok(())
}
