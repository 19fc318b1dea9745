//! What a task does, described once: plain values with every setting, built from the
//! command line (src/cmd), from Python (`armcore`) or from a TOML file, and checked once
//! ([`CircleTask::validate`], [`ProbeTask::validate`], [`MoveTask::validate`]) with errors
//! that name the field. The report, the plots, the run, the recording's metadata and the
//! Python results all read the checked value; nothing below rebuilds a default of its own.

use std::path::{Path, PathBuf};

use crate::plan::{Interpolant as PlanInterpolant, PlanConfig};
use anyhow::{Context, Result, bail};
use arm_core::circle::Circle;
use nalgebra::Vector3;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

#[cfg(feature = "vision")]
pub use crate::tasks::probe::ProbeTask;

/// Control rate of every trajectory sent to an arm, Hz.
pub const CONTROL_RATE_HZ: f64 = 100.0;
/// Most knots and configurations a circle plan holds.
pub const MAX_KNOTS: usize = 181;
/// Most samples a circle plan holds (also the longest run: 20 s at [`CONTROL_RATE_HZ`]).
pub const MAX_SAMPLES: usize = 2001;

/// The error of a field: `name (--flag): reason`.
fn bad<T>(field: &str, reason: impl std::fmt::Display) -> Result<T> {
    bail!("{field}: {reason}")
}

fn check_range(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if !(value.is_finite() && (lo..=hi).contains(&value)) {
        return bad(
            field,
            format!("must be between {lo} and {hi} {unit}, got {value}"),
        );
    }
    Ok(())
}

/// Read a task from a TOML file; unknown fields are refused, missing ones take their
/// defaults.
pub fn load<T: DeserializeOwned + Serialize>(path: &Path) -> Result<T> {
    let text = crate::files::read_text(path, crate::files::MAX_SETTINGS_BYTES)
        .with_context(|| format!("cannot read the task file {}", path.display()))?;
    crate::files::from_toml(&text).map_err(|e| {
        // The message keeps its lines: a TOML error's caret is on the line below the text.
        anyhow::anyhow!(
            "task file {}:\n{}",
            path.display(),
            e.to_string().trim_end()
        )
    })
}

/// How the trajectory passes between the knots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolant {
    /// Quintic joint segments, zero joint accelerations at the knots (problem 6).
    #[default]
    Quintic,
    /// C2 cubic spline of the joint angles through the knots.
    JointSpline,
    /// C2 cubic spline of the tip position through the knots, IK per sample.
    TaskSpline,
    /// The exact circle, IK per sample.
    ExactCircle,
}

impl Interpolant {
    /// The name on the command line and in files.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Interpolant::Quintic => "quintic",
            Interpolant::JointSpline => "joint-spline",
            Interpolant::TaskSpline => "task-spline",
            Interpolant::ExactCircle => "exact-circle",
        }
    }
}

impl From<PlanInterpolant> for Interpolant {
    fn from(a: PlanInterpolant) -> Self {
        match a {
            PlanInterpolant::Quintic => Interpolant::Quintic,
            PlanInterpolant::JointSpline => Interpolant::JointSpline,
            PlanInterpolant::TaskSpline => Interpolant::TaskSpline,
            PlanInterpolant::ExactCircle => Interpolant::ExactCircle,
        }
    }
}

impl From<Interpolant> for PlanInterpolant {
    fn from(a: Interpolant) -> Self {
        match a {
            Interpolant::Quintic => PlanInterpolant::Quintic,
            Interpolant::JointSpline => PlanInterpolant::JointSpline,
            Interpolant::TaskSpline => PlanInterpolant::TaskSpline,
            Interpolant::ExactCircle => PlanInterpolant::ExactCircle,
        }
    }
}

/// The timing of the circle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Time per segment, s; absent: 8 s over the whole circle, `8 / (knots - 1)`.
    pub segment_time_s: Option<f64>,
    /// Tip speed at the inner knots, mm/s (problem 6: 27).
    pub knot_speed_mm_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            segment_time_s: None,
            knot_speed_mm_s: 27.0,
        }
    }
}

/// What the run does with a servo that raises an alarm (overload, overheating).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlarmAction {
    /// Turn that servo's torque off; the other joints hold where they are.
    #[default]
    ServoOff,
    /// Every joint holds where it is, torque on (the alarmed servo too, unless its own
    /// shutdown setting turned it off).
    Hold,
}

/// How the goals sent make up for the servos' lag and sag: each goal is
/// `q(t) + q'(t) lead + c`, `c` the integral of `gain (planned - measured)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tracking {
    /// Lead of the goals over the plan, ms (the simulated AX-12A lags about 25 ms); 0: off.
    pub lead_ms: f64,
    /// Gain of the tracking correction, 1/s; 0: off.
    pub gain_per_s: f64,
    /// What to do with a servo that raises an alarm.
    pub on_alarm: AlarmAction,
}

impl Default for Tracking {
    fn default() -> Self {
        Tracking {
            lead_ms: 25.0,
            gain_per_s: 5.0,
            on_alarm: AlarmAction::ServoOff,
        }
    }
}

impl Tracking {
    /// Check the settings (the error names the field).
    ///
    /// # Errors
    /// A setting out of its range.
    pub fn validate(&self) -> Result<()> {
        check_range(
            "tracking.lead_ms (--lead-ms)",
            self.lead_ms,
            0.0,
            200.0,
            "ms",
        )?;
        check_range(
            "tracking.gain_per_s (--tracking-gain)",
            self.gain_per_s,
            0.0,
            50.0,
            "per second (0 turns it off)",
        )
    }
}

/// The circle task (problems 3-10): the circle, its trajectory, its dynamics and how it is
/// run. SI units where a name carries none; `_mm`, `_ms`, `_n` say otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CircleTask {
    /// Circle centre x y z, mm (the circle lies in the plane x = centre x).
    pub centre_mm: [f64; 3],
    /// Circle radius, mm.
    pub radius_mm: f64,
    /// Configurations of problem 3, the closing one included.
    pub points: usize,
    /// Stylus pitch, rad (0 = horizontal).
    pub pitch_rad: f64,
    /// Knots evenly spaced on the circle, both ends included (5: problem 6).
    pub knots: usize,
    /// How the trajectory passes between the knots.
    pub interpolant: Interpolant,
    /// Samples over the whole trajectory, both ends included (problem 7's table and the
    /// figures; the run itself is sampled at the control rate).
    pub samples: usize,
    /// Weight at the tip, N, along gravity (problem 9: 1 N); the run's commanded torques
    /// include holding it.
    pub payload_n: f64,
    /// Segment time and knot speed.
    pub timing: Timing,
    /// Lead, sag correction and alarm handling of the run.
    pub tracking: Tracking,
}

impl Default for CircleTask {
    fn default() -> Self {
        let c = Circle::dtu();
        CircleTask {
            centre_mm: [c.centre.x * 1e3, c.centre.y * 1e3, c.centre.z * 1e3],
            radius_mm: c.radius * 1e3,
            points: 37,
            pitch_rad: 0.0,
            knots: 5,
            interpolant: Interpolant::Quintic,
            samples: 100,
            payload_n: 1.0,
            timing: Timing::default(),
            tracking: Tracking::default(),
        }
    }
}

/// A circle task that passed [`CircleTask::validate`]: the settings and the plan
/// configuration every consumer reads.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidCircle {
    task: CircleTask,
    plan: PlanConfig,
}

impl ValidCircle {
    /// The settings as given (defaults filled in).
    #[must_use]
    pub fn task(&self) -> &CircleTask {
        &self.task
    }

    /// The plan's configuration (problem 7's samples).
    #[must_use]
    pub fn plan(&self) -> &PlanConfig {
        &self.plan
    }

    /// The plan's configuration sampled at the control rate, for the run.
    #[must_use]
    pub fn run_plan(&self) -> PlanConfig {
        PlanConfig {
            samples: run_samples(&self.plan),
            ..self.plan
        }
    }

    /// The settings as TOML (for the recording's metadata); the same text reads back
    /// with `--task`.
    #[must_use]
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.task).unwrap_or_else(|e| format!("# not serialisable: {e}"))
    }
}

/// Samples of a plan at the control rate.
fn run_samples(cfg: &PlanConfig) -> usize {
    let total = cfg.segment_time * cfg.knots.saturating_sub(1) as f64;
    (total * CONTROL_RATE_HZ).round() as usize + 1
}

/// Checks a task file's own settings before the command line's options are applied, so
/// that an error names the file and its field, not the option (`knots = 1` in a file is
/// the file's `knots`, not `--knots`).
///
/// # Errors
/// `check`'s error, prefixed by the file and with the options' names taken out.
pub fn check_file<T>(path: &Path, task: &T, check: impl FnOnce(&T) -> Result<()>) -> Result<()> {
    check(task).map_err(|e| {
        anyhow::anyhow!(
            "task file {}: {}",
            path.display(),
            without_options(&format!("{e:#}"))
        )
    })
}

/// `msg` without its " (--option)" asides.
fn without_options(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(i) = rest.find(" (--") {
        out.push_str(&rest[..i]);
        match rest[i..].find(')') {
            Some(j) => rest = &rest[i + j + 1..],
            None => {
                rest = &rest[i..];
                break;
            }
        }
    }
    out.push_str(rest);
    out
}

impl CircleTask {
    /// Read a circle task from a TOML file.
    ///
    /// # Errors
    /// An unreadable file, unknown fields, wrong types (the message names the field).
    pub fn load(path: &Path) -> Result<Self> {
        load(path)
    }

    /// Check every setting once; the error names the field (and its flag) and what is
    /// accepted.
    ///
    /// # Errors
    /// The first invalid setting.
    pub fn validate(self) -> Result<ValidCircle> {
        for (i, v) in self.centre_mm.iter().enumerate() {
            if !v.is_finite() {
                return bad(
                    "centre_mm (--centre-mm)",
                    format!("coordinate {} is not finite", i + 1),
                );
            }
        }
        check_range("radius_mm (--radius-mm)", self.radius_mm, 1e-3, 1e4, "mm")?;
        if !(2..=MAX_KNOTS).contains(&self.points) {
            return bad(
                "points (--points)",
                format!("must be between 2 and {MAX_KNOTS}, got {}", self.points),
            );
        }
        check_range("pitch_rad (--pitch)", self.pitch_rad, -7.0, 7.0, "rad")?;
        if !(2..=MAX_KNOTS).contains(&self.knots) {
            return bad(
                "knots (--knots)",
                format!("must be between 2 and {MAX_KNOTS}, got {}", self.knots),
            );
        }
        if !(2..=MAX_SAMPLES).contains(&self.samples) {
            return bad(
                "samples (--samples)",
                format!("must be between 2 and {MAX_SAMPLES}, got {}", self.samples),
            );
        }
        check_range("payload_n (--payload)", self.payload_n, 0.0, 100.0, "N")?;
        let segment_time = self
            .timing
            .segment_time_s
            .unwrap_or(8.0 / (self.knots - 1) as f64);
        check_range(
            "timing.segment_time_s (--segment-time)",
            segment_time,
            1e-3,
            1e3,
            "s",
        )?;
        check_range(
            "timing.knot_speed_mm_s (--knot-speed-mm-s)",
            self.timing.knot_speed_mm_s,
            0.0,
            1e4,
            "mm/s",
        )?;
        self.tracking.validate()?;
        let c = Vector3::from(self.centre_mm) / 1000.0;
        let circle = Circle::in_x_plane(c, self.radius_mm / 1000.0);
        circle
            .validate()
            .context("centre_mm, radius_mm (--centre-mm, --radius-mm)")?;
        let plan = PlanConfig {
            circle,
            pitch: self.pitch_rad,
            configurations: self.points,
            knots: self.knots,
            segment_time,
            knot_speed: self.timing.knot_speed_mm_s / 1000.0,
            samples: self.samples,
            interpolant: self.interpolant.into(),
            payload: self.payload_n,
            ..PlanConfig::default()
        };
        plan.validate().context("the circle task")?;
        let total = segment_time * (self.knots - 1) as f64;
        if run_samples(&plan) > MAX_SAMPLES {
            return bad(
                "timing.segment_time_s (--segment-time)",
                format!(
                    "the trajectory lasts {total} s; runs are limited to {} s",
                    (MAX_SAMPLES - 1) as f64 / CONTROL_RATE_HZ
                ),
            );
        }
        Ok(ValidCircle { task: self, plan })
    }
}

/// Where a task runs: the simulated arm (no port) or a real one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TargetSpec {
    /// Serial port of a real arm (e.g. /dev/ttyUSB0); the simulated arm when absent.
    pub port: Option<String>,
    /// Per-arm calibration file (TOML).
    pub calibration: Option<PathBuf>,
    /// Dynamixel protocol of the simulated arm without a calibration: 1 (AX-12A) or 2
    /// (XL430-W250).
    pub protocol: u8,
    /// The simulated servos' habits (the simulated arm only; set from the command line).
    #[serde(skip)]
    pub habits: crate::tasks::target::SimHabits,
    /// At the end of the run go gently to the calibration's rest pose, then torque off
    /// (false: the arm holds its last pose, torque on; `--no-rest`).
    pub rest: bool,
    /// Write the servos' EEPROM cells that differ from the profile before the run (the
    /// user's consent, `--write-eeprom`); without it a difference is a warning.
    pub write_eeprom: bool,
}

impl Default for TargetSpec {
    fn default() -> Self {
        TargetSpec {
            port: None,
            calibration: None,
            protocol: 1,
            habits: crate::tasks::target::SimHabits::default(),
            rest: true,
            write_eeprom: false,
        }
    }
}

impl TargetSpec {
    /// Check the protocol.
    ///
    /// # Errors
    /// A protocol other than 1 or 2.
    pub fn validate(&self) -> Result<()> {
        if !matches!(self.protocol, 1 | 2) {
            return bad(
                "protocol (--protocol)",
                format!("use 1 (AX-12A) or 2 (XL430-W250), got {}", self.protocol),
            );
        }
        Ok(())
    }
}

/// What a run writes and how it is paced.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Outputs {
    /// Run the simulation on its virtual clock as fast as the CPU allows.
    pub fast: bool,
    /// Record the run as MCAP into this file (written beside it as `FILE.partial` and renamed
    /// at the end of the run, so a killed run never leaves a half file under this name).
    pub record: Option<PathBuf>,
    /// Replace `record` if it exists (`--force`); without it an existing file is refused.
    pub force: bool,
    /// Write the figures into this folder.
    pub plots: Option<PathBuf>,
    /// The command line (or Python call) for the recording's metadata.
    pub command_line: String,
    /// Serve the run live on this address (`--live`).
    pub live: Option<String>,
}

/// Where a move goes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum MoveGoal {
    /// The stylus tip to a point (base frame, mm) with a pitch (rad).
    Tip {
        /// Tip x y z, mm.
        xyz_mm: [f64; 3],
        /// Stylus pitch, rad (0 = horizontal, -pi/2 = pointing down).
        pitch_rad: f64,
    },
    /// Home: every servo at its centre.
    Home,
}

/// A point-to-point move (`move`, `home`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MoveTask {
    /// Where to.
    pub goal: MoveGoal,
    /// The start configuration of the simulated arm, rad (absent: where it is).
    pub from: Option<[f64; 4]>,
    /// The move has arrived when every joint is this close to its target, rad.
    pub tolerance_rad: f64,
}

impl Default for MoveTask {
    fn default() -> Self {
        MoveTask {
            goal: MoveGoal::Home,
            from: None,
            tolerance_rad: 0.01,
        }
    }
}

impl MoveTask {
    /// Check the goal, the start and the tolerance.
    ///
    /// # Errors
    /// The first invalid setting, named.
    pub fn validate(self) -> Result<Self> {
        if let MoveGoal::Tip { xyz_mm, pitch_rad } = self.goal {
            if !(xyz_mm.iter().all(|v| v.is_finite()) && pitch_rad.is_finite()) {
                return bad(
                    "X Y Z, --pitch",
                    "X Y Z (mm) and --pitch (rad) must be finite numbers",
                );
            }
        }
        if self.from.is_some_and(|q| !q.iter().all(|v| v.is_finite())) {
            return bad("from (--from)", "takes four finite angles in rad");
        }
        check_range(
            "tolerance_rad (--tolerance-rad)",
            self.tolerance_rad,
            1e-9,
            0.5,
            "rad",
        )?;
        Ok(self)
    }
}

/// Why a task file's `text` is refused (for tests).
#[cfg(test)]
pub(crate) fn toml_refusal<T: serde::de::DeserializeOwned + core::fmt::Debug>(
    text: &str,
) -> String {
    toml::from_str::<T>(text).unwrap_err().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_task_is_the_assignment() {
        let v = CircleTask::default().validate().unwrap();
        let p = v.plan();
        assert_eq!((p.knots, p.samples, p.configurations), (5, 100, 37));
        assert_eq!(p.segment_time, 2.0);
        assert_eq!(v.run_plan().samples, 801);
        assert_eq!(p.circle, Circle::dtu());
    }

    #[test]
    fn every_bad_setting_names_its_field() {
        let d = CircleTask::default;
        let cases: Vec<(CircleTask, &str)> = vec![
            (CircleTask { knots: 1, ..d() }, "knots (--knots)"),
            (CircleTask { samples: 0, ..d() }, "samples (--samples)"),
            (CircleTask { points: 1, ..d() }, "points (--points)"),
            (
                CircleTask {
                    payload_n: -1.0,
                    ..d()
                },
                "payload_n (--payload)",
            ),
            (
                CircleTask {
                    pitch_rad: f64::NAN,
                    ..d()
                },
                "pitch_rad (--pitch)",
            ),
            (
                CircleTask {
                    radius_mm: 0.0,
                    ..d()
                },
                "radius_mm",
            ),
            (
                CircleTask {
                    timing: Timing {
                        segment_time_s: Some(f64::NAN),
                        ..Timing::default()
                    },
                    ..d()
                },
                "timing.segment_time_s",
            ),
            (
                CircleTask {
                    timing: Timing {
                        segment_time_s: Some(10.0),
                        ..Timing::default()
                    },
                    ..d()
                },
                "runs are limited",
            ),
            (
                CircleTask {
                    tracking: Tracking {
                        lead_ms: -1.0,
                        ..Tracking::default()
                    },
                    ..d()
                },
                "tracking.lead_ms",
            ),
        ];
        for (task, field) in cases {
            let e = format!("{:#}", task.clone().validate().unwrap_err());
            assert!(e.contains(field), "{task:?}: {e}");
        }
    }

    #[test]
    fn a_file_names_unknown_and_mistyped_fields() {
        for (text, named) in [
            ("knotz = 9", "knotz"),
            ("[tracking]\nlead = 3.0", "lead"),
            ("interpolant = \"cubic\"", "joint-spline"),
        ] {
            let e = toml_refusal::<CircleTask>(text);
            assert!(e.contains(named), "{text}: {e}");
        }
        let t: CircleTask = toml::from_str(
            "knots = 21\ninterpolant = \"joint-spline\"\n[timing]\nknot_speed_mm_s = 20.0",
        )
        .unwrap();
        assert_eq!(t.knots, 21);
        assert_eq!(t.interpolant, Interpolant::JointSpline);
        assert_eq!(t.samples, 100);
        assert_eq!(t.timing.knot_speed_mm_s, 20.0);
        // The metadata's text reads back as the same task.
        let v = t.clone().validate().unwrap();
        assert_eq!(toml::from_str::<CircleTask>(&v.to_toml()).unwrap(), t);
    }

    #[test]
    fn a_file_error_names_the_field_not_the_option() {
        assert_eq!(
            without_options("knots (--knots): must be between 2 and 181, got 1"),
            "knots: must be between 2 and 181, got 1"
        );
        assert_eq!(
            without_options("a (--a) and b (--b-mm): x (--"),
            "a and b: x (--"
        );
        let t = CircleTask {
            knots: 1,
            ..CircleTask::default()
        };
        let e = check_file(Path::new("c.toml"), &t, |t| {
            t.clone().validate().map(|_| ())
        })
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "task file c.toml: knots: must be between 2 and 181, got 1"
        );
    }
}
