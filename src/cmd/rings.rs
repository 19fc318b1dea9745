//! `arm-cli rings`: find the circles drawn on the table and touch each centre (simulated
//! arm).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::session::load_task;
use crate::tasks::rings::{RingsTask, print_report};

/// Arguments of `arm-cli rings`.
#[derive(Args, Debug)]
pub struct RingsArgs {
    /// Read the task from a TOML file (seed, rings, radius_mm, pen_mm, view_mm,
    /// camera_height_mm, table_z); options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// Seed of the drawn circles [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of circles [default: 3].
    #[arg(long)]
    pub rings: Option<usize>,
    /// Pen width, mm [default: 1.5].
    #[arg(long, value_name = "MM")]
    pub pen_mm: Option<f64>,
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

/// Run `arm-cli rings`.
///
/// # Errors
/// Invalid settings (naming the field), a centre out of reach, a failed run.
pub fn run(args: &RingsArgs) -> Result<()> {
    let mut t: RingsTask = match &args.task {
        Some(p) => load_task(p)?,
        None => RingsTask::default(),
    };
    if let Some(v) = args.seed {
        t.seed = v;
    }
    if let Some(v) = args.rings {
        t.rings = v;
    }
    if let Some(v) = args.pen_mm {
        t.pen_mm = v;
    }
    args.session
        .run_and_print(&t, args.model.as_deref(), args.json, print_report)
}
