//! Running the circle (problems 6-10 on an arm): the planned trajectory sampled at the
//! control rate, sent to the simulated arm (default) or a real one, measured back,
//! recorded and summarised: commanded vs measured joint angles, tip tracking error, loop
//! rate. Ctrl-C stops the arm safely and still closes the recording.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::plan::circle_distance;
use anyhow::{Context, Result, bail};
use arm_core::{ArmModel, forward};
use serde::Serialize;

use crate::record::JointSample;
use crate::session::{Session, Task, run_task};
use crate::tasks::drive::Followed;
use crate::tasks::plan::{ReportPlan, plan_circle};
use crate::tasks::spec::{CircleTask, Outputs, TargetSpec, ValidCircle};

/// Largest tracking correction of a joint, rad.
pub(crate) const MAX_CORRECTION_RAD: f64 = 0.2;
/// Time each settling goal on the first point is held, s.
const SETTLE_S: f64 = 0.3;

/// What happened on the arm.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// `simulated` or the port.
    pub target: String,
    /// Control cycles completed.
    pub cycles: usize,
    /// Cycles planned.
    pub planned_cycles: usize,
    /// `true` when Ctrl-C stopped the run.
    pub interrupted: bool,
    /// Trajectory time covered, s.
    pub trajectory_time_s: f64,
    /// Wall-clock time of the loop, s.
    pub wall_time_s: f64,
    /// Control cycles per second of trajectory time (the commanded rate), Hz.
    pub loop_rate_hz: f64,
    /// Bus cycles per wall-clock second (in `--fast`, how fast the simulation ran), Hz.
    pub wall_rate_hz: f64,
    /// Largest |planned - measured| per joint, rad.
    pub max_joint_error_rad: [f64; 4],
    /// RMS of |planned - measured| per joint, rad.
    pub rms_joint_error_rad: [f64; 4],
    /// Lead of the goals over the plan, ms.
    pub lead_ms: f64,
    /// Gain of the tracking correction, 1/s.
    pub tracking_gain: f64,
    /// Largest tracking correction at the end of the run, rad.
    pub final_correction_rad: f64,
    /// Largest distance between the commanded and the measured tip, mm.
    pub max_tip_error_mm: f64,
    /// RMS distance between the commanded and the measured tip, mm.
    pub rms_tip_error_mm: f64,
    /// Largest distance of the measured tip from the exact circle, mm.
    pub max_circle_error_mm: f64,
    /// The recording, when one was written.
    pub recording: Option<String>,
    /// Set when the cycles ran below the control rate: by how much and why.
    pub rate_warning: Option<String>,
}

/// Set by Ctrl-C; the running loop polls it. The handler is installed once per process.
#[must_use]
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = Arc::clone(&flag);
        // Without a handler (e.g. another one is installed) Ctrl-C ends the process as usual.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    })
    .clone()
}

/// Plan the task's circle at the control rate, every sample checked against the model's
/// joint limits before anything moves.
///
/// # Errors
/// A plan that cannot be made, or a sample outside the limits.
pub fn run_plan(model: &ArmModel, task: &ValidCircle) -> Result<Box<ReportPlan>> {
    let plan = plan_circle(model, &task.run_plan())?;
    for (k, s) in plan.samples().iter().enumerate() {
        model.check_limits(&s.state.q).with_context(|| {
            format!(
                "sample {k} at t = {:.2} s leaves the joint limits; nothing moved",
                s.t
            )
        })?;
    }
    Ok(plan)
}

/// Run the task's circle on the arm `spec` names; record when `out` says.
///
/// # Errors
/// A plan outside the limits or through the table, an arm that cannot be opened, a failed
/// cycle (the message says what the arm was left in), a recording that cannot be written.
pub fn execute(
    model: &ArmModel,
    task: &ValidCircle,
    spec: &TargetSpec,
    out: &Outputs,
) -> Result<RunSummary> {
    run_task(model, task.task(), spec, out)
}

impl Task for CircleTask {
    const NAME: &'static str = "circle";
    type Plan = (ValidCircle, Box<ReportPlan>);
    type Output = RunSummary;

    fn validate(&self, model: &ArmModel) -> Result<Self::Plan> {
        let task = self.clone().validate()?;
        let plan = run_plan(model, &task)?;
        Ok((task, plan))
    }

    fn run(&self, (task, plan): Self::Plan, s: &mut Session) -> Result<RunSummary> {
        s.check_table(
            plan.samples().iter().map(|x| (x.t, x.state.q)),
            "the circle",
        )?;
        s.on_alarm = task.task().tracking.on_alarm;
        let wall0 = Instant::now();
        let followed = follow_circle(s, &task, &plan)?;
        let wall = wall0.elapsed().as_secs_f64();
        let mut summary = summarise(s.model(), &plan, &followed, &task, wall);
        summary.target = s.target_name();
        summary.interrupted = followed.interrupted();
        summary.recording = s.recording_path();
        Ok(summary)
    }
}

/// Bring the arm to the first point, settle it there (sag taken out), then follow the
/// plan with the task's lead and correction, recorded from the circle's first cycle.
fn follow_circle(s: &mut Session, task: &ValidCircle, plan: &ReportPlan) -> Result<Followed> {
    let samples = plan.samples();
    let first = samples
        .first()
        .context("the plan has no samples; check the knots and the circle")?
        .state
        .q;
    s.go_to(&first, 2.0)
        .context("cannot bring the arm to the circle's first point")?;
    let tracking = task.task().tracking;
    let model = *s.model();
    // Start from rest on the first point with its sag taken out (the goal corrected by what
    // the encoders show, twice), and carry that correction into the run.
    let correction = if tracking.gain_per_s > 0.0 {
        let (goal, _) = s
            .drive(false, |d| d.settle(&model, &first, 2, SETTLE_S))
            .context("cannot settle the arm on the circle's first point")?;
        goal - first
    } else {
        arm_core::Joints::zeros()
    };
    // The recording starts with the circle.
    s.restart_clock();
    let commands: Vec<JointSample> = samples
        .iter()
        .map(|s| JointSample {
            position: s.state.q,
            velocity: s.state.qd,
            effort: s.tau_total(),
        })
        .collect();
    s.drive(true, |driver| {
        let mut opts = driver.options(commands.len());
        opts.lead_s = tracking.lead_ms / 1000.0;
        opts.tracking_gain = tracking.gain_per_s;
        opts.max_correction = MAX_CORRECTION_RAD;
        opts.initial_correction = correction;
        opts.max_start_distance = MAX_CORRECTION_RAD + 0.1;
        driver.follow(&commands, &opts)
    })
}

/// The run's figures from what the follower measured.
fn summarise(
    model: &ArmModel,
    plan: &ReportPlan,
    f: &Followed,
    task: &ValidCircle,
    wall: f64,
) -> RunSummary {
    let samples = plan.samples();
    let (mut sq_tip, mut max_tip, mut max_circle) = (0.0f64, 0.0f64, 0.0f64);
    let mut n = 0usize;
    for (s, m) in samples.iter().zip(&f.measured) {
        let Some(m) = m else { continue };
        n += 1;
        let tip = forward(model, &m.position).stylus(model).translation.vector;
        let d_tip = (tip - s.tip).norm() * 1000.0;
        sq_tip += d_tip * d_tip;
        max_tip = max_tip.max(d_tip);
        max_circle = max_circle.max(circle_distance(&plan.config.circle, &tip) * 1000.0);
    }
    let r = &f.report;
    let cycles = r.cycles;
    let traj_time = samples.get(cycles.saturating_sub(1)).map_or(0.0, |s| s.t);
    let tracking = task.task().tracking;
    RunSummary {
        target: String::new(),
        cycles,
        planned_cycles: samples.len(),
        interrupted: false,
        trajectory_time_s: traj_time,
        wall_time_s: wall,
        loop_rate_hz: if traj_time > 0.0 {
            cycles.saturating_sub(1) as f64 / traj_time
        } else {
            0.0
        },
        wall_rate_hz: if wall > 0.0 {
            cycles as f64 / wall
        } else {
            0.0
        },
        max_joint_error_rad: core::array::from_fn(|j| r.max_following_error[j]),
        rms_joint_error_rad: core::array::from_fn(|j| r.rms_following_error[j]),
        lead_ms: tracking.lead_ms,
        tracking_gain: tracking.gain_per_s,
        final_correction_rad: r.final_correction.amax(),
        max_tip_error_mm: max_tip,
        rms_tip_error_mm: (sq_tip / n.max(1) as f64).sqrt(),
        max_circle_error_mm: max_circle,
        recording: None,
        rate_warning: r.rate_warning(crate::tasks::spec::CONTROL_RATE_HZ),
    }
}

/// Print a run summary.
pub fn print_summary(s: &RunSummary) {
    println!();
    println!(
        "Run on the {} arm: {}/{} cycles, {:.2} s of trajectory in {:.3} s wall{}",
        s.target,
        s.cycles,
        s.planned_cycles,
        s.trajectory_time_s,
        s.wall_time_s,
        if s.interrupted {
            " (STOPPED by Ctrl-C, arm holding)"
        } else {
            ""
        }
    );
    println!(
        "  loop rate {:.1} Hz (trajectory time), {:.0} cycles/s wall",
        s.loop_rate_hz, s.wall_rate_hz
    );
    if let Some(w) = &s.rate_warning {
        println!("  WARNING: {w}");
    }
    println!(
        "  planned - measured, max (rad): {:.4} {:.4} {:.4} {:.4}",
        s.max_joint_error_rad[0],
        s.max_joint_error_rad[1],
        s.max_joint_error_rad[2],
        s.max_joint_error_rad[3]
    );
    println!(
        "  planned - measured, rms (rad): {:.4} {:.4} {:.4} {:.4}",
        s.rms_joint_error_rad[0],
        s.rms_joint_error_rad[1],
        s.rms_joint_error_rad[2],
        s.rms_joint_error_rad[3]
    );
    println!(
        "  tip tracking error: max {:.2} mm, rms {:.2} mm; measured tip off the circle by up to {:.2} mm",
        s.max_tip_error_mm, s.rms_tip_error_mm, s.max_circle_error_mm
    );
    if s.lead_ms > 0.0 || s.tracking_gain > 0.0 {
        println!(
            "  goals led the plan by {:.0} ms and carried a sag correction (gain {:.1}/s, {:.4} rad at the end)",
            s.lead_ms, s.tracking_gain, s.final_correction_rad
        );
    }
    if let Some(r) = &s.recording {
        println!("  recording: {r}");
    }
}

/// Write the figures (when `out.plots` names a folder) and run the task on the arm (when
/// `run`). `quiet` sends the progress lines to stderr, for `--json` on stdout.
///
/// # Errors
/// As [`crate::tasks::figures::write_circle_plots`] and [`execute`].
pub fn plots_and_run(
    model: &ArmModel,
    task: &ValidCircle,
    spec: &TargetSpec,
    out: &Outputs,
    run: bool,
    quiet: bool,
) -> Result<Option<RunSummary>> {
    if let Some(dir) = &out.plots {
        let files = crate::tasks::figures::write_circle_plots(model, task.plan(), dir)?;
        let line = format!("wrote {} figures into {}", files.len(), dir.display());
        if quiet {
            eprintln!("{line}");
        } else {
            println!("\n{line}");
        }
    }
    if !run {
        return Ok(None);
    }
    execute(model, task, spec, out).map(Some)
}

/// The error to return after a run that Ctrl-C stopped.
pub fn check_interrupted(summary: Option<&RunSummary>) -> Result<()> {
    if summary.is_some_and(|s| s.interrupted) {
        bail!("stopped by Ctrl-C; the arm holds its position and the recording is complete");
    }
    Ok(())
}
