//! `arm-cli follow`: leader and follower (one arm moved by hand, the other follows).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::session::load_task;
use crate::tasks::follow::{FollowTask, print_report};

/// Arguments of `arm-cli follow`.
#[derive(Args, Debug)]
pub struct FollowArgs {
    /// Read the task from a TOML file (leader_port, leader_calibration, leader_protocol,
    /// seconds, rate_hz, task_text); options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// The leader arm, moved by hand with its torque off: `sim` (a simulated arm moved by
    /// a scripted hand) or its serial port [default: sim].
    #[arg(long, value_name = "sim|PORT")]
    pub leader: Option<String>,
    /// The leader's calibration file (TOML) [default: the course arm's].
    #[arg(long, value_name = "FILE")]
    pub leader_calibration: Option<PathBuf>,
    /// The follower arm: `sim` or its serial port (the same as --port; its calibration is
    /// --calibration) [default: sim].
    #[arg(long, value_name = "sim|PORT")]
    pub follower: Option<String>,
    /// How long to follow, s [default: 10].
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
    /// Control rate: the leader read and the follower's goal written this often, Hz
    /// [default: 100].
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// What the recorded episode shows (its task text) [default: "follow the leader arm"].
    #[arg(long, value_name = "TEXT")]
    pub task_text: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The follower, the clock, the recording, the live views.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// `None` for `sim`, the port otherwise.
fn port(v: &str) -> Option<String> {
    (v != "sim").then(|| v.to_owned())
}

/// Run `arm-cli follow`.
///
/// # Errors
/// Invalid settings (naming the field), an arm that cannot be opened or read, a follower
/// that falls behind, Ctrl-C.
pub fn run(args: &FollowArgs) -> Result<()> {
    let mut t: FollowTask = match &args.task {
        Some(p) => load_task(p)?,
        None => FollowTask::default(),
    };
    if let Some(v) = &args.leader {
        t.leader_port = port(v);
    }
    if let Some(v) = &args.leader_calibration {
        t.leader_calibration = Some(v.clone());
    }
    // A simulated leader speaks the follower's protocol (--protocol, 1 unless given) unless
    // the task file says otherwise.
    if args.task.is_none() || args.session.target.protocol != 1 {
        t.leader_protocol = args.session.target.protocol;
    }
    if let Some(v) = args.seconds {
        t.seconds = v;
    }
    if let Some(v) = args.rate {
        t.rate_hz = v;
    }
    if let Some(v) = &args.task_text {
        t.task_text.clone_from(v);
    }
    let mut session = args.session.clone();
    if let Some(f) = &args.follower {
        if session.target.port.is_some() || (session.target.sim && f != "sim") {
            bail!("--follower: give the follower once (--follower, or --port / --sim)");
        }
        session.target.port = port(f);
    }
    if t.leader_port.is_some() && t.leader_port == session.target.port {
        bail!("--leader and --follower name the same port; they are two arms");
    }
    session.run_and_print(&t, args.model.as_deref(), args.json, print_report)
}
