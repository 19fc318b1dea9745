//! `arm-cli report --out DIR`: the assignment's answers as a Markdown report with figures.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::model_file;
use crate::report::{ReportInputs, write_report};
use crate::tasks::probe::{ProbeTask, probe};
use crate::tasks::spec::{CircleTask, Outputs, TargetSpec};

/// Arguments of `arm-cli report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Folder for `report.md` and its `figures/`.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Arm model file (TOML) instead of the built-in DTU arm.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Skip the simulated probe run of problem 11b.
    #[arg(long)]
    pub no_probe: bool,
    /// Skip running the circle on the simulated arm.
    #[arg(long)]
    pub no_run: bool,
    /// Seed of the probe scene.
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
}

/// Run `arm-cli report`.
pub fn run(args: &ReportArgs) -> Result<()> {
    let model = model_file::load_model(args.model.as_deref())?;
    let probe_config = ProbeTask {
        seed: args.seed,
        ..ProbeTask::default()
    };
    let out = Outputs {
        fast: true,
        record: None,
        force: false,
        plots: Some(args.out.join("figures")),
        command_line: "arm-cli report".to_owned(),
        live: None,
    };
    let probe = if args.no_probe {
        None
    } else {
        Some(probe(
            &model,
            &probe_config,
            &TargetSpec::default(),
            &out,
            None,
        )?)
    };
    let circle_run = if args.no_run {
        None
    } else {
        let task = CircleTask::default().validate()?;
        Some(crate::tasks::run_circle::execute(
            &model,
            &task,
            &TargetSpec::default(),
            &Outputs { plots: None, ..out },
        )?)
    };
    let path = write_report(
        &ReportInputs {
            model,
            model_source: args.model.as_ref().map_or_else(
                || "the built-in DTU arm, models/dtu.toml".to_owned(),
                |p| p.display().to_string(),
            ),
            probe,
            probe_config,
            circle_run,
        },
        &args.out,
    )?;
    println!("wrote {}", path.display());
    Ok(())
}
