//! `arm-cli task show NAME`: a task's settings as a commented TOML file to start from.

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use serde::Serialize;

/// Arguments of `arm-cli task`.
#[derive(Args, Debug)]
pub struct TaskArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: TaskCommand,
}

/// The `task` subcommands.
#[derive(Subcommand, Debug)]
pub enum TaskCommand {
    /// Print a task's default settings as a TOML file for `--task FILE.toml`
    /// (`arm-cli task show circle > circle.toml`).
    Show {
        /// The task: circle, probe, trace, rings, teach, replay or follow.
        name: String,
    },
}

/// The tasks that read `--task FILE.toml`, by name.
pub const TASKS: [&str; 7] = [
    "circle", "probe", "trace", "rings", "teach", "replay", "follow",
];

fn file_of<T: Serialize + Default>(name: &str) -> Result<String> {
    let body = toml::to_string(&T::default())?;
    Ok(format!(
        "# The {name} task's default settings: `arm-cli {name} --task {name}.toml`.\n\
         # Edit what you need and delete the rest; unknown fields are refused, and options\n\
         # on the command line override the file. Units: SI (m, rad, s, N) unless the\n\
         # name says otherwise (_mm millimetres, _ms milliseconds, _deg degrees, _n newtons).\n\
         # `arm-cli {name} --help` says what each setting does.\n\n{body}"
    ))
}

/// The commented TOML file of task `name`.
///
/// # Errors
/// An unknown task name.
pub fn show(name: &str) -> Result<String> {
    match name {
        "circle" => file_of::<crate::tasks::spec::CircleTask>(name),
        "teach" => file_of::<crate::tasks::teach::TeachTask>(name),
        "replay" => file_of::<crate::tasks::replay::ReplayTask>(name),
        "follow" => file_of::<crate::tasks::follow::FollowTask>(name),
        #[cfg(feature = "vision")]
        "probe" => file_of::<crate::tasks::probe::ProbeTask>(name),
        #[cfg(feature = "vision")]
        "trace" => file_of::<crate::tasks::trace::TraceTask>(name),
        #[cfg(feature = "vision")]
        "rings" => file_of::<crate::tasks::rings::RingsTask>(name),
        _ => bail!(
            "task {name:?}: use one of {} (the tasks that read --task FILE.toml)",
            TASKS.join(", ")
        ),
    }
}

/// Runs `arm-cli task`.
///
/// # Errors
/// As [`show`].
pub fn run(a: &TaskArgs) -> Result<()> {
    match &a.command {
        TaskCommand::Show { name } => {
            print!("{}", show(name)?);
            Ok(())
        }
    }
}
