//! `arm-cli circle`: the assignment's circle, problems 3 to 10.

use anyhow::{Result, bail};
use arm_core::circle::Circle;
use clap::Args;
use nalgebra::Vector3;
use serde::Serialize;

use crate::tasks::circle::{CircleParams, CircleReport, circle_report};

/// Condition number (mm units) above which the report flags a near-singularity.
const SINGULAR_CONDITION: f64 = 1e4;

/// Arguments of `arm-cli circle`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct CircleArgs {
    /// Circle centre x y z, mm.
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], default_values_t = [150.0, 0.0, 120.0])]
    pub centre_mm: Vec<f64>,
    /// Circle radius, mm (the circle lies in the plane x = centre x).
    #[arg(long, default_value_t = 32.0)]
    pub radius_mm: f64,
    /// Number of configurations, the closing one included.
    #[arg(long, default_value_t = 37)]
    pub points: usize,
    /// Stylus pitch, rad (0 = horizontal).
    #[arg(long, default_value_t = 0.0)]
    pub pitch: f64,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm, for the tables, the plan and
    /// the run.
    #[arg(long)]
    pub model: Option<std::path::PathBuf>,
    /// Trajectory and dynamics (problems 6, 7, 8, 10).
    #[command(flatten)]
    pub plan: crate::tasks::plan::PlanArgs,
    /// Running on an arm, recording, plots.
    #[command(flatten)]
    pub run: crate::tasks::run_circle::RunArgs,
}

#[derive(Serialize)]
struct CircleJson<'a> {
    problem3_8_9: &'a CircleReport,
    problems_6_7_8_10: &'a crate::tasks::plan::PlanReport,
    /// What happened on the arm (absent with `--no-run`).
    run: Option<&'a crate::tasks::run_circle::RunSummary>,
}

fn params(args: &CircleArgs) -> Result<CircleParams> {
    if args.centre_mm.len() != 3 {
        bail!("--centre-mm takes three numbers: X Y Z");
    }
    if args.points < 2 || args.points > 100_000 {
        bail!("--points must be between 2 and 100000");
    }
    let c = Vector3::new(args.centre_mm[0], args.centre_mm[1], args.centre_mm[2]) / 1000.0;
    let circle = Circle::in_x_plane(c, args.radius_mm / 1000.0);
    circle.validate()?;
    Ok(CircleParams {
        circle,
        points: args.points,
        pitch: args.pitch,
        ..CircleParams::default()
    })
}

/// Run `arm-cli circle`.
pub fn run(args: &CircleArgs) -> Result<()> {
    let pm = crate::tasks::plan::plan_model(args.model.as_deref(), args.plan.i0)?;
    let model = pm.model;
    let p = params(args)?;
    let report = circle_report(&model, &p)?;
    let dynamics = crate::tasks::plan::plan_report(&pm, &p.circle, p.pitch, &args.plan)?;
    if args.json {
        let run =
            crate::tasks::run_circle::plots_and_run(&model, &p.circle, p.pitch, &args.run, true)?;
        println!(
            "{}",
            serde_json::to_string_pretty(&CircleJson {
                problem3_8_9: &report,
                problems_6_7_8_10: &dynamics,
                run: run.as_ref(),
            })?
        );
        return crate::tasks::run_circle::check_interrupted(run.as_ref());
    }
    print_table(&report);
    crate::tasks::plan::print_plan_report(&dynamics);
    crate::tasks::run_circle::after_plan(&model, &p.circle, p.pitch, &args.run)
}

fn print_table(r: &CircleReport) {
    println!("Problem 3: configurations on the circle (rad), stylus horizontal");
    println!(
        "{:>3} {:>8} {:>9} {:>9} {:>9} {:>9} {:>11} {:>9} {:>26}",
        "j", "phi", "q1", "q2", "q3", "q4", "tip err mm", "cond(mm)", "static tau N mm (1 N)"
    );
    for row in &r.rows {
        println!(
            "{:>3} {:>8.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>11.2e} {:>9.2} {:>6.1} {:>6.1} {:>6.1} {:>6.1}",
            row.j,
            row.phi,
            row.q[0],
            row.q[1],
            row.q[2],
            row.q[3],
            row.tip_error_mm,
            row.condition_mm,
            row.static_torque_nmm[0],
            row.static_torque_nmm[1],
            row.static_torque_nmm[2],
            row.static_torque_nmm[3],
        );
    }
    println!("max tip error: {:.3e} mm", r.max_tip_error_mm);
    let verdict = if r.condition_range_mm[1] < SINGULAR_CONDITION {
        "no singularity on the path"
    } else {
        "NEAR A SINGULARITY"
    };
    println!(
        "Problem 8: condition number along the path (mm units) {:.3} .. {:.3}: {verdict}",
        r.condition_range_mm[0], r.condition_range_mm[1]
    );
    println!(
        "Problem 9: peak |tau| for a 1 N tip weight: {:.1} {:.1} {:.1} {:.1} N mm",
        r.peak_static_torque_nmm[0],
        r.peak_static_torque_nmm[1],
        r.peak_static_torque_nmm[2],
        r.peak_static_torque_nmm[3]
    );
}
