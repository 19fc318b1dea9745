//! The arm driver: joints in rad, servos through a per-arm calibration, limits checked
//! before anything moves, synchronous goal writes, state reads, and a fixed-rate
//! trajectory follower with timing statistics and safety stops.
//!
//! ```
//! use arm_hw::{arm::{Arm, FollowOptions}, protocol::Protocol};
//! let mut arm = Arm::simulated(Protocol::V2).unwrap();
//! arm.torque_on().unwrap();
//! let q0 = arm.positions().unwrap();
//! let report = arm
//!     .follow(|t| q0 + arm_core::Joints::new(0.2 * t, 0.0, 0.0, 0.0), &FollowOptions::new(100.0, 1.0), |_| {})
//!     .unwrap();
//! assert_eq!(report.cycles, 101);
//! ```

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use arm_core::{ArmModel, Joints};
use serde::{Deserialize, Serialize};

use crate::bus::{Bus, GroupRead};
use crate::error::{Error, bit_words, describe_servo_error};
use crate::health::{Cause, HealthFault, HealthLimits, HealthWatch};
use crate::protocol::Protocol;
use crate::sim::SimTransport;
use crate::tables::{Model, TickMap, xl430};
use crate::transport::{SerialTransport, Transport};

/// Everything the arm driver can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// A bus transaction failed.
    #[error(transparent)]
    Bus(#[from] Error),
    /// A servo of the calibration does not answer.
    #[error(
        "joint {joint}: servo ID {id} does not answer ({source}); check its cable, power, ID and the baud rate (try `arm-cli scan`)"
    )]
    MissingServo {
        /// Joint, 1-based.
        joint: usize,
        /// Its servo ID.
        id: u8,
        /// The bus error.
        source: Error,
    },
    /// A servo is not the model the calibration names.
    #[error("joint {joint}: servo ID {id} has model number {found}, the calibration expects {expected} ({}); fix the calibration file or the wiring", expected.model_number())]
    WrongModel {
        /// Joint, 1-based.
        joint: usize,
        /// Its servo ID.
        id: u8,
        /// The model the calibration names.
        expected: Model,
        /// The model number the servo reports.
        found: u16,
    },
    /// A servo reports a hardware error (overload, overheating, voltage).
    #[error(
        "joint {joint}: servo ID {id} reports {description}; {}, then clear it (`arm-cli clear-alarms`: X-series reboot, AX-12A torque on again)",
        alarm_fix(description)
    )]
    ServoAlarm {
        /// Joint, 1-based.
        joint: usize,
        /// Its servo ID.
        id: u8,
        /// Raw bits (1.0: status error bits; 2.0: Hardware Error Status).
        bits: u8,
        /// In words.
        description: String,
    },
    /// A command or trajectory point outside the joint limits; nothing was sent.
    #[error("joint {joint} would go to {value:.4} rad, outside its limits [{min:.4}, {max:.4}] rad{}; nothing was sent", at_time.map(|t| format!(" at t = {t:.3} s")).unwrap_or_default())]
    JointLimit {
        /// Joint, 1-based.
        joint: usize,
        /// The offending value, rad.
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
        /// Time in the trajectory, s.
        at_time: Option<f64>,
    },
    /// A trajectory faster than a joint's speed limit; nothing was sent.
    #[error(
        "joint {joint} would move at {speed:.3} rad/s at t = {at_time:.3} s, above its limit {max:.3} rad/s; slow the trajectory down; nothing was sent"
    )]
    SpeedLimit {
        /// Joint, 1-based.
        joint: usize,
        /// The speed, rad/s.
        speed: f64,
        /// The limit, rad/s.
        max: f64,
        /// Time in the trajectory, s.
        at_time: f64,
    },
    /// The trajectory starts too far from where the arm is.
    #[error(
        "joint {joint} is {distance:.3} rad from the trajectory's start; move there first (Arm::move_to)"
    )]
    StartTooFar {
        /// Joint, 1-based.
        joint: usize,
        /// The distance, rad.
        distance: f64,
    },
    /// A value is NaN or infinite.
    #[error("{what} is not finite; pass finite numbers")]
    NotFinite {
        /// Which value.
        what: String,
    },
    /// The calibration is inconsistent.
    #[error("invalid calibration: {reason}")]
    Calibration {
        /// What is wrong and how to fix it.
        reason: String,
    },
    /// A calibration file could not be read or written.
    #[error("calibration file {path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// A servo's health stopped the arm (too hot, voltage out of range, an alarm); no goal
    /// is sent until it is cleared ([`Arm::clear_alarms`]).
    #[error(
        "{0}; the arm was stopped and takes no goal until `arm-cli clear-alarms` (or Arm::clear_alarms)"
    )]
    Health(crate::health::HealthFault),
    /// A follower option is invalid.
    #[error("invalid follower option: {reason}")]
    Options {
        /// What is wrong.
        reason: &'static str,
    },
}

/// One joint's calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointCalibration {
    /// Servo ID.
    pub id: u8,
    /// Servo model.
    pub model: Model,
    /// Servo reading at `q_centre`, ticks.
    pub centre_ticks: f64,
    /// Joint angle at `centre_ticks`, rad.
    pub q_centre: f64,
    /// +1 if the joint angle grows with the servo's ticks, -1 if it shrinks.
    pub direction: i8,
    /// Lower joint limit, rad.
    pub min: f64,
    /// Upper joint limit, rad.
    pub max: f64,
    /// Speed limit, rad/s.
    pub max_speed: f64,
}

impl JointCalibration {
    /// The joint's angle-to-ticks mapping.
    #[must_use]
    pub fn tick_map(&self) -> TickMap {
        TickMap::new(
            self.model,
            self.centre_ticks,
            self.q_centre,
            f64::from(self.direction),
        )
    }
}

/// A per-arm calibration: how to reach it and how its servos map to joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Serial port (e.g. `/dev/ttyUSB0`), if fixed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub port: Option<String>,
    /// Protocol 1 or 2.
    pub protocol: Protocol,
    /// Baud rate, bit/s.
    pub baud: u32,
    /// The rest pose, rad (q1..q4): where the arm goes, gently, before its torque is turned
    /// off at the end of a run ([`Arm::rest`]). Absent: [`DEFAULT_REST`] within the limits.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "four_angles"
    )]
    pub rest: Option<[f64; 4]>,
    /// Joints 1-4, base to wrist.
    #[serde(deserialize_with = "four_joints")]
    pub joints: [JointCalibration; 4],
}

/// Exactly four `[[joints]]` tables: a fifth is an error, not ignored.
fn four_joints<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[JointCalibration; 4], D::Error> {
    let v: Vec<JointCalibration> = Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| {
        serde::de::Error::custom(format!(
            "{n} [[joints]] tables; the arm has 4 (base to wrist), give exactly 4"
        ))
    })
}

/// Exactly four angles: serde refuses fewer, but under the toml crate a fifth would be
/// dropped without a word.
fn four_angles<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 4]>, D::Error> {
    let v: Vec<f64> = Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into().map(Some).map_err(|_| {
        serde::de::Error::custom(format!("rest: {n} angles; give exactly 4 (q1..q4, rad)"))
    })
}

/// Default speed limit of every joint, rad/s.
pub const DEFAULT_MAX_SPEED: f64 = 3.0;

/// The default rest pose, rad: folded, upper arm upright, forearm folded down in front,
/// stylus pointing down about 55 mm above the table and 85 mm in front of the base (so
/// that an arm whose torque goes off sags a short way instead of falling its full length).
pub const DEFAULT_REST: [f64; 4] = [0.0, core::f64::consts::FRAC_PI_2, -2.0, -1.1];

/// Peak joint speed of the move to the rest pose, rad/s (gentle: a third of a servo's
/// no-load speed at most).
pub const REST_SPEED: f64 = 0.5;

impl Calibration {
    /// The course arm's default: IDs 1-4 at 1 Mbps, every servo at its centre in the pose
    /// q = (0, pi/2, 0, 0), every direction +1, the model's joint limits. AX-12A on
    /// Protocol 1.0, XL430-W250 on 2.0.
    #[must_use]
    pub fn course(protocol: Protocol) -> Self {
        let model = match protocol {
            Protocol::V1 => Model::Ax12a,
            Protocol::V2 => Model::Xl430W250,
        };
        let limits = ArmModel::dtu().limits;
        let q_centre = [0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0];
        let joints = core::array::from_fn(|j| JointCalibration {
            id: j as u8 + 1,
            model,
            centre_ticks: f64::from(model.centre_ticks()),
            q_centre: q_centre[j],
            direction: 1,
            min: limits[j].min,
            max: limits[j].max,
            max_speed: DEFAULT_MAX_SPEED,
        });
        Calibration {
            port: None,
            protocol,
            baud: 1_000_000,
            rest: None,
            joints,
        }
    }

    /// Parse TOML.
    ///
    /// # Errors
    /// [`ArmError::Calibration`] with the parser's message, or a failed validation.
    pub fn from_toml(text: &str) -> Result<Self, ArmError> {
        let c: Calibration = toml::from_str(text).map_err(|e| ArmError::Calibration {
            reason: e.to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// As TOML.
    ///
    /// # Errors
    /// [`ArmError::Calibration`] if it cannot be serialized.
    pub fn to_toml(&self) -> Result<String, ArmError> {
        toml::to_string_pretty(self).map_err(|e| ArmError::Calibration {
            reason: e.to_string(),
        })
    }

    /// Read and validate a calibration file.
    ///
    /// # Errors
    /// [`ArmError::File`], [`ArmError::Calibration`].
    pub fn load(path: &Path) -> Result<Self, ArmError> {
        // Bounded: a calibration is a few KB; `/dev/zero` must not fill memory.
        let mut text = String::new();
        let read = std::fs::File::open(path).and_then(|f| {
            std::io::Read::read_to_string(&mut std::io::Read::take(f, 1 << 20), &mut text)
        });
        if read.as_ref().is_ok_and(|n| *n >= 1 << 20) {
            return Err(ArmError::File {
                path: path.display().to_string(),
                reason: "longer than 1 MiB; is it the right file?".to_owned(),
            });
        }
        read.map_err(|e| ArmError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text).map_err(|e| ArmError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// Write the calibration file.
    ///
    /// # Errors
    /// [`ArmError::File`].
    pub fn save(&self, path: &Path) -> Result<(), ArmError> {
        let text = self.to_toml()?;
        std::fs::write(path, text).map_err(|e| ArmError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })
    }

    /// The rest pose, rad: [`Calibration::rest`], or [`DEFAULT_REST`] kept within the
    /// joint limits.
    #[must_use]
    pub fn rest_pose(&self) -> Joints {
        match self.rest {
            Some(q) => Joints::from(q),
            None => Joints::from_fn(|j, _| {
                DEFAULT_REST[j].clamp(self.joints[j].min, self.joints[j].max)
            }),
        }
    }

    /// Check that the calibration makes sense.
    ///
    /// # Errors
    /// [`ArmError::Calibration`] saying what to fix.
    pub fn validate(&self) -> Result<(), ArmError> {
        let bad = |reason: String| Err(ArmError::Calibration { reason });
        if let Some(q) = self.rest {
            for (j, c) in self.joints.iter().enumerate() {
                if !(q[j].is_finite() && (c.min..=c.max).contains(&q[j])) {
                    return bad(format!(
                        "rest: joint {} at {} rad is outside its limits [{:.3}, {:.3}] rad; put the rest pose within the limits (or remove `rest` for the default)",
                        j + 1,
                        q[j],
                        c.min,
                        c.max
                    ));
                }
            }
        }
        for (j, c) in self.joints.iter().enumerate() {
            let n = j + 1;
            if c.model.protocol() != self.protocol {
                return bad(format!(
                    "joint {n}: the {} speaks {}, the calibration says {}",
                    c.model,
                    c.model.protocol(),
                    self.protocol
                ));
            }
            if c.id > 252 {
                return bad(format!("joint {n}: servo ID {} is not 0..=252", c.id));
            }
            if self.joints[..j].iter().any(|o| o.id == c.id) {
                return bad(format!("joint {n}: servo ID {} is used twice", c.id));
            }
            if c.direction != 1 && c.direction != -1 {
                return bad(format!(
                    "joint {n}: direction must be 1 or -1, not {}",
                    c.direction
                ));
            }
            let finite = [c.centre_ticks, c.q_centre, c.min, c.max, c.max_speed]
                .iter()
                .all(|v| v.is_finite());
            if !finite || c.min >= c.max || c.max_speed <= 0.0 {
                return bad(format!(
                    "joint {n}: need finite values, min < max and max_speed > 0"
                ));
            }
            let (lo, hi) = c.model.position_range_ticks();
            for q in [c.min, c.max] {
                let t = self.ticks(j, q);
                if t < f64::from(lo) || t > f64::from(hi) {
                    return bad(format!(
                        "joint {n}: the limit {q:.3} rad is servo position {t:.0}, outside the servo's range {lo}..={hi}; narrow the limits or recalibrate the centre"
                    ));
                }
            }
        }
        if let Some(c) = self
            .joints
            .iter()
            .find(|c| !c.model.supports_baud(self.baud))
        {
            let rates: Vec<String> = c.model.baud_rates().iter().map(u32::to_string).collect();
            return bad(format!(
                "baud {} bit/s is not a rate of the {}; use one of {}",
                self.baud,
                c.model,
                rates.join(", ")
            ));
        }
        Ok(())
    }

    /// Servo ticks (continuous) of joint `j` (0-based) at angle `q` rad.
    #[must_use]
    pub fn ticks(&self, j: usize, q: f64) -> f64 {
        self.joints[j].tick_map().ticks(q)
    }

    /// Joint `j`'s angle (rad) at servo position `ticks`.
    #[must_use]
    pub fn angle(&self, j: usize, ticks: f64) -> f64 {
        self.joints[j].tick_map().angle(ticks)
    }

    /// Check `q` against the limits.
    ///
    /// # Errors
    /// [`ArmError::NotFinite`], [`ArmError::JointLimit`].
    pub fn check(&self, q: &Joints, at_time: Option<f64>) -> Result<(), ArmError> {
        for j in 0..4 {
            let c = &self.joints[j];
            if !q[j].is_finite() {
                return Err(ArmError::NotFinite {
                    what: format!("joint {} command", j + 1),
                });
            }
            if q[j] < c.min || q[j] > c.max {
                return Err(ArmError::JointLimit {
                    joint: j + 1,
                    value: q[j],
                    min: c.min,
                    max: c.max,
                    at_time,
                });
            }
        }
        Ok(())
    }

    /// The servo IDs, base to wrist.
    #[must_use]
    pub fn ids(&self) -> [u8; 4] {
        self.joints.map(|c| c.id)
    }
}

/// What to do when something goes wrong (or on a stop request) during a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnError {
    /// Turn the torque off (the arm goes limp).
    #[default]
    TorqueOff,
    /// Hold the present position with torque on.
    Hold,
}

/// The arm's measured state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Joint angles, rad.
    pub q: Joints,
    /// Joint speeds, rad/s.
    pub qd: Joints,
    /// Joint loads as signed fractions of stall torque (in the joint's sense).
    pub load: Joints,
    /// Servo temperatures, deg C.
    pub temperature_c: [f64; 4],
    /// Supply voltage at each servo, V.
    pub voltage_v: [f64; 4],
}

/// What the follower does with a servo that raises a hardware alarm (overload,
/// overheating, voltage) during a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnAlarm {
    /// Turn that servo's torque off (after the others were stopped as
    /// [`FollowOptions::on_error`] says): a servo that overloads or overheats must not keep
    /// pushing.
    #[default]
    ServoOff,
    /// Treat it like any other error ([`FollowOptions::on_error`] alone).
    AsOnError,
}

/// A servo whose position limits (EEPROM) differ from its joint's limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LimitDifference {
    /// Joint, 0-based.
    pub joint: usize,
    /// The servo's (low, high) position limits, ticks.
    pub servo_ticks: (i32, i32),
    /// The calibration's joint limits as (low, high) position limits, ticks.
    pub wanted_ticks: (i32, i32),
}

/// What [`Arm::release`] left the arm in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Released {
    /// At the rest pose, torque off.
    Rested,
    /// Torque off where it was, without moving (after a health fault).
    Limp,
    /// Holding where it was, torque on.
    Held,
}

impl core::fmt::Display for Released {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Released::Rested => "the arm went to its rest pose and its torque is off",
            Released::Limp => "the arm's torque is off (it did not move after the fault)",
            Released::Held => "the arm holds its position, torque on",
        })
    }
}

/// What to do about an alarm, from its description: each cause has its own remedy.
fn alarm_fix(description: &str) -> String {
    let d = description.to_ascii_lowercase();
    let mut fixes = Vec::new();
    if d.contains("voltage") {
        fixes.push("check the supply (12 V at the servos under load, the cable and the adapter's current limit)");
    }
    if d.contains("heat") {
        fixes.push("let it cool and lighten its duty");
    }
    if d.contains("overload") {
        fixes.push("remove the load or free the jammed joint");
    }
    if fixes.is_empty() {
        fixes.push("remove the cause");
    }
    fixes.join("; ")
}

/// Options of [`Arm::follow`].
#[derive(Debug, Clone)]
pub struct FollowOptions {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Duration, s (the trajectory is sampled at 0, 1/rate, .. duration).
    pub duration_s: f64,
    /// What to do on an error or a stop request.
    pub on_error: OnError,
    /// Set it (e.g. from a Ctrl-C handler) to stop at the next cycle.
    pub stop: Option<Arc<AtomicBool>>,
    /// Cycles in a row whose reads may fail (after the bus's retries) before giving up.
    pub max_failed_cycles: u32,
    /// Largest distance allowed between the arm and the trajectory's start, rad.
    pub max_start_distance: f64,
    /// Lead of the goals over the trajectory, s: each goal is `q(t) + q'(t) lead` (`q'` by
    /// central differences of the samples), which makes up for a servo's position-loop lag.
    /// 0 turns it off.
    pub lead_s: f64,
    /// Gain of the tracking correction, 1/s: the goals carry the integral of
    /// `gain (planned - measured)`, which takes out a P-like servo's sag under load.
    /// 0 turns it off.
    pub tracking_gain: f64,
    /// Largest tracking correction of a joint, rad.
    pub max_correction: f64,
    /// The correction the goals carry from the first cycle, rad (e.g. the sag measured while
    /// settling on the start); kept within [`FollowOptions::max_correction`].
    pub initial_correction: Joints,
    /// Read the whole state each cycle (speeds, loads, temperatures, voltages;
    /// [`CycleInfo::state`]) instead of the positions alone.
    pub read_state: bool,
    /// What to do with a servo that raises an alarm.
    pub on_alarm: OnAlarm,
}

impl FollowOptions {
    /// `rate_hz` for `duration_s`, torque off on error, at most 3 failed cycles in a row.
    #[must_use]
    pub fn new(rate_hz: f64, duration_s: f64) -> Self {
        FollowOptions {
            rate_hz,
            duration_s,
            on_error: OnError::TorqueOff,
            stop: None,
            max_failed_cycles: 3,
            max_start_distance: 0.1,
            lead_s: 0.0,
            tracking_gain: 0.0,
            max_correction: 0.2,
            initial_correction: Joints::zeros(),
            read_state: false,
            on_alarm: OnAlarm::ServoOff,
        }
    }
}

/// What the follower reports for each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleInfo {
    /// Cycle number from 0.
    pub index: usize,
    /// Planned time in the trajectory, s.
    pub t: f64,
    /// The trajectory's position at `t`, rad.
    pub planned: Joints,
    /// The goal sent (the planned position with lead and correction, within the limits), rad.
    pub goal: Joints,
    /// The measured position after the goal was sent, rad (None if the read failed).
    pub measured: Option<Joints>,
    /// The whole measured state with [`FollowOptions::read_state`] (None otherwise, or if
    /// the read failed).
    pub state: Option<ArmState>,
    /// How late the cycle started, s.
    pub late_s: f64,
    /// How long the cycle's bus work took, s.
    pub busy_s: f64,
    /// The health watch's last reading of each joint's servo (temperature, voltage, when),
    /// None for a servo not yet read ([`crate::health::HealthWatch::readings`]).
    pub health: [Option<crate::health::ServoReading>; 4],
}

/// Minimum, mean and maximum of a series.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Summary {
    /// Smallest.
    pub min: f64,
    /// Mean.
    pub mean: f64,
    /// Largest.
    pub max: f64,
}

/// Why a motion ended before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The stop flag was set.
    Requested,
    /// The per-cycle callback asked to stop.
    Caller,
}

/// The follower's results.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FollowReport {
    /// Cycles run.
    pub cycles: usize,
    /// Cycles planned.
    pub planned_cycles: usize,
    /// Cycles whose read failed after the retries.
    pub failed_cycles: usize,
    /// Cycles whose bus work took longer than the period.
    pub overruns: usize,
    /// Largest |planned - measured| per joint, rad.
    pub max_following_error: Joints,
    /// RMS of planned - measured per joint, rad.
    pub rms_following_error: Joints,
    /// The tracking correction the goals carried at the end, rad.
    pub final_correction: Joints,
    /// The joint (1-based) whose servo's torque was turned off after its alarm
    /// ([`OnAlarm::ServoOff`]).
    pub servo_off: Option<usize>,
    /// Bus time per cycle, s.
    pub busy_s: Summary,
    /// Start lateness per cycle, s.
    pub late_s: Summary,
    /// Time from the first to the last cycle, s (on the transport's clock).
    pub elapsed_s: f64,
    /// Set if the motion was stopped early.
    pub stopped: Option<StopReason>,
}

impl FollowReport {
    /// The rate the cycles ran at on the transport's clock, Hz (0 with fewer than two).
    #[must_use]
    pub fn cycle_rate_hz(&self) -> f64 {
        if self.cycles < 2 || self.elapsed_s <= 0.0 {
            return 0.0;
        }
        (self.cycles - 1) as f64 / self.elapsed_s
    }

    /// A warning when the cycles ran more than 5 % below `rate_hz` (the trajectory then
    /// took longer than planned), saying why: the bus time per cycle against the period.
    #[must_use]
    pub fn rate_warning(&self, rate_hz: f64) -> Option<String> {
        let rate = self.cycle_rate_hz();
        if self.cycles < 2 || !rate_hz.is_finite() || rate_hz <= 0.0 || rate >= 0.95 * rate_hz {
            return None;
        }
        let period_ms = 1e3 / rate_hz;
        let cause = if self.busy_s.mean * 1e3 > 0.8 * period_ms {
            format!(
                "each cycle's bus round trip took {:.1} ms on average (max {:.1} ms) against a period of {period_ms:.1} ms; a USB adapter's latency timer is the usual cause (`arm-cli ports` shows it, `arm-cli ports --fix-latency` sets it to 1 ms)",
                self.busy_s.mean * 1e3,
                self.busy_s.max * 1e3
            )
        } else {
            format!(
                "the bus took {:.1} ms a cycle of the {period_ms:.1} ms period, so the host itself was late (a loaded machine)",
                self.busy_s.mean * 1e3
            )
        };
        Some(format!(
            "the run fell behind its rate: {rate:.0} cycles/s against {rate_hz:.0} Hz ({} cycles in {:.2} s); {cause}",
            self.cycles, self.elapsed_s
        ))
    }
}

/// The follower's failure: the error and what had been done until then. The arm was
/// stopped as [`FollowOptions::on_error`] says.
#[derive(Debug, thiserror::Error)]
#[error("{error} (after {} of {} cycles)", report.cycles, report.planned_cycles)]
pub struct FollowError {
    /// What went wrong.
    #[source]
    pub error: ArmError,
    /// The report up to the failure.
    pub report: Box<FollowReport>,
}

fn fail(error: ArmError, report: &FollowReport) -> FollowError {
    FollowError {
        error,
        report: Box::new(report.clone()),
    }
}

/// The follower's running sums and its tracking correction.
struct CycleStats {
    correction: Joints,
    sq: Joints,
    consecutive: u32,
    busy_sum: f64,
    late_sum: f64,
    measured: usize,
}

impl CycleStats {
    fn new(opts: &FollowOptions) -> Self {
        let m = opts.max_correction;
        CycleStats {
            correction: opts.initial_correction.map(|c| c.clamp(-m, m)),
            sq: Joints::zeros(),
            consecutive: 0,
            busy_sum: 0.0,
            late_sum: 0.0,
            measured: 0,
        }
    }

    /// Timing of one cycle.
    fn add(&mut self, report: &mut FollowReport, late: f64, busy: f64, period: f64) {
        if busy > period {
            report.overruns += 1;
        }
        let first = report.cycles == 1;
        self.busy_sum += busy;
        self.late_sum += late;
        for (s, v) in [(&mut report.busy_s, busy), (&mut report.late_s, late)] {
            s.min = if first { v } else { s.min.min(v) };
            s.max = if first { v } else { s.max.max(v) };
        }
    }

    /// The following error of one measured cycle, and the correction it brings.
    fn track(
        &mut self,
        report: &mut FollowReport,
        (planned, measured): (&Joints, &Joints),
        period: f64,
        opts: &FollowOptions,
    ) {
        let e: Joints = planned - measured;
        report.max_following_error = report
            .max_following_error
            .zip_map(&e, |m, e| m.max(e.abs()));
        self.sq += e.component_mul(&e);
        self.measured += 1;
        let m = opts.max_correction;
        self.correction =
            (self.correction + e * (opts.tracking_gain * period)).map(|c| c.clamp(-m, m));
    }

    fn finish(&self, report: &mut FollowReport) {
        if report.cycles > 0 {
            report.busy_s.mean = self.busy_sum / report.cycles as f64;
            report.late_s.mean = self.late_sum / report.cycles as f64;
        }
        if self.measured > 0 {
            report.rms_following_error = self.sq.map(|s| (s / self.measured as f64).sqrt());
        }
        report.final_correction = self.correction;
    }
}

/// The arm: four servos on one bus, with a calibration.
#[derive(Debug)]
pub struct Arm<T: Transport> {
    bus: Bus<T>,
    cal: Calibration,
    ids: [u8; 4],
    last_goal: Option<Joints>,
    health: HealthWatch,
}

impl Arm<SimTransport> {
    /// The simulated course arm in-process (AX-12A on 1.0 or XL430-W250 on 2.0), on a
    /// virtual clock, with the default calibration.
    ///
    /// # Errors
    /// As [`Arm::new`] (not expected for the built-in arm).
    pub fn simulated(protocol: Protocol) -> Result<Self, ArmError> {
        Arm::new(
            Bus::new(SimTransport::course_arm(protocol), protocol),
            Calibration::course(protocol),
        )
    }

    /// The simulator behind the arm.
    pub fn sim(&mut self) -> &mut crate::sim::ServoBus {
        self.bus.transport_mut().sim()
    }
}

impl Arm<SerialTransport> {
    /// Open the arm on `port` (or the calibration's port).
    ///
    /// # Errors
    /// [`ArmError::Calibration`] if there is no port; transport errors; as [`Arm::new`].
    pub fn open(cal: &Calibration, port: Option<&str>) -> Result<Self, ArmError> {
        let path = port
            .or(cal.port.as_deref())
            .ok_or_else(|| ArmError::Calibration {
                reason: "no serial port: pass --port DEV or set `port` in the calibration file"
                    .to_owned(),
            })?;
        let t = SerialTransport::open(path, cal.baud).map_err(Error::from)?;
        Arm::new(Bus::new(t, cal.protocol), cal.clone())
    }
}

/// An arm on any transport (serial or simulated), chosen at run time.
pub type DynArm = Arm<Box<dyn Transport + Send>>;

impl DynArm {
    /// The arm on `port` (or the calibration's port) if one is given, else the simulated
    /// course arm in-process with the calibration's protocol. Returns whether it is
    /// simulated, and any warnings from opening the port (e.g. the FTDI latency timer).
    ///
    /// # Errors
    /// As [`Arm::open`] and [`Arm::new`].
    pub fn open_or_simulate(
        cal: &Calibration,
        port: Option<&str>,
    ) -> Result<(Self, Vec<String>), ArmError> {
        let (t, warnings): (Box<dyn Transport + Send>, Vec<String>) =
            match port.or(cal.port.as_deref()) {
                Some(path) => {
                    let t = SerialTransport::open(path, cal.baud).map_err(Error::from)?;
                    let w = t.warnings().to_vec();
                    (Box::new(t), w)
                }
                None => (Box::new(SimTransport::course_arm(cal.protocol)), Vec::new()),
            };
        Ok((Arm::new(Bus::new(t, cal.protocol), cal.clone())?, warnings))
    }
}

fn joint_of(ids: &[u8; 4], id: u8) -> usize {
    ids.iter().position(|&i| i == id).map_or(0, |j| j + 1)
}

impl<T: Transport> Arm<T> {
    /// Check the servos (each answers, each is the calibration's model, none reports a
    /// hardware error) and make the arm.
    ///
    /// # Errors
    /// [`ArmError::Calibration`], [`ArmError::MissingServo`], [`ArmError::WrongModel`],
    /// [`ArmError::ServoAlarm`].
    pub fn new(mut bus: Bus<T>, cal: Calibration) -> Result<Self, ArmError> {
        cal.validate()?;
        if bus.protocol() != cal.protocol {
            bus.set_protocol(cal.protocol);
        }
        let ids = cal.ids();
        for (j, c) in cal.joints.iter().enumerate() {
            let ping = bus.ping(c.id).map_err(|source| match source {
                // The adapter failed (unplugged, port gone): not one servo's silence.
                crate::Error::Transport(_) => ArmError::from(source),
                source => ArmError::MissingServo {
                    joint: j + 1,
                    id: c.id,
                    source,
                },
            })?;
            let found = match ping.model_number {
                Some(m) => m,
                None => bus.read_reg(c.id, &c.model.roles().model_number)? as u16,
            };
            if found != c.model.model_number() {
                return Err(ArmError::WrongModel {
                    joint: j + 1,
                    id: c.id,
                    expected: c.model,
                    found,
                });
            }
        }
        let model = cal.joints[0].model;
        let t_limit = match model {
            Model::Ax12a => crate::tables::ax12a::TEMPERATURE_LIMIT,
            Model::Xl430W250 => xl430::TEMPERATURE_LIMIT,
        };
        let limits_c =
            ids.map(|id| f64::from(bus.read_reg(id, &t_limit).unwrap_or(t_limit.default)));
        let mut arm = Arm {
            bus,
            cal,
            ids,
            last_goal: None,
            health: HealthWatch::new(HealthLimits::for_model(model), limits_c),
        };
        arm.check_alarms()?;
        arm.health.clear();
        Ok(arm)
    }

    /// The calibration.
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// The bus (for raw access).
    pub fn bus_mut(&mut self) -> &mut Bus<T> {
        &mut self.bus
    }

    /// The bus, read-only.
    pub fn bus(&self) -> &Bus<T> {
        &self.bus
    }

    /// The transport's clock, s.
    pub fn now(&self) -> f64 {
        self.bus.transport().now().as_secs_f64()
    }

    /// Wait `seconds` on the transport's clock (virtual on the simulator).
    ///
    /// # Errors
    /// [`ArmError::NotFinite`] for a NaN or infinite wait.
    pub fn wait(&mut self, seconds: f64) -> Result<(), ArmError> {
        if !seconds.is_finite() || seconds > 1e9 {
            return Err(ArmError::NotFinite {
                what: "the wait time".to_owned(),
            });
        }
        let t = self.bus.transport().now() + Duration::from_secs_f64(seconds.max(0.0));
        self.bus.transport_mut().sleep_until(t);
        Ok(())
    }

    /// Turn a pending servo alarm into an error.
    ///
    /// # Errors
    /// [`ArmError::ServoAlarm`].
    pub fn check_alarms(&mut self) -> Result<(), ArmError> {
        let Some((id, bits)) = self.bus.take_alarm() else {
            return Ok(());
        };
        let joint = joint_of(&self.ids, id);
        let (bits, description): (u8, String) = match self.cal.protocol {
            Protocol::V1 => (bits, describe_servo_error(Protocol::V1, bits)),
            Protocol::V2 => {
                let hw = self
                    .bus
                    .read_reg(id, &xl430::HARDWARE_ERROR_STATUS)
                    .unwrap_or(0) as u8;
                (hw, describe_hw_error(hw))
            }
        };
        self.health.trip(HealthFault {
            joint,
            id,
            cause: Cause::Alarm {
                description: description.clone(),
            },
        });
        Err(ArmError::ServoAlarm {
            joint,
            id,
            bits,
            description,
        })
    }

    /// The health watch (limits, the latched fault).
    pub fn health(&self) -> &HealthWatch {
        &self.health
    }

    /// Change the health limits.
    pub fn set_health_limits(&mut self, limits: HealthLimits) {
        self.health.limits = limits;
    }

    /// Check the servos' health if a check is due (at least one servo a second): one
    /// small read of a servo's voltage and temperature on Protocol 1.0, one group read on
    /// 2.0. Called by [`Arm::positions`], so every run that reads the arm is watched.
    ///
    /// # Errors
    /// [`ArmError::Health`] (latched: every later goal is refused); bus errors.
    pub fn check_health(&mut self) -> Result<(), ArmError> {
        if let Some(f) = self.health.fault() {
            return Err(ArmError::Health(f.clone()));
        }
        let now = self.now();
        let Some(j) = self.health.due(now) else {
            return Ok(());
        };
        let model = self.cal.joints[0].model;
        let r = model.roles();
        // Voltage and temperature are neighbours in both tables.
        let (addr, len) = (
            r.present_voltage.address,
            usize::from(r.present_temperature.end() - r.present_voltage.address),
        );
        let field = |buf: &[u8], reg: &crate::tables::Register| {
            let o = usize::from(reg.address - addr);
            reg.decode(&buf[o..o + usize::from(reg.size)])
        };
        let mut buf = [0u8; 16];
        let joints: Vec<usize> = match self.cal.protocol {
            Protocol::V1 => vec![j],
            Protocol::V2 => (0..4).collect(),
        };
        for &k in &joints {
            let chunk = &mut buf[..len];
            self.bus.read(self.ids[k], addr, chunk)?;
            let t = f64::from(field(chunk, &r.present_temperature));
            let v = model.voltage_v(field(chunk, &r.present_voltage));
            self.health
                .check(k, self.ids[k], now, t, v)
                .map_err(ArmError::Health)?;
        }
        Ok(())
    }

    /// Clear servo alarms as [`crate::health::recover`] does (reboot X-series servos,
    /// re-enable the torque of AX-12A ones, then read each again). The arm is left with
    /// torque off.
    ///
    /// # Errors
    /// Bus errors; [`ArmError::ServoAlarm`] for an alarm still set after clearing.
    pub fn clear_alarms(&mut self) -> Result<(), ArmError> {
        let done = crate::health::recover(&mut self.bus, &self.cal)?;
        if let Some(d) = done.iter().find(|d| d.still.is_some()) {
            return Err(ArmError::ServoAlarm {
                joint: d.joint,
                id: d.id,
                bits: self.bus.alarm(d.id),
                description: format!("{} (still, after {})", d.alarm, d.how),
            });
        }
        self.health.clear();
        Ok(())
    }

    /// Read one range from every joint's servo: the protocol's fastest group read, and on
    /// Protocol 2.0, if that one-packet read keeps failing, one read per servo (shorter
    /// packets survive a noisy wire better).
    fn read_group(&mut self, address: u16, len: usize, out: &mut [u8]) -> Result<(), ArmError> {
        match self
            .bus
            .read_group(address, len, &self.ids, out, GroupRead::Auto)
        {
            Err(e) if e.is_transient() && self.cal.protocol == Protocol::V2 => {
                self.bus
                    .read_group(address, len, &self.ids, out, GroupRead::Each)?;
                Ok(())
            }
            r => Ok(r?),
        }
    }

    /// Servo positions, raw ticks (for calibration).
    ///
    /// # Errors
    /// Bus errors.
    pub fn raw_positions(&mut self) -> Result<[i32; 4], ArmError> {
        let reg = self.cal.joints[0].model.roles().present_position;
        let size = usize::from(reg.size);
        let mut buf = [0u8; 16];
        self.read_group(reg.address, size, &mut buf[..4 * size])?;
        Ok(core::array::from_fn(|j| {
            reg.decode(&buf[j * size..(j + 1) * size])
        }))
    }

    /// Joint angles, rad.
    ///
    /// # Errors
    /// Bus errors; [`ArmError::ServoAlarm`].
    pub fn positions(&mut self) -> Result<Joints, ArmError> {
        let raw = self.raw_positions()?;
        self.check_alarms()?;
        self.check_health()?;
        Ok(Joints::from_fn(|j, _| self.cal.angle(j, f64::from(raw[j]))))
    }

    /// Positions, speeds, loads, temperatures and voltages.
    ///
    /// # Errors
    /// Bus errors; [`ArmError::ServoAlarm`].
    pub fn state(&mut self) -> Result<ArmState, ArmError> {
        let model = self.cal.joints[0].model;
        let roles = model.roles();
        let (addr, len) = model.state_block();
        let len = usize::from(len);
        let mut buf = vec![0u8; 4 * len];
        self.read_group(addr, len, &mut buf)?;
        self.check_alarms()?;
        let field = |j: usize, r: &crate::tables::Register| {
            let o = j * len + usize::from(r.address - addr);
            r.decode(&buf[o..o + usize::from(r.size)])
        };
        let mut s = ArmState {
            q: Joints::zeros(),
            qd: Joints::zeros(),
            load: Joints::zeros(),
            temperature_c: [0.0; 4],
            voltage_v: [0.0; 4],
        };
        for j in 0..4 {
            let dir = f64::from(self.cal.joints[j].direction);
            s.q[j] = self
                .cal
                .angle(j, f64::from(field(j, &roles.present_position)));
            s.qd[j] = dir * model.speed_rad_s(field(j, &roles.present_speed));
            s.load[j] = dir * model.load_fraction(field(j, &roles.present_load));
            s.temperature_c[j] = f64::from(field(j, &roles.present_temperature));
            s.voltage_v[j] = model.voltage_v(field(j, &roles.present_voltage));
        }
        if let Some(f) = self.health.fault() {
            return Err(ArmError::Health(f.clone()));
        }
        let now = self.now();
        for j in 0..4 {
            self.health
                .check(j, self.ids[j], now, s.temperature_c[j], s.voltage_v[j])
                .map_err(ArmError::Health)?;
        }
        Ok(s)
    }

    /// The joint limits as servo position limits (ticks, low and high) of joint `j`.
    fn limit_ticks(&self, j: usize) -> (i32, i32) {
        let c = &self.cal.joints[j];
        let (a, b) = (self.cal.ticks(j, c.min), self.cal.ticks(j, c.max));
        (a.min(b).round() as i32, a.max(b).round() as i32)
    }

    /// Write the calibration's joint limits into the servos' own position limits (AX:
    /// CW/CCW Angle Limit; X: Min/Max Position Limit), so that a servo refuses a goal
    /// outside them even if a corrupted packet carried one. EEPROM, so written only with
    /// consent (the caller's: [`Arm::torque_on`] does not call it) and only the cells that
    /// differ; on X-series the torque must be off for it (it is turned off first).
    ///
    /// # Errors
    /// Bus errors.
    pub fn write_servo_limits(&mut self) -> Result<(), ArmError> {
        for j in 0..4 {
            let c = self.cal.joints[j];
            let roles = c.model.roles();
            let (lo, hi) = self.limit_ticks(j);
            let now = (
                self.bus.read_reg(c.id, &roles.min_position)?,
                self.bus.read_reg(c.id, &roles.max_position)?,
            );
            if now == (lo, hi) {
                continue;
            }
            if self.cal.protocol == Protocol::V2
                && self.bus.read_reg(c.id, &roles.torque_enable)? != 0
            {
                self.bus.write_reg(c.id, &roles.torque_enable, 0)?;
            }
            // Widen before narrowing so that the pair stays ordered; each cell only if it
            // differs (EEPROM wears).
            let order = if lo < now.0 {
                [
                    (roles.min_position, now.0, lo),
                    (roles.max_position, now.1, hi),
                ]
            } else {
                [
                    (roles.max_position, now.1, hi),
                    (roles.min_position, now.0, lo),
                ]
            };
            for (reg, was, want) in order {
                if was != want {
                    self.bus.write_reg(c.id, &reg, want)?;
                }
            }
        }
        Ok(())
    }

    /// The joints whose servo's own position limits (EEPROM) differ from the calibration's
    /// joint limits. Reads only; [`Arm::write_servo_limits`] (or `arm-cli setup`) writes
    /// them.
    ///
    /// # Errors
    /// Bus errors.
    pub fn servo_limit_differences(&mut self) -> Result<Vec<LimitDifference>, ArmError> {
        let mut out = Vec::new();
        for j in 0..4 {
            let c = self.cal.joints[j];
            let roles = c.model.roles();
            let want = self.limit_ticks(j);
            let now = (
                self.bus.read_reg(c.id, &roles.min_position)?,
                self.bus.read_reg(c.id, &roles.max_position)?,
            );
            if now != want {
                out.push(LimitDifference {
                    joint: j,
                    servo_ticks: now,
                    wanted_ticks: want,
                });
            }
        }
        Ok(out)
    }

    /// Set the speed limits (RAM), hold the present position and turn the torque on. No
    /// EEPROM cell is written: servo position limits that differ from the calibration are
    /// written only with consent ([`Arm::write_servo_limits`], `arm-cli setup`, or a run's
    /// `--write-eeprom`); see [`Arm::servo_limit_differences`].
    ///
    /// # Errors
    /// Bus errors.
    pub fn torque_on(&mut self) -> Result<(), ArmError> {
        let q = self.positions()?;
        for j in 0..4 {
            let c = self.cal.joints[j];
            let roles = c.model.roles();
            self.bus.write_reg(
                c.id,
                &roles.speed_limit,
                c.model.speed_limit_raw(c.max_speed),
            )?;
        }
        // Goal = present, so that nothing jumps (clamped into the limits).
        let q = Joints::from_fn(|j, _| q[j].clamp(self.cal.joints[j].min, self.cal.joints[j].max));
        self.send_goals(&q)?;
        for c in self.cal.joints {
            self.bus
                .write_reg(c.id, &c.model.roles().torque_enable, 1)?;
        }
        Ok(())
    }

    /// Turn the torque off on every joint (a broadcast sync write, then each servo).
    ///
    /// # Errors
    /// The first servo that could not be reached.
    pub fn torque_off(&mut self) -> Result<(), ArmError> {
        let te = self.cal.joints[0].model.roles().torque_enable;
        let _ = self.bus.sync_write(te.address, 1, &self.ids, &[0; 4]);
        let mut first = Ok(());
        for c in self.cal.joints {
            if let Err(e) = self.bus.write_reg(c.id, &te, 0) {
                if first.is_ok() {
                    first = Err(e.into());
                }
            }
        }
        first
    }

    fn send_goals(&mut self, q: &Joints) -> Result<(), ArmError> {
        if let Some(f) = self.health.fault() {
            return Err(ArmError::Health(f.clone()));
        }
        let reg = self.cal.joints[0].model.roles().goal_position;
        let size = usize::from(reg.size);
        let mut data = [0u8; 16];
        for j in 0..4 {
            let t = self.cal.ticks(j, q[j]).round() as i32;
            data[j * size..(j + 1) * size].copy_from_slice(&reg.encode(t)[..size]);
        }
        self.bus
            .sync_write(reg.address, size, &self.ids, &data[..4 * size])?;
        self.last_goal = Some(*q);
        Ok(())
    }

    /// Send goal positions (rad) to every joint in one sync write, after checking the
    /// limits.
    ///
    /// # Errors
    /// [`ArmError::JointLimit`], [`ArmError::NotFinite`] (nothing sent); bus errors.
    pub fn command(&mut self, q: &Joints) -> Result<(), ArmError> {
        self.cal.check(q, None)?;
        self.send_goals(q)
    }

    /// The last goal sent.
    pub fn last_goal(&self) -> Option<Joints> {
        self.last_goal
    }

    /// Stop after an error: torque off or hold, best effort.
    pub fn safe_stop(&mut self, mode: OnError) {
        match mode {
            OnError::TorqueOff => {
                let _ = self.torque_off();
            }
            OnError::Hold => {
                if let Ok(raw) = self.raw_positions() {
                    let q = Joints::from_fn(|j, _| {
                        self.cal
                            .angle(j, f64::from(raw[j]))
                            .clamp(self.cal.joints[j].min, self.cal.joints[j].max)
                    });
                    let _ = self.send_goals(&q);
                }
            }
        }
    }

    /// Check a whole trajectory (limits, speeds, start) and sample it; nothing is sent.
    ///
    /// # Errors
    /// [`ArmError::Options`], [`ArmError::JointLimit`], [`ArmError::SpeedLimit`],
    /// [`ArmError::NotFinite`].
    pub fn plan(
        &self,
        mut trajectory: impl FnMut(f64) -> Joints,
        opts: &FollowOptions,
    ) -> Result<Vec<Joints>, ArmError> {
        if !(opts.rate_hz.is_finite() && opts.rate_hz > 0.0 && opts.rate_hz <= 10_000.0) {
            return Err(ArmError::Options {
                reason: "rate_hz must be in (0, 10000]",
            });
        }
        if !(opts.duration_s.is_finite()
            && opts.duration_s >= 0.0
            && opts.duration_s * opts.rate_hz < 1e7)
        {
            return Err(ArmError::Options {
                reason: "duration_s must be finite, >= 0, and under 1e7 cycles",
            });
        }
        let n = (opts.duration_s * opts.rate_hz + 1e-9).floor() as usize + 1;
        let mut samples = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 / opts.rate_hz;
            let q = trajectory(t);
            self.cal.check(&q, Some(t))?;
            if let Some(prev) = samples.last() {
                let d: Joints = q - prev;
                for j in 0..4 {
                    let speed = d[j].abs() * opts.rate_hz;
                    let max = self.cal.joints[j].max_speed;
                    if speed > max * 1.000_001 {
                        return Err(ArmError::SpeedLimit {
                            joint: j + 1,
                            speed,
                            max,
                            at_time: t,
                        });
                    }
                }
            }
            samples.push(q);
        }
        Ok(samples)
    }

    /// Follow `trajectory(t)` (rad, t in s from 0) at a fixed rate: each cycle one sync
    /// write of the goals and one read of the positions (or the whole state). The whole
    /// trajectory is checked before anything is sent (limits, speeds, start). The goals
    /// carry the lead and the tracking correction of `opts`, kept within the limits. On an
    /// error (or a stop request) the arm is stopped as `opts.on_error` says, and a servo
    /// that raised an alarm as `opts.on_alarm` says. `on_cycle` sees every cycle.
    ///
    /// # Errors
    /// [`FollowError`] with the error and the report so far.
    pub fn follow(
        &mut self,
        trajectory: impl FnMut(f64) -> Joints,
        opts: &FollowOptions,
        mut on_cycle: impl FnMut(&CycleInfo),
    ) -> Result<FollowReport, FollowError> {
        self.follow_with(trajectory, opts, |c| {
            on_cycle(c);
            ControlFlow::Continue(())
        })
    }

    /// [`Arm::follow`] with a callback that can stop the motion: after
    /// `ControlFlow::Break` the arm is stopped as `opts.on_error` says and the report says
    /// [`StopReason::Caller`] (e.g. a recording that cannot be written).
    ///
    /// # Errors
    /// As [`Arm::follow`].
    pub fn follow_with(
        &mut self,
        trajectory: impl FnMut(f64) -> Joints,
        opts: &FollowOptions,
        mut on_cycle: impl FnMut(&CycleInfo) -> ControlFlow<()>,
    ) -> Result<FollowReport, FollowError> {
        let mut report = FollowReport::default();
        let samples = self
            .checked_samples(trajectory, opts)
            .map_err(|e| fail(e, &report))?;
        report.planned_cycles = samples.len();
        let period = 1.0 / opts.rate_hz;
        let mut stats = CycleStats::new(opts);
        let t0 = self.now();
        for k in 0..samples.len() {
            if opts
                .stop
                .as_ref()
                .is_some_and(|s| s.load(Ordering::Relaxed))
            {
                self.safe_stop(opts.on_error);
                report.stopped = Some(StopReason::Requested);
                break;
            }
            let planned = samples[k];
            let goal = self.led_goal(&samples, k, &stats.correction, opts);
            let sched = t0 + k as f64 * period;
            self.bus
                .transport_mut()
                .sleep_until(Duration::from_secs_f64(sched));
            let start = self.now();
            let result = self.send_goals(&goal).and_then(|()| self.read_cycle(opts));
            let busy = self.now() - start;
            report.cycles = k + 1;
            let read = match result {
                Ok(read) => {
                    stats.consecutive = 0;
                    Some(read)
                }
                Err(ArmError::Bus(e))
                    if e.is_transient() && stats.consecutive < opts.max_failed_cycles =>
                {
                    report.failed_cycles += 1;
                    stats.consecutive += 1;
                    None
                }
                Err(e) => {
                    if matches!(&e, ArmError::Bus(b) if b.is_transient()) {
                        report.failed_cycles += 1;
                    }
                    report.servo_off = self.stop_after(&e, opts);
                    stats.finish(&mut report);
                    return Err(fail(e, &report));
                }
            };
            stats.add(&mut report, start - sched, busy, period);
            let (measured, state) = read.unzip();
            if let Some(m) = measured {
                stats.track(&mut report, (&planned, &m), period, opts);
            }
            report.elapsed_s = self.now() - t0;
            let info = CycleInfo {
                index: k,
                t: k as f64 * period,
                planned,
                goal,
                measured,
                state: state.flatten(),
                late_s: start - sched,
                busy_s: busy,
                health: self.health.readings(),
            };
            if on_cycle(&info).is_break() {
                self.safe_stop(opts.on_error);
                report.stopped = Some(StopReason::Caller);
                break;
            }
        }
        stats.finish(&mut report);
        Ok(report)
    }

    /// The sampled trajectory, checked (options, limits, speeds, start); nothing is sent.
    fn checked_samples(
        &mut self,
        trajectory: impl FnMut(f64) -> Joints,
        opts: &FollowOptions,
    ) -> Result<Vec<Joints>, ArmError> {
        for (value, what) in [
            (opts.lead_s, "lead_s must be finite and >= 0"),
            (opts.tracking_gain, "tracking_gain must be finite and >= 0"),
            (
                opts.max_correction,
                "max_correction must be finite and >= 0",
            ),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ArmError::Options { reason: what });
            }
        }
        if !opts.initial_correction.iter().all(|c| c.is_finite()) {
            return Err(ArmError::NotFinite {
                what: "the initial correction".to_owned(),
            });
        }
        let samples = self.plan(trajectory, opts)?;
        let here = self.positions()?;
        for j in 0..4 {
            let distance = (samples[0][j] - here[j]).abs();
            if distance > opts.max_start_distance {
                return Err(ArmError::StartTooFar {
                    joint: j + 1,
                    distance,
                });
            }
        }
        Ok(samples)
    }

    /// The goal of cycle `k`: the sample plus its velocity times the lead plus the
    /// correction, within the calibration's limits.
    fn led_goal(
        &self,
        samples: &[Joints],
        k: usize,
        correction: &Joints,
        opts: &FollowOptions,
    ) -> Joints {
        let (prev, next) = (k.saturating_sub(1), (k + 1).min(samples.len() - 1));
        let velocity = if next > prev {
            (samples[next] - samples[prev]) * (opts.rate_hz / (next - prev) as f64)
        } else {
            Joints::zeros()
        };
        let raw = samples[k] + velocity * opts.lead_s + correction;
        Joints::from_fn(|j, _| raw[j].clamp(self.cal.joints[j].min, self.cal.joints[j].max))
    }

    /// One cycle's read: the positions, or the whole state with `opts.read_state`.
    fn read_cycle(&mut self, opts: &FollowOptions) -> Result<(Joints, Option<ArmState>), ArmError> {
        if opts.read_state {
            let s = self.state()?;
            Ok((s.q, Some(s)))
        } else {
            Ok((self.positions()?, None))
        }
    }

    /// Stop after the error `e` of a motion: as `opts.on_error` says, then a servo that
    /// raised an alarm torque off ([`OnAlarm::ServoOff`], last, so that no hold goal
    /// follows). Returns that servo's joint (1-based).
    fn stop_after(&mut self, e: &ArmError, opts: &FollowOptions) -> Option<usize> {
        self.safe_stop(opts.on_error);
        match (e, opts.on_alarm) {
            (ArmError::ServoAlarm { joint, id, .. }, OnAlarm::ServoOff) => {
                let te = self.cal.joints[0].model.roles().torque_enable;
                // Best effort: the error already says what happened.
                let _ = self.bus.write_reg(*id, &te, 0);
                Some(*joint)
            }
            _ => None,
        }
    }

    /// Move gently to the calibration's rest pose ([`Calibration::rest_pose`]) at a peak
    /// joint speed of [`REST_SPEED`] (at most the joints' speed limits), let it settle, then
    /// turn the torque off. An arm whose torque is already off everywhere stays as it is.
    /// Refused (nothing moves, torque stays on) while the health watch holds a fault; a
    /// failed move leaves the arm holding where it is, torque on.
    ///
    /// # Errors
    /// [`ArmError::Health`], the move's error.
    pub fn rest(&mut self) -> Result<(), ArmError> {
        if let Some(f) = self.health.fault() {
            return Err(ArmError::Health(f.clone()));
        }
        let to = self.cal.rest_pose();
        self.cal.check(&to, None)?;
        let mut any_on = false;
        for c in self.cal.joints {
            any_on |= self.bus.read_reg(c.id, &c.model.roles().torque_enable)? != 0;
        }
        if !any_on {
            return Ok(());
        }
        let here = self.positions()?;
        // A rest-to-rest quintic peaks at 1.875 x its mean speed.
        let duration = (0..4)
            .map(|j| {
                let peak = REST_SPEED.min(0.9 * self.cal.joints[j].max_speed);
                (to[j] - here[j]).abs() * 1.875 / peak
            })
            .fold(0.5, f64::max);
        let mut o = FollowOptions::new(50.0, duration);
        o.on_error = OnError::Hold;
        self.move_to(&to, duration, Some(&o)).map_err(|e| e.error)?;
        // The servos lag their goals a little; let them arrive before they go limp.
        self.wait(0.3)?;
        self.torque_off()
    }

    /// End a run: with no health fault, [`Arm::rest`] (or, with `rest == false`, leave the
    /// arm holding where it is, torque on); with a fault, no move: the arm goes limp at once
    /// ([`OnAlarm::ServoOff`]) or holds ([`OnAlarm::AsOnError`]).
    ///
    /// # Errors
    /// As [`Arm::rest`]; the torque-off's bus error.
    pub fn release(&mut self, rest: bool, on_alarm: OnAlarm) -> Result<Released, ArmError> {
        if self.health.fault().is_some() {
            return match on_alarm {
                OnAlarm::ServoOff => self.torque_off().map(|()| Released::Limp),
                OnAlarm::AsOnError => Ok(Released::Held),
            };
        }
        if !rest {
            return Ok(Released::Held);
        }
        self.rest().map(|()| Released::Rested)
    }

    /// Move smoothly (zero speed at both ends) from the present position to `q` in
    /// `duration_s`, at 50 Hz.
    ///
    /// # Errors
    /// As [`Arm::follow`].
    pub fn move_to(
        &mut self,
        q: &Joints,
        duration_s: f64,
        opts: Option<&FollowOptions>,
    ) -> Result<FollowReport, FollowError> {
        let start = self.positions().map_err(|error| FollowError {
            error,
            report: Box::default(),
        })?;
        let target = *q;
        let mut o = opts
            .cloned()
            .unwrap_or_else(|| FollowOptions::new(50.0, duration_s));
        o.duration_s = duration_s;
        let d = duration_s.max(1e-9);
        self.follow(
            move |t| {
                let s = (t / d).clamp(0.0, 1.0);
                let b = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                start + (target - start) * b
            },
            &o,
            |_| {},
        )
    }
}

/// Words for X-series Hardware Error Status bits.
#[must_use]
pub fn describe_hw_error(bits: u8) -> String {
    const NAMES: [(u8, &str); 5] = [
        (xl430::HW_INPUT_VOLTAGE, "input voltage error"),
        (xl430::HW_OVERHEATING, "overheating"),
        (xl430::HW_ENCODER, "motor encoder error"),
        (xl430::HW_ELECTRICAL_SHOCK, "electrical shock"),
        (xl430::HW_OVERLOAD, "overload"),
    ];
    bit_words(bits, &NAMES, "a hardware alert")
}
