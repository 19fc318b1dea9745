//! `arm-cli model show|check`: print the effective arm model, validate a model file.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use serde_json::{Value, json};

use crate::model_file;

/// Arguments of `arm-cli model`.
#[derive(Args, Debug)]
pub struct ModelArgs {
    /// What to do with the model.
    #[command(subcommand)]
    pub command: ModelCommand,
}

/// The `model` subcommands.
#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// Print the effective model as TOML (the built-in DTU arm unless --file is given).
    Show {
        /// Model file to read instead of the built-in DTU arm.
        #[arg(long, value_name = "FILE")]
        file: Option<PathBuf>,
    },
    /// Validate a model file; errors name the field and the reason.
    Check {
        /// The model file (TOML).
        file: PathBuf,
    },
    /// Evaluate the model at configurations read from standard input as a JSON list of
    /// `[q1, q2, q3, q4]` (rad); prints JSON: every DH frame, stylus and camera poses
    /// (4x4, m), mass matrix D (kg m^2) and gravity torques g (N m). For tests and tools.
    #[command(hide = true)]
    Eval {
        /// Model file to read instead of the built-in DTU arm.
        #[arg(long, value_name = "FILE")]
        file: Option<PathBuf>,
    },
}

/// Run `arm-cli model ...`.
pub fn run(args: &ModelArgs) -> Result<()> {
    match &args.command {
        ModelCommand::Show { file } => {
            let model = model_file::load_model(file.as_deref())?;
            let name = match file {
                Some(p) => format!("from {}", p.display()),
                None => "built-in DTU 34753 arm".to_owned(),
            };
            print!("{}", model_file::write_model(&model, Some(&name)));
            Ok(())
        }
        ModelCommand::Check { file } => {
            model_file::read_model(file)?;
            println!("{}: ok", file.display());
            Ok(())
        }
        ModelCommand::Eval { file } => {
            let model = model_file::load_model(file.as_deref())?;
            let input = crate::files::read_stdin(crate::files::MAX_STDIN_BYTES)
                .context("cannot read standard input")?;
            let qs: Vec<[f64; 4]> = serde_json::from_str(&input)
                .context("standard input must be a JSON list of [q1, q2, q3, q4] in rad")?;
            let out: Vec<Value> = qs
                .iter()
                .map(|q| eval_one(&model, q))
                .collect::<Result<_>>()?;
            println!("{}", Value::Array(out));
            Ok(())
        }
    }
}

fn matrix_rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

fn eval_one(model: &arm_core::ArmModel, q: &[f64; 4]) -> Result<Value> {
    if q.iter().any(|x| !x.is_finite()) {
        anyhow::bail!("configuration {q:?} has a non-finite angle; give numbers in rad");
    }
    let q = arm_core::Joints::from(*q);
    let kin = arm_core::forward(model, &q);
    let frames: Vec<_> = kin
        .frames
        .iter()
        .map(|f| matrix_rows(&f.to_homogeneous()))
        .collect();
    let d = arm_core::dynamics::mass_matrix(model, &q);
    let g = arm_core::dynamics::gravity(model, &q);
    Ok(json!({
        "q": q.as_slice(),
        "frames": frames,
        "stylus": matrix_rows(&kin.stylus(model).to_homogeneous()),
        "camera": matrix_rows(&kin.camera(model).to_homogeneous()),
        "camera_optical": matrix_rows(&kin.camera_optical(model).to_homogeneous()),
        "mass_matrix": matrix_rows(&d),
        "gravity": g.as_slice(),
    }))
}
