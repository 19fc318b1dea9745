//! `arm-cli move X Y Z [--pitch P]` and `arm-cli home`: point-to-point moves.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;

use crate::cmd::args::SessionArgs;
use crate::model_file;
use crate::tasks::motion::{MoveReport, run_move};
use crate::tasks::spec::{MoveGoal, MoveTask};

/// Options shared by the moves.
#[derive(Args, Debug, Clone)]
pub struct MoveCommon {
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The start configuration of the simulated arm, rad (default: where it is, home).
    #[arg(long, num_args = 4, value_names = ["Q1", "Q2", "Q3", "Q4"], allow_negative_numbers = true)]
    pub from: Option<Vec<f64>>,
    /// The move has arrived when every joint is this close to its target, rad; a move that
    /// ends further off fails, naming the joint [default: 0.01].
    #[arg(long, value_name = "RAD")]
    pub tolerance_rad: Option<f64>,
    /// The arm, the clock, the recording, the live views.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Arguments of `arm-cli move`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct MoveArgs {
    /// Tip x, mm (base frame).
    pub x_mm: f64,
    /// Tip y, mm.
    pub y_mm: f64,
    /// Tip z, mm.
    pub z_mm: f64,
    /// Stylus pitch, rad (0 = horizontal, -pi/2 = pointing down).
    #[arg(long, default_value_t = 0.0)]
    pub pitch: f64,
    /// Shared options.
    #[command(flatten)]
    pub common: MoveCommon,
}

/// Arguments of `arm-cli home`.
#[derive(Args, Debug)]
pub struct HomeArgs {
    /// Shared options.
    #[command(flatten)]
    pub common: MoveCommon,
}

impl MoveCommon {
    fn task(&self, goal: MoveGoal) -> Result<MoveTask> {
        let mut t = MoveTask {
            goal,
            ..MoveTask::default()
        };
        if let Some(v) = &self.from {
            let [a, b, c, d] = v[..] else {
                bail!("--from takes four finite angles in rad");
            };
            t.from = Some([a, b, c, d]);
        }
        if let Some(tol) = self.tolerance_rad {
            t.tolerance_rad = tol;
        }
        t.validate()
    }

    fn run(&self, goal: MoveGoal) -> Result<()> {
        let task = self.task(goal)?;
        let model = model_file::load_model(self.model.as_deref())?;
        let out = self.session.outputs(None);
        let r = run_move(&model, &task, &self.session.target.spec(), &out)?;
        print_move(&r);
        Ok(())
    }
}

fn print_move(r: &MoveReport) {
    println!(
        "moved on the {} arm in {:.2} s: q = ({:.4}, {:.4}, {:.4}, {:.4}) rad, tip = ({:.1}, {:.1}, {:.1}) mm",
        r.target,
        r.duration_s,
        r.q[0],
        r.q[1],
        r.q[2],
        r.q[3],
        r.tip_mm[0],
        r.tip_mm[1],
        r.tip_mm[2]
    );
}

/// Run `arm-cli move`.
///
/// # Errors
/// As [`run_move`].
pub fn run_move_cmd(args: &MoveArgs) -> Result<()> {
    args.common.run(MoveGoal::Tip {
        xyz_mm: [args.x_mm, args.y_mm, args.z_mm],
        pitch_rad: args.pitch,
    })
}

/// Run `arm-cli home`.
///
/// # Errors
/// As [`run_move`].
pub fn run_home(args: &HomeArgs) -> Result<()> {
    args.common.run(MoveGoal::Home)
}
