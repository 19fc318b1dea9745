//! `arm-cli-vision`: the OpenCV half of `arm-cli` (`probe`, `report`, `detect`). `arm-cli`
//! hands these subcommands over to it; run `arm-cli`, not this binary.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The commands of arm-cli that use the camera pipeline.
#[derive(Parser, Debug)]
#[command(name = "arm-cli", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Problem 11b: find the red candies with the camera and touch each (simulated arm).
    Probe(arm::cmd::probe::ProbeArgs),
    /// Write the assignment's answers (problems 1-10, 11b) as Markdown with figures.
    Report(arm::cmd::report::ReportArgs),
    /// Detect red candies in an image file.
    Detect(arm::cmd::detect::DetectArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Probe(a) => arm::cmd::probe::run(&a),
        Command::Report(a) => arm::cmd::report::run(&a),
        Command::Detect(a) => arm::cmd::detect::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("arm-cli: {}", arm::cmd::error_line(&e));
            ExitCode::FAILURE
        }
    }
}
