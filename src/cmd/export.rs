//! `arm-cli export lerobot`: recordings as a LeRobotDataset v3.0 ([`crate::lerobot`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};

use crate::lerobot::{ExportOptions, ExportSummary, export};

/// Arguments of `arm-cli export`.
#[derive(Args, Debug)]
pub struct ExportArgs {
    /// The format to export to.
    #[command(subcommand)]
    pub command: ExportCommand,
}

/// The `export` formats.
#[derive(Subcommand, Debug)]
pub enum ExportCommand {
    /// A LeRobotDataset v3.0 (Parquet, JSON and MP4) from one or more MCAP recordings.
    ///
    /// Each recording's episodes (its `/episode` marks, or the whole file as one) become
    /// the dataset's episodes, resampled at one frame rate: observation.state is the
    /// measured joint angles linearly interpolated at each frame's time, action the
    /// commanded angles (/joint_commands) interpolated the same way, or the measured state
    /// when the recording has no commands (a taught demonstration: where the hand put the
    /// arm). Camera images become observation.images.wrist (MP4) when ffmpeg is on PATH, image frames in the data file otherwise.
    Lerobot(LerobotArgs),
}

/// Arguments of `arm-cli export lerobot`.
#[derive(Args, Debug)]
pub struct LerobotArgs {
    /// The dataset's folder (written as OUT_DIR.partial, renamed when complete).
    #[arg(value_name = "OUT_DIR")]
    pub out: PathBuf,
    /// The recordings (MCAP), in episode order.
    #[arg(value_name = "RECORDING.mcap", required = true)]
    pub recordings: Vec<PathBuf>,
    /// Frames per second [default: the recordings' own rate of /joint_states, 50 when it
    /// cannot be told].
    #[arg(long)]
    pub fps: Option<u32>,
    /// Replace OUT_DIR when it exists and is not empty.
    #[arg(long)]
    pub force: bool,
    /// Leave the camera out even when the recordings have images.
    #[arg(long)]
    pub no_video: bool,
    /// info.json's robot_type.
    #[arg(long, default_value = "dtu_arm_ax12")]
    pub robot_type: String,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The summary as text.
#[must_use]
pub fn summary_text(s: &ExportSummary) -> String {
    let commanded = s.action_source.iter().filter(|a| *a == "commands").count();
    let mut t = format!(
        "{}: LeRobotDataset v3.0, {} episode(s), {} frames at {} fps, {} task(s), {} bytes\n  action: /joint_commands in {commanded} episode(s), the measured state in {}\n",
        s.out_dir.display(),
        s.episodes,
        s.frames,
        s.fps,
        s.tasks,
        s.bytes,
        s.episodes - commanded,
    );
    if let Some(v) = &s.video {
        t.push_str(&format!("  video: {v} (MP4, H.264)\n"));
    }
    for n in &s.notes {
        t.push_str(&format!("  {n}\n"));
    }
    t
}

/// Run `arm-cli export`.
///
/// # Errors
/// See [`export`].
pub fn run(args: &ExportArgs) -> Result<()> {
    match &args.command {
        ExportCommand::Lerobot(a) => {
            let opts = ExportOptions {
                fps: a.fps,
                force: a.force,
                video: !a.no_video,
                robot_type: a.robot_type.clone(),
            };
            let s = export(&a.out, &a.recordings, &opts)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                print!("{}", summary_text(&s));
            }
            for n in &s.notes {
                eprintln!("arm-cli: {n}");
            }
            Ok(())
        }
    }
}
