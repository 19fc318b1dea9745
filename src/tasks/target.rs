//! Where a task runs: the simulated arm (default) or a real one on a serial port.

use std::path::PathBuf;

use anyhow::{Result, bail};
use arm_core::{ArmModel, Joints};
use clap::Args;

use crate::record::JointSample;

/// Options choosing the arm.
#[derive(Args, Debug, Clone, Default)]
pub struct TargetArgs {
    /// Serial port of a real arm (e.g. /dev/ttyUSB0); the simulated arm when absent.
    #[arg(long, value_name = "DEV")]
    pub port: Option<String>,
    /// Per-arm calibration file (TOML: port, protocol, IDs, offsets, directions).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
}

/// An arm a task can drive, one control cycle at a time.
pub trait ArmTarget {
    /// `simulated` or the port.
    fn name(&self) -> String;
    /// The calibration in use, as text for the recording's metadata.
    fn calibration_text(&self) -> String;
    /// Move smoothly to `q` (rad) within `duration` seconds and wait there.
    fn go_to(&mut self, q: &Joints, duration: f64) -> Result<()>;
    /// Command `q` (rad), let `dt` seconds pass (virtual time on the simulator in
    /// `--fast`), and read the arm back.
    fn cycle(&mut self, q: &Joints, dt: f64) -> Result<JointSample>;
    /// Stop safely: hold the present position.
    fn stop(&mut self) -> Result<()>;
}

/// Open the arm chosen by `args`.
pub fn open_target(
    _model: &ArmModel,
    args: &TargetArgs,
    _fast: bool,
) -> Result<Box<dyn ArmTarget>> {
    let _ = args;
    bail!("the simulated arm (arm-hw) is not wired in yet; use --no-run")
}
