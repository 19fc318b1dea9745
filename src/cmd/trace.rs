//! `arm-cli trace`: follow a line drawn on the table with the stylus (simulated arm).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::session::load_task;
use crate::tasks::trace::{TraceTask, print_report};

/// Arguments of `arm-cli trace`.
#[derive(Args, Debug)]
pub struct TraceArgs {
    /// Read the task from a TOML file (seed, pen_mm, length_mm, speed_mm_s, view_mm,
    /// camera_height_mm, table_z, line_mm, [tracking]); options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// Seed of the drawn line [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Tip speed along the line, mm/s [default: 20].
    #[arg(long, value_name = "MM_S")]
    pub speed_mm_s: Option<f64>,
    /// Pen width, mm [default: 1.5].
    #[arg(long, value_name = "MM")]
    pub pen_mm: Option<f64>,
    /// Length of the drawn line, mm [default: 80].
    #[arg(long, value_name = "MM")]
    pub length_mm: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The arm, the clock, the recording, the live views.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Run `arm-cli trace`.
///
/// # Errors
/// Invalid settings (naming the field), a line that cannot be found or reached, a failed
/// run.
pub fn run(args: &TraceArgs) -> Result<()> {
    let mut t: TraceTask = match &args.task {
        Some(p) => load_task(p)?,
        None => TraceTask::default(),
    };
    if let Some(v) = args.seed {
        t.seed = v;
    }
    if let Some(v) = args.speed_mm_s {
        t.speed_mm_s = v;
    }
    if let Some(v) = args.pen_mm {
        t.pen_mm = v;
    }
    if let Some(v) = args.length_mm {
        t.length_mm = v;
    }
    args.session
        .run_and_print(&t, args.model.as_deref(), args.json, print_report)
}
