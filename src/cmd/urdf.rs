//! `arm-cli urdf`: write the arm model as URDF.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::{model_file, urdf};

/// Arguments of `arm-cli urdf`.
#[derive(Args, Debug)]
pub struct UrdfArgs {
    /// Write the URDF here instead of standard output.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// The robot's name in the URDF.
    #[arg(long, default_value = "dtu_arm")]
    pub name: String,
}

/// Run `arm-cli urdf`.
pub fn run(args: &UrdfArgs) -> Result<()> {
    let model = model_file::load_model(args.model.as_deref())?;
    let text = urdf::urdf_string(&model, &args.name).context("cannot write the URDF")?;
    match &args.out {
        Some(path) => std::fs::write(path, text)
            .with_context(|| format!("cannot write {}; check the folder exists", path.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}
