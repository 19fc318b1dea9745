//! `arm-cli probe`: problem 11b, see the red candies and touch each one.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::model_file;
use crate::tasks::probe::{CameraSource, ProbeReport, ProbeTask, probe};

/// Arguments of `arm-cli probe`.
#[derive(Args, Debug)]
pub struct ProbeArgs {
    /// Read the task from a TOML file (seed, candies, red_fraction, table_z, camera_height,
    /// approach, hold, [sector]; SI units); options given here override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// Seed of the random scene [default: 11].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Number of candies in the scene [default: 20].
    #[arg(long)]
    pub candies: Option<usize>,
    /// The candy detector: paper (white paper, the default) or any-surface (any table,
    /// light and camera height).
    #[arg(long, value_name = "METHOD")]
    pub detector: Option<String>,
    /// Write the camera images with detections and a map of the touches here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Take the pictures with a real camera (device index or path, e.g. 0 or /dev/video2)
    /// or from image files (a folder, one image per view) instead of rendering a scene.
    /// There is no ground truth then: errors are from the tip to the located candies.
    #[arg(long, value_name = "SRC")]
    pub camera: Option<String>,
    /// Camera intrinsics file (from arm-vision's calibration) for --camera; the C270
    /// values of spec/ARM.md otherwise.
    #[arg(long, value_name = "FILE")]
    pub intrinsics: Option<PathBuf>,
    /// The arm, the clock, the recording (with the camera images and detections), the
    /// live views.
    #[command(flatten)]
    pub session: SessionArgs,
}

impl ProbeArgs {
    /// The task these arguments describe: the file's (or the default) with the options
    /// applied, checked.
    ///
    /// # Errors
    /// An unreadable or invalid task file or setting (naming the field).
    pub fn task(&self) -> Result<ProbeTask> {
        let mut t = match &self.task {
            Some(p) => {
                let t = ProbeTask::load(p)?;
                crate::tasks::spec::check_file(p, &t, |t| t.validate().map(|_| ()))?;
                t
            }
            None => ProbeTask::default(),
        };
        if let Some(s) = self.seed {
            t.seed = s;
        }
        if let Some(c) = self.candies {
            t.candies = c;
        }
        if let Some(d) = &self.detector {
            t.detector = arm_vision::detect::Method::from_name(d).ok_or_else(|| {
                anyhow::anyhow!(
                    "detector (--detector) {d:?}: use paper (white paper) or any-surface (any table, light and height)"
                )
            })?;
        }
        t.validate()
    }
}

/// Run `arm-cli probe`.
///
/// # Errors
/// Invalid settings, a camera or an arm that cannot be opened, a failed run.
pub fn run(args: &ProbeArgs) -> Result<()> {
    let task = args.task()?;
    let intrinsics = match &args.intrinsics {
        Some(p) => arm_vision::Intrinsics::load(p)
            .with_context(|| format!("cannot read the intrinsics {}", p.display()))?,
        None => arm_vision::Intrinsics::c270(),
    };
    let mut capture = match &args.camera {
        Some(src) => Some(
            arm_vision::capture::Capture::open(
                &arm_vision::capture::Source::parse(src),
                Some((intrinsics.width, intrinsics.height)),
            )
            .with_context(|| format!("cannot open the camera {src}"))?,
        ),
        None => None,
    };
    let model = model_file::load_model(args.model.as_deref())?;
    let out = args.session.outputs(args.plots.clone());
    let camera = capture.as_mut().map(|capture| CameraSource {
        capture,
        intrinsics,
    });
    let report = probe(&model, &task, &args.session.target.spec(), &out, camera)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

/// Print a probe report as text.
pub fn print_report(r: &ProbeReport) {
    if r.ground_truth {
        println!(
            "Problem 11b: {} candies ({} red), seed {}; {} views (unseen share of the area {:.1} %)",
            r.candies,
            r.reds,
            r.seed,
            r.views,
            r.unseen_fraction * 100.0
        );
    } else {
        println!(
            "Problem 11b with a camera: {} views (unseen share of the area {:.1} %)",
            r.views,
            r.unseen_fraction * 100.0
        );
    }
    println!("  detections per view: {:?}", r.detections_per_view);
    println!(
        "{:>3} {:>9} {:>9} {:>9} {:>8} {:>10} {:>9} {:>6}",
        "#", "x mm", "y mm", "pitch", "nearest", "horiz mm", "3D mm", "hit"
    );
    for (i, t) in r.touches.iter().enumerate() {
        if let Some(why) = &t.skipped {
            println!("{:>3} skipped: {why}", i + 1);
            continue;
        }
        let [x, y, pitch, nearest, horizontal, error] = t.cells();
        let hit = match (r.ground_truth, t.hit) {
            (false, _) => "-",
            (true, true) => "yes",
            (true, false) => "NO",
        };
        println!(
            "{:>3} {x:>9} {y:>9} {pitch:>8}° {nearest:>8} {horizontal:>10} {error:>9} {hit:>6}",
            i + 1
        );
    }
    if !r.ground_truth {
        println!(
            "  touched {} located candies (real camera: no ground truth; errors are tip to located candy); {:.1} s of arm time",
            r.touches.iter().filter(|t| t.skipped.is_none()).count(),
            r.run_time_s
        );
        return;
    }
    println!(
        "  touched {} of {} red candies; missed {}, wrong touches {}; touch error max {:.2} mm, mean {:.2} mm; {:.1} s of arm time",
        r.touches.iter().filter(|t| t.hit).count(),
        r.reds,
        r.missed.len(),
        r.wrong,
        r.max_error_mm,
        r.mean_error_mm,
        r.run_time_s
    );
}
