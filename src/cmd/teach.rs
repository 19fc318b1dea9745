//! `arm-cli teach` and `arm-cli replay`: show the arm a path by hand, and run it again.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::session::load_task;
use crate::tasks::replay::{self, ReplayTask};
use crate::tasks::teach::{self, Hand, TeachTask};

/// Arguments of `arm-cli teach`.
#[derive(Args, Debug)]
pub struct TeachArgs {
    /// The recording to write (MCAP; replay it with `arm-cli replay`, export it with
    /// `arm-cli export lerobot`).
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,
    /// Read the task from a TOML file (rate_hz, seconds, episodes, task_text, hand,
    /// camera_hz); options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// How often the joints are read, Hz [default: 50].
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Length of each episode, s; 0 ends each with Enter [default: 10].
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
    /// How many episodes; 0 until q + Enter or Ctrl-C [default: 1].
    #[arg(long, value_name = "N")]
    pub episodes: Option<usize>,
    /// What the demonstration shows (each episode's task text).
    #[arg(long, value_name = "TEXT")]
    pub task_text: Option<String>,
    /// Who moves the arm: the scripted hand on the simulator, a person on a real arm
    /// [default: auto].
    #[arg(long, value_enum)]
    pub hand: Option<HandArg>,
    /// Record the camera image this often, Hz (simulated arm: rendered) [default: 0].
    #[arg(long, value_name = "HZ")]
    pub camera_hz: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The arm, the clock, the live views (the recording is --out).
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Who moves the arm (`--hand`).
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum HandArg {
    /// Scripted on the simulator, a person on a real arm.
    Auto,
    /// The scripted hand (simulator only).
    Scripted,
    /// A person.
    Person,
    /// Drag the simulated arm's tip in the live page's 3-D view (needs --live).
    Page,
}

/// Run `arm-cli teach`.
///
/// # Errors
/// Invalid settings (naming the field), a recording that exists (without --force), a
/// failed run.
pub fn run_teach(args: &TeachArgs) -> Result<()> {
    let mut t: TeachTask = match &args.task {
        Some(p) => load_task(p)?,
        None => TeachTask::default(),
    };
    if let Some(v) = args.rate {
        t.rate_hz = v;
    }
    if let Some(v) = args.seconds {
        t.seconds = v;
    }
    if let Some(v) = args.episodes {
        t.episodes = v;
    }
    if let Some(v) = &args.task_text {
        t.task_text.clone_from(v);
    }
    if let Some(v) = args.hand {
        t.hand = match v {
            HandArg::Auto => Hand::Auto,
            HandArg::Scripted => Hand::Scripted,
            HandArg::Person => Hand::Person,
            HandArg::Page => Hand::Page,
        };
    }
    if let Some(v) = args.camera_hz {
        t.camera_hz = v;
    }
    if args.session.record.is_some() {
        bail!("teach records into --out; leave --record out");
    }
    let mut session = args.session.clone();
    session.record = Some(args.out.clone());
    session.run_and_print(&t, args.model.as_deref(), args.json, teach::print_report)
}

/// Arguments of `arm-cli replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The recording to replay (`teach --out`, or any `--record` file).
    pub recording: Option<PathBuf>,
    /// Read the task from a TOML file (recording, episode, speed, knot_s, [tracking]);
    /// options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// Which episode, from 0 [default: 0].
    #[arg(long, value_name = "N")]
    pub episode: Option<usize>,
    /// Replay speed: 1 as taught, 0.5 half as fast [default: 1].
    #[arg(long)]
    pub speed: Option<f64>,
    /// Smoothing window and knot spacing, s of taught time [default: 0.1].
    #[arg(long, value_name = "S")]
    pub knot_s: Option<f64>,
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

/// Run `arm-cli replay`.
///
/// # Errors
/// Invalid settings (naming the field), a recording that cannot be read or replayed
/// within the limits, a failed run.
pub fn run_replay(args: &ReplayArgs) -> Result<()> {
    let mut t: ReplayTask = match &args.task {
        Some(p) => load_task(p)?,
        None => ReplayTask::default(),
    };
    if let Some(v) = &args.recording {
        t.recording.clone_from(v);
    }
    if let Some(v) = args.episode {
        t.episode = v;
    }
    if let Some(v) = args.speed {
        t.speed = v;
    }
    if let Some(v) = args.knot_s {
        t.knot_s = v;
    }
    args.session
        .run_and_print(&t, args.model.as_deref(), args.json, replay::print_report)
}
