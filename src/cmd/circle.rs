//! `arm-cli circle`: the assignment's circle, problems 3 to 10.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use serde::Serialize;

use crate::cmd::args::SessionArgs;
use crate::tasks::circle::{CircleReport, circle_report};
use crate::tasks::plan::{PlanReport, plan_circle, plan_model, print_plan_report};
use crate::tasks::run_circle::{RunSummary, check_interrupted, plots_and_run, print_summary};
use crate::tasks::spec::{AlarmAction, CircleTask, Interpolant, Outputs};

/// The interpolants, as the command line names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InterpolantArg {
    /// Quintic joint segments, zero joint accelerations at the knots (problem 6).
    Quintic,
    /// C2 cubic spline of the joint angles through the knots.
    JointSpline,
    /// C2 cubic spline of the tip position through the knots, IK per sample.
    TaskSpline,
    /// The exact circle, IK per sample.
    ExactCircle,
}

impl From<InterpolantArg> for Interpolant {
    fn from(a: InterpolantArg) -> Self {
        match a {
            InterpolantArg::Quintic => Interpolant::Quintic,
            InterpolantArg::JointSpline => Interpolant::JointSpline,
            InterpolantArg::TaskSpline => Interpolant::TaskSpline,
            InterpolantArg::ExactCircle => Interpolant::ExactCircle,
        }
    }
}

/// What to do with a servo that raises an alarm, as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AlarmArg {
    /// Turn that servo's torque off; the other joints hold.
    ServoOff,
    /// Every joint holds, torque on.
    Hold,
}

/// The circle and its configurations (problem 3). Unset options take the task file's
/// value, or the assignment's.
#[derive(Args, Debug, Clone, Default)]
#[command(allow_negative_numbers = true)]
pub struct GeometryArgs {
    /// Circle centre x y z, mm [default: 150 0 120].
    #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"])]
    pub centre_mm: Option<Vec<f64>>,
    /// Circle radius, mm; the circle lies in the plane x = centre x [default: 32].
    #[arg(long)]
    pub radius_mm: Option<f64>,
    /// Number of configurations, the closing one included [default: 37].
    #[arg(long)]
    pub points: Option<usize>,
    /// Stylus pitch, rad; 0 = horizontal [default: 0].
    #[arg(long)]
    pub pitch: Option<f64>,
}

/// The trajectory and the dynamics (problems 6, 7, 8, 10).
#[derive(Args, Debug, Clone, Default)]
pub struct PlanArgs {
    /// Knots evenly spaced on the circle, both ends included; 5 is problem 6's j = 0, 9,
    /// 18, 27, 36 [default: 5].
    #[arg(long)]
    pub knots: Option<usize>,
    /// Time per segment, s [default: 8 s / (knots - 1), i.e. 2 s for 5 knots].
    #[arg(long)]
    pub segment_time: Option<f64>,
    /// How the trajectory passes between the knots [default: quintic].
    #[arg(long, value_enum)]
    pub interpolant: Option<InterpolantArg>,
    /// Samples over the whole trajectory, both ends included: problem 7's table and the
    /// figures [default: 100].
    #[arg(long)]
    pub samples: Option<usize>,
    /// Tip speed at the inner knots, mm/s; problem 6: 27 [default: 27].
    #[arg(long)]
    pub knot_speed_mm_s: Option<f64>,
    /// Weight at the tip, N: the static torques, and the torques commanded in the run;
    /// problem 9: 1 N [default: 1].
    #[arg(long)]
    pub payload: Option<f64>,
    /// The inertia scale I0 of the built-in arm's links, kg m^2 [default: 6.515e-5]. A model
    /// file (`--model`) gives its own inertias.
    #[arg(long)]
    pub i0: Option<f64>,
}

/// How the goals sent make up for the servos' lag and sag, and what an alarm does.
#[derive(Args, Debug, Clone, Default)]
pub struct TrackingArgs {
    /// Lead of the goals over the plan, ms: the velocity times this is added (the simulated
    /// AX-12A lags about 25 ms); 0 turns it off [default: 25].
    #[arg(long)]
    pub lead_ms: Option<f64>,
    /// Gain of the tracking correction, 1/s: the goals carry the integral of this times
    /// (planned - measured), which takes out the servos' sag; 0 turns it off [default: 5].
    #[arg(long)]
    pub tracking_gain: Option<f64>,
    /// After a servo's overload or overheating alarm: turn that servo off (the others
    /// hold) or hold every joint [default: servo-off].
    #[arg(long, value_enum)]
    pub on_alarm: Option<AlarmArg>,
}

/// Running on an arm, recording, plots.
#[derive(Args, Debug, Clone, Default)]
pub struct RunArgs {
    /// Plan and print only; do not run the trajectory on an arm.
    #[arg(long)]
    pub no_run: bool,
    /// Write the figures of problems 6-10 (PNG and SVG) into this folder.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// The arm, the clock, the recording, the live views.
    #[command(flatten)]
    pub session: SessionArgs,
}

/// Arguments of `arm-cli circle`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct CircleArgs {
    /// Read the task from a TOML file (the fields of the recording's `settings_toml`:
    /// centre_mm, radius_mm, points, pitch_rad, knots, interpolant, samples, payload_n,
    /// [timing], [tracking]); options given on the command line override it.
    #[arg(long, value_name = "FILE.toml")]
    pub task: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Arm model file (TOML) instead of the built-in DTU arm, for the tables, the plan and
    /// the run.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The circle (problem 3).
    #[command(flatten)]
    pub geometry: GeometryArgs,
    /// Trajectory and dynamics (problems 6, 7, 8, 10).
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Lead, sag correction, alarms.
    #[command(flatten)]
    pub tracking: TrackingArgs,
    /// Running on an arm, recording, plots.
    #[command(flatten)]
    pub run: RunArgs,
}

impl CircleArgs {
    /// The task these arguments describe: the file's (or the default) with every given
    /// option applied.
    ///
    /// # Errors
    /// An unreadable or invalid task file; `--centre-mm` without three numbers.
    pub fn task(&self) -> Result<CircleTask> {
        let mut t = match &self.task {
            Some(p) => {
                let t = CircleTask::load(p)?;
                crate::tasks::spec::check_file(p, &t, |t| t.clone().validate().map(|_| ()))?;
                t
            }
            None => CircleTask::default(),
        };
        let g = &self.geometry;
        if let Some(c) = &g.centre_mm {
            let [x, y, z] = c[..] else {
                bail!("--centre-mm takes three numbers: X Y Z");
            };
            t.centre_mm = [x, y, z];
        }
        set(&mut t.radius_mm, g.radius_mm);
        set(&mut t.points, g.points);
        set(&mut t.pitch_rad, g.pitch);
        let p = &self.plan;
        set(&mut t.knots, p.knots);
        if p.segment_time.is_some() {
            t.timing.segment_time_s = p.segment_time;
        }
        set(&mut t.interpolant, p.interpolant.map(Into::into));
        set(&mut t.samples, p.samples);
        set(&mut t.timing.knot_speed_mm_s, p.knot_speed_mm_s);
        set(&mut t.payload_n, p.payload);
        let k = &self.tracking;
        set(&mut t.tracking.lead_ms, k.lead_ms);
        set(&mut t.tracking.gain_per_s, k.tracking_gain);
        set(
            &mut t.tracking.on_alarm,
            k.on_alarm.map(|a| match a {
                AlarmArg::ServoOff => AlarmAction::ServoOff,
                AlarmArg::Hold => AlarmAction::Hold,
            }),
        );
        Ok(t)
    }

    fn outputs(&self) -> Outputs {
        self.run.session.outputs(self.run.plots.clone())
    }
}

fn set<T>(slot: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *slot = v;
    }
}

#[derive(Serialize)]
struct CircleJson<'a> {
    /// The task as run (every setting).
    task: &'a CircleTask,
    problem3_8_9: &'a CircleReport,
    problems_6_7_8_10: &'a PlanReport,
    /// What happened on the arm (absent with `--no-run`).
    run: Option<&'a RunSummary>,
}

/// Run `arm-cli circle`.
///
/// # Errors
/// Invalid settings (naming the field), a plan or run that fails.
pub fn run(args: &CircleArgs) -> Result<()> {
    let task = args.task()?.validate()?;
    let pm = plan_model(args.model.as_deref(), args.plan.i0)?;
    let model = pm.model;
    let report = circle_report(&model, &*plan_circle(&model, task.plan())?);
    let dynamics = crate::tasks::plan::plan_report(&pm, &task)?;
    let spec = args.run.session.target.spec();
    let out = args.outputs();
    let run = !args.run.no_run;
    if run {
        // The arm's port and calibration before 87 lines of plan.
        crate::tasks::target::preflight(&spec)?;
    }
    if args.json {
        let summary = plots_and_run(&model, &task, &spec, &out, run, true)?;
        println!(
            "{}",
            serde_json::to_string_pretty(&CircleJson {
                task: task.task(),
                problem3_8_9: &report,
                problems_6_7_8_10: &dynamics,
                run: summary.as_ref(),
            })?
        );
        return check_interrupted(summary.as_ref());
    }
    print_table(&report);
    print_plan_report(&dynamics);
    let summary = plots_and_run(&model, &task, &spec, &out, run, false)?;
    if let Some(s) = &summary {
        print_summary(s);
    }
    check_interrupted(summary.as_ref())
}

fn print_table(r: &CircleReport) {
    println!(
        "Problem 3: configurations on the circle (rad), stylus pitch {} rad",
        r.pitch_rad
    );
    println!(
        "{:>3} {:>8} {:>9} {:>9} {:>9} {:>9} {:>11} {:>9} {:>26}",
        "j",
        "phi",
        "q1",
        "q2",
        "q3",
        "q4",
        "tip err mm",
        "cond(mm)",
        format!("static tau N mm ({} N)", r.payload_n)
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
    let verdict = if r.singular {
        "NEAR A SINGULARITY"
    } else {
        "no singularity on the path"
    };
    println!(
        "Problem 8: condition number along the path (mm units) {:.3} .. {:.3} (threshold {}): {verdict}",
        r.condition_range_mm[0], r.condition_range_mm[1], r.singular_threshold
    );
    println!(
        "Problem 9: peak |tau| for a {} N tip weight: {:.1} {:.1} {:.1} {:.1} N mm",
        r.payload_n,
        r.peak_static_torque_nmm[0],
        r.peak_static_torque_nmm[1],
        r.peak_static_torque_nmm[2],
        r.peak_static_torque_nmm[3]
    );
}
