//! Argument groups shared by several commands, each turned into the plain value the tasks
//! take (one flattened struct per concern, so that a command adds a group with one line).

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{Result, bail};
use arm_hw::arm::Calibration;
use clap::Args;

use crate::cmd::hw::ProtocolArg;
use crate::profile;

use crate::tasks::spec::{Outputs, TargetSpec};

/// Options choosing the arm.
#[derive(Args, Debug, Clone, Default)]
pub struct TargetArgs {
    /// Serial port of a real arm (e.g. /dev/ttyUSB0); the simulated arm when absent.
    #[arg(long, value_name = "DEV")]
    pub port: Option<String>,
    /// Use the simulated servo bus in-process (the default; cannot be combined with --port).
    #[arg(long, conflicts_with = "port")]
    pub sim: bool,
    /// Per-arm calibration file (TOML: port, protocol, IDs, offsets, directions, limits).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Dynamixel protocol of the simulated arm: 1 (AX-12A) or 2 (XL430-W250).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub protocol: u8,
    /// The simulated servos' habits (e.g. --realistic, --heat-servo 3).
    #[command(flatten)]
    pub habits: crate::cmd::hw::HabitArgs,
    /// Leave the arm holding its last pose, torque on, at the end (default: go gently to
    /// the calibration's rest pose, then torque off).
    #[arg(long)]
    pub no_rest: bool,
    /// Write the servos' EEPROM cells that differ from the profile (angle limits, return
    /// delay) before the run; without it a difference is only reported.
    #[arg(long)]
    pub write_eeprom: bool,
}

impl TargetArgs {
    /// The arm these options name.
    #[must_use]
    pub fn spec(&self) -> TargetSpec {
        TargetSpec {
            port: self.port.clone(),
            calibration: self.calibration.clone(),
            protocol: self.protocol,
            habits: self.habits.habits(),
            rest: !self.no_rest,
            write_eeprom: self.write_eeprom,
        }
    }
}

/// How a run goes: on which arm, on which clock, recorded where, watched where.
#[derive(Args, Debug, Clone, Default)]
pub struct SessionArgs {
    /// Run the simulation on its virtual clock as fast as the CPU allows (no progress).
    #[arg(long)]
    pub fast: bool,
    /// Record the run as MCAP (ROS 2 profile) into this file. An existing file is refused
    /// unless --force. The run writes FILE.mcap.partial and renames it at its end (Ctrl-C
    /// included); a run that is killed leaves FILE.mcap.partial for `arm-cli recover`.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Replace --record's file (teach: --out's) if it exists.
    #[arg(long)]
    pub force: bool,
    /// Where to run: the simulated arm by default.
    #[command(flatten)]
    pub target: TargetArgs,
    /// Live views.
    #[command(flatten)]
    pub live: crate::cmd::live::LiveArgs,
}

impl SessionArgs {
    /// What the run writes and serves, with the figures into `plots`.
    #[must_use]
    pub fn outputs(&self, plots: Option<PathBuf>) -> Outputs {
        Outputs {
            fast: self.fast,
            record: self.record.clone(),
            force: self.force,
            plots,
            command_line: command_line(),
            live: self.live.live.clone(),
        }
    }

    /// Runs `task` on the arm of these arguments with the model file `model` (the
    /// built-in arm without one), then prints the report as JSON or with `print`.
    ///
    /// # Errors
    /// A model file that cannot be used; as [`crate::session::run_task`].
    pub fn run_and_print<T: crate::session::Task>(
        &self,
        task: &T,
        model: Option<&std::path::Path>,
        json: bool,
        print: impl FnOnce(&T::Output),
    ) -> Result<()> {
        let model = crate::model_file::load_model(model)?;
        let r = crate::session::run_task(&model, task, &self.target.spec(), &self.outputs(None))?;
        if json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            print(&r);
        }
        Ok(())
    }
}

/// Which arm a bench command works on: a profile, a calibration file, or the course arm of a
/// protocol.
#[derive(Args, Debug, Clone)]
pub struct ProfileArgs {
    /// The arm's profile (a name under the config directory, or a file).
    #[arg(long, value_name = "NAME")]
    pub arm: Option<String>,
    /// A calibration file instead of a profile.
    #[arg(long, value_name = "FILE", conflicts_with = "arm")]
    pub calibration: Option<PathBuf>,
    /// Protocol, without a profile (1: AX-12A, 2: XL430-W250).
    #[arg(long, value_enum, default_value = "1")]
    pub protocol: ProtocolArg,
}

impl ProfileArgs {
    /// The profile's (or the file's) calibration; the course arm's of `--protocol` when
    /// neither is given.
    ///
    /// # Errors
    /// A named profile or file that is missing or invalid.
    pub fn calibration(&self) -> Result<Calibration> {
        Ok(
            match profile::load(self.arm.as_deref(), self.calibration.as_deref())? {
                Some((_, c)) => c,
                None => Calibration::course(self.protocol.into()),
            },
        )
    }
}

/// Ask `prompt` on the terminal; true for y or yes. `when_closed` says what to do instead
/// when standard input is closed (the error then).
///
/// # Errors
/// Standard input closed or unreadable.
pub fn ask(prompt: &str, when_closed: &str) -> Result<bool> {
    eprint!("{prompt} [y/N] ");
    std::io::stderr().flush()?;
    let mut line = String::new();
    if std::io::stdin().lock().read_line(&mut line)? == 0 {
        bail!("standard input closed: {when_closed}");
    }
    Ok(matches!(line.trim(), "y" | "Y" | "yes"))
}

/// The command line as one string, for the recording's metadata.
#[must_use]
pub fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}
