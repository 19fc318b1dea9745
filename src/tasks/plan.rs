//! Problems 6, 7, 8 and 10 for `arm-cli circle`: the quintic segments (the assignment's
//! A..D table), the tip's deviation from the circle for the assignment's trajectory and
//! for better interpolants, the conditioning along the path, and the static and dynamic
//! torques against the servos' stall torque.

use crate::plan::{CirclePlan, Interpolant as PlanInterpolant, PlanConfig, plan};
use anyhow::{Context, Result, bail};
use arm_core::ArmModel;
use arm_core::model::DTU_I0;
use serde::Serialize;

use crate::tasks::spec::{Interpolant, ValidCircle};

/// A circle plan with room for [`MAX_KNOTS`] knots and configurations and [`MAX_SAMPLES`]
/// samples: the report's, the figures' and the run's.
pub type ReportPlan = CirclePlan;

/// One quintic segment: the coefficients c0..c5 (rad, rad/s, ... rad/s^5) of each joint.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentRow {
    /// "A", "B", ... (then "S27", "S28", ... past Z).
    pub name: String,
    /// Start time of the segment, s.
    pub start_s: f64,
    /// `coefficients[joint][k]`: coefficient of t^k, local time t from 0 to the duration.
    pub coefficients: [[f64; 6]; 4],
}

/// The deviation of one method's tip path from the circle (problem 7).
#[derive(Debug, Clone, Serialize)]
pub struct DeviationRow {
    /// Interpolant.
    pub interpolant: Interpolant,
    /// Knots.
    pub knots: usize,
    /// Largest distance from the circle, mm.
    pub max_mm: f64,
    /// RMS distance, mm.
    pub rms_mm: f64,
    /// The trajectory chosen by the options (the others are comparisons).
    pub selected: bool,
}

/// Conditioning (problem 8): condition numbers of the stylus Jacobian in mm units.
#[derive(Debug, Clone, Serialize)]
pub struct ConditioningReport {
    /// Smallest and largest along the circle's configurations.
    pub circle_range: [f64; 2],
    /// Smallest and largest along the sampled trajectory.
    pub path_range: [f64; 2],
    /// Smallest singular value met on the trajectory.
    pub min_singular_value: f64,
    /// Threshold above which a point counts as near-singular.
    pub threshold: f64,
    /// Whether any point is above it.
    pub singular: bool,
}

/// Peak torques along the trajectory (problems 9, 10), N mm.
#[derive(Debug, Clone, Serialize)]
pub struct TorqueReport {
    /// Largest |g(q)| per joint: the arm holding itself.
    pub peak_gravity_nmm: [f64; 4],
    /// Largest |J^T F| of the payload per joint.
    pub peak_payload_nmm: [f64; 4],
    /// Largest |D q'' + C q' + g| per joint: the arm moving.
    pub peak_dynamic_nmm: [f64; 4],
    /// Largest torque when moving and holding the payload.
    pub peak_total_nmm: [f64; 4],
    /// The AX-12A stall torque, N mm.
    pub stall_torque_nmm: f64,
    /// Stall torque over the largest total peak.
    pub stall_ratio: f64,
    /// Stall torque minus the largest total peak, N mm.
    pub stall_margin_nmm: f64,
    /// The joint with the largest total peak (1-based).
    pub worst_joint: usize,
}

/// Problems 6, 7, 8 and 10 of the circle.
#[derive(Debug, Clone, Serialize)]
pub struct PlanReport {
    /// I0 of the built-in arm, kg m^2 (absent for a model file).
    pub i0: Option<f64>,
    /// The arm planned with: "built-in DTU arm" or the model file.
    pub model: String,
    /// Knots of the selected trajectory.
    pub knots: usize,
    /// Segment time, s.
    pub segment_time_s: f64,
    /// Interpolant of the selected trajectory.
    pub interpolant: Interpolant,
    /// Samples.
    pub samples: usize,
    /// Problem 6: the quintic segments through the knots.
    pub segments: Vec<SegmentRow>,
    /// Problem 7: the selected trajectory and the comparisons.
    pub deviation: Vec<DeviationRow>,
    /// Problem 8.
    pub conditioning: ConditioningReport,
    /// Problems 9 and 10.
    pub torques: TorqueReport,
}

fn segment_name(k: usize) -> String {
    if k < 26 {
        char::from(b'A' + k as u8).to_string()
    } else {
        format!("S{}", k + 1)
    }
}

fn mm4(v: &arm_core::Joints) -> [f64; 4] {
    [v[0] * 1e3, v[1] * 1e3, v[2] * 1e3, v[3] * 1e3]
}

fn plan_here(model: &ArmModel, cfg: &PlanConfig) -> Result<Box<ReportPlan>> {
    let p = plan(model, cfg).with_context(|| {
        format!(
            "cannot plan the circle with {} knots ({:?})",
            cfg.knots, cfg.interpolant
        )
    })?;
    Ok(Box::new(p))
}

/// Plan the circle `cfg` says.
///
/// # Errors
/// A configuration, knot or sample that cannot be reached or inverted.
pub fn plan_circle(model: &ArmModel, cfg: &PlanConfig) -> Result<Box<ReportPlan>> {
    plan_here(model, cfg)
}

/// The arm a circle is planned and run with.
#[derive(Debug, Clone)]
pub struct PlanModel {
    /// The model.
    pub model: ArmModel,
    /// I0 of the built-in arm (`None` for a model file).
    pub i0: Option<f64>,
    /// "built-in DTU arm" or the model file's path.
    pub source: String,
}

/// The built-in DTU arm with `--i0`, or a model file (which gives its own inertias, so
/// `--i0` with `--model` is an error).
pub fn plan_model(path: Option<&std::path::Path>, i0: Option<f64>) -> Result<PlanModel> {
    match (path, i0) {
        (Some(_), Some(_)) => bail!(
            "--i0 scales the built-in arm's inertias, but the --model file gives its own: drop one of the two"
        ),
        (Some(p), None) => Ok(PlanModel {
            model: crate::model_file::load_model(Some(p))?,
            i0: None,
            source: p.display().to_string(),
        }),
        (None, i0) => {
            let i0 = i0.unwrap_or(DTU_I0);
            if !(i0.is_finite() && i0 >= 0.0) {
                bail!("--i0 must be a finite inertia >= 0 kg m^2 (default {DTU_I0})");
            }
            Ok(PlanModel {
                model: ArmModel::dtu_with_i0(i0),
                i0: Some(i0),
                source: "built-in DTU arm".into(),
            })
        }
    }
}

/// Plan the circle as the task says and compare with the other interpolants.
///
/// # Errors
/// A plan that cannot be made.
pub fn plan_report(model: &PlanModel, task: &ValidCircle) -> Result<PlanReport> {
    plan_report_here(model, task)
}

/// Problem 7's methods: the assignment's trajectory and better ones over the same total
/// time, and the selected one.
const METHODS: [(Interpolant, usize); 9] = [
    (Interpolant::Quintic, 5),
    (Interpolant::Quintic, 9),
    (Interpolant::Quintic, 21),
    (Interpolant::Quintic, 37),
    (Interpolant::JointSpline, 9),
    (Interpolant::JointSpline, 21),
    (Interpolant::TaskSpline, 9),
    (Interpolant::TaskSpline, 21),
    (Interpolant::ExactCircle, 5),
];

/// The plan of `interpolant` through `knots` knots in the same total time as `base`: with
/// `base`'s knot speed for the same number of knots, else the mean tip speed of going round
/// once in that time. Problem 7's comparison rows and the figures' improved plan are made
/// by it, so that a method has one deviation wherever it is shown (at the same samples).
#[must_use]
pub fn same_time(base: &PlanConfig, interpolant: PlanInterpolant, knots: usize) -> PlanConfig {
    let total = base.segment_time * base.knots.saturating_sub(1) as f64;
    let knot_speed = if knots == base.knots {
        base.knot_speed
    } else {
        2.0 * std::f64::consts::PI * base.circle.radius / total
    };
    PlanConfig {
        knots,
        segment_time: total / knots.saturating_sub(1).max(1) as f64,
        knot_speed,
        interpolant,
        ..*base
    }
}

fn deviation_rows(
    model: &ArmModel,
    base: &PlanConfig,
    selected: &ReportPlan,
    chosen: (Interpolant, usize),
) -> Result<Vec<DeviationRow>> {
    let mut methods = METHODS.to_vec();
    if !methods.contains(&chosen) {
        methods.push(chosen);
    }
    let mut deviation = Vec::new();
    for (interp, knots) in methods {
        let is_selected = (interp, knots) == chosen;
        let d = if is_selected {
            selected.deviation
        } else {
            plan_here(model, &same_time(base, interp.into(), knots))?.deviation
        };
        deviation.push(DeviationRow {
            interpolant: interp,
            knots,
            max_mm: d.max * 1e3,
            rms_mm: d.rms * 1e3,
            selected: is_selected,
        });
    }
    Ok(deviation)
}

fn plan_report_here(pm: &PlanModel, task: &ValidCircle) -> Result<PlanReport> {
    let model = pm.model;
    let base = *task.plan();
    let selected = plan_here(&model, &base)?;
    // The segment table is always the quintic one (problem 6) through the same knots.
    let quintic = if base.interpolant == PlanInterpolant::Quintic {
        None
    } else {
        Some(plan_here(
            &model,
            &PlanConfig {
                interpolant: PlanInterpolant::Quintic,
                ..base
            },
        )?)
    };
    let qp = quintic.as_deref().unwrap_or(&selected);
    let segments = qp
        .segments()
        .unwrap_or(&[])
        .iter()
        .enumerate()
        .map(|(k, s)| SegmentRow {
            name: segment_name(k),
            start_s: k as f64 * base.segment_time,
            coefficients: core::array::from_fn(|j| s.coefficients(j)),
        })
        .collect();
    let t = task.task();
    let deviation = deviation_rows(&model, &base, &selected, (t.interpolant, t.knots))?;
    let cc = selected.circle_conditioning;
    let pc = selected.path_conditioning;
    let tp = selected.torques;
    Ok(PlanReport {
        i0: pm.i0,
        model: pm.source.clone(),
        knots: base.knots,
        segment_time_s: base.segment_time,
        interpolant: t.interpolant,
        samples: base.samples,
        segments,
        deviation,
        conditioning: ConditioningReport {
            circle_range: [cc.min_condition, cc.max_condition],
            path_range: [pc.min_condition, pc.max_condition],
            min_singular_value: pc.min_sigma.min(cc.min_sigma),
            threshold: base.singular_threshold,
            singular: cc.singular() || pc.singular(),
        },
        torques: TorqueReport {
            peak_gravity_nmm: mm4(&tp.gravity),
            peak_payload_nmm: mm4(&tp.payload),
            peak_dynamic_nmm: mm4(&tp.dynamic),
            peak_total_nmm: mm4(&tp.total),
            stall_torque_nmm: base.stall_torque * 1e3,
            stall_ratio: tp.stall_ratio,
            stall_margin_nmm: tp.stall_margin * 1e3,
            worst_joint: tp.worst_joint,
        },
    })
}

fn poly(c: &[f64; 6]) -> String {
    let mut s = String::new();
    for k in (0..6).rev() {
        let v = c[k];
        if v.abs() < 5e-13 {
            continue;
        }
        let sign = if v < 0.0 { '-' } else { '+' };
        if s.is_empty() {
            if v < 0.0 {
                s.push('-');
            }
        } else {
            s.push(' ');
            s.push(sign);
            s.push(' ');
        }
        match k {
            0 => s.push_str(&format!("{:.6}", v.abs())),
            1 => s.push_str(&format!("{:.6} t", v.abs())),
            _ => s.push_str(&format!("{:.6} t^{k}", v.abs())),
        }
    }
    if s.is_empty() { "0".into() } else { s }
}

/// Print the report as tables.
pub fn print_plan_report(r: &PlanReport) {
    println!(
        "\nProblem 6: quintic segments through {} knots, {:.3} s each (rad, local time t in s)",
        r.knots, r.segment_time_s
    );
    if r.interpolant != Interpolant::Quintic {
        println!(
            "  (the run uses the {} through these knots; the table is the quintic one)",
            r.interpolant.name()
        );
    }
    for s in &r.segments {
        println!("  segment {} (from t = {:.3} s):", s.name, s.start_s);
        for (j, c) in s.coefficients.iter().enumerate() {
            println!("    q{}(t) = {}", j + 1, poly(c));
        }
    }
    println!(
        "\nProblem 7: tip deviation from the circle over {} samples (mm)",
        r.samples
    );
    println!(
        "  {:<14} {:>6} {:>12} {:>12}",
        "interpolant", "knots", "max", "rms"
    );
    for d in &r.deviation {
        let name = d.interpolant.name();
        println!(
            "  {:<14} {:>6} {:>12.6} {:>12.6}{}",
            name,
            d.knots,
            d.max_mm,
            d.rms_mm,
            if d.selected { "   <- selected" } else { "" }
        );
    }
    let c = &r.conditioning;
    println!(
        "\nProblem 8: condition number (mm units) on the circle {:.1} .. {:.1}, along the trajectory {:.1} .. {:.1}; smallest singular value {:.3}: {}",
        c.circle_range[0],
        c.circle_range[1],
        c.path_range[0],
        c.path_range[1],
        c.min_singular_value,
        if c.singular {
            "NEAR A SINGULARITY"
        } else {
            "no singularity"
        }
    );
    let t = &r.torques;
    let row = |v: &[f64; 4]| format!("{:>8.1} {:>8.1} {:>8.1} {:>8.1}", v[0], v[1], v[2], v[3]);
    let arm = match r.i0 {
        Some(i0) => format!("I0 = {i0:.4e} kg m^2"),
        None => r.model.clone(),
    };
    println!("\nProblems 9-10: peak |torque| along the trajectory (N mm), {arm}");
    println!(
        "  {:<26} {:>8} {:>8} {:>8} {:>8}",
        "", "joint 1", "joint 2", "joint 3", "joint 4"
    );
    println!("  {:<26} {}", "gravity g(q)", row(&t.peak_gravity_nmm));
    println!("  {:<26} {}", "payload J^T F", row(&t.peak_payload_nmm));
    println!(
        "  {:<26} {}",
        "dynamic D q''+C q'+g",
        row(&t.peak_dynamic_nmm)
    );
    println!("  {:<26} {}", "dynamic + payload", row(&t.peak_total_nmm));
    println!(
        "  stall torque {:.0} N mm: {:.2}x the worst peak (joint {}), margin {:.1} N mm",
        t.stall_torque_nmm, t.stall_ratio, t.worst_joint, t.stall_margin_nmm
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dtu() -> PlanModel {
        plan_model(None, None).unwrap()
    }

    #[test]
    fn model_and_i0_are_checked() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let e = plan_model(None, Some(bad)).unwrap_err().to_string();
            assert!(e.starts_with("--i0"), "{e}");
        }
        let e = plan_model(Some(std::path::Path::new("models/dtu.toml")), Some(1e-5))
            .unwrap_err()
            .to_string();
        assert!(e.contains("drop one"), "{e}");
        assert_eq!(dtu().model, ArmModel::dtu());
        assert_eq!(dtu().i0, Some(DTU_I0));
    }

    fn task() -> ValidCircle {
        crate::tasks::spec::CircleTask::default()
            .validate()
            .unwrap()
    }

    #[test]
    fn the_tables_37_knot_row_is_the_figures_improved_plan() {
        // Problem 7's table, the figure's legend and the report show one number for the
        // 37-knot quintic (at the same samples): the same plan is behind all three.
        let r = plan_report(&dtu(), &task()).unwrap();
        let row = r
            .deviation
            .iter()
            .find(|d| d.interpolant == Interpolant::Quintic && d.knots == 37)
            .expect("a 37-knot quintic row");
        let (_, improved) = crate::tasks::figures::plans(&ArmModel::dtu(), task().plan()).unwrap();
        assert_eq!(improved.config.samples, r.samples);
        assert_eq!(row.max_mm, improved.deviation.max * 1e3);
        assert_eq!(row.rms_mm, improved.deviation.rms * 1e3);
    }

    #[test]
    fn default_report_has_problem_6_table_and_better_methods() {
        let r = plan_report(&dtu(), &task()).unwrap();
        let names: Vec<_> = r.segments.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C", "D"]);
        assert_eq!(r.segment_time_s, 2.0);
        let sel: Vec<_> = r.deviation.iter().filter(|d| d.selected).collect();
        assert_eq!(sel.len(), 1);
        assert!(sel[0].max_mm > 2.0);
        // some improved method with at most 21 knots reaches 0.01 mm
        assert!(r.deviation.iter().any(|d| d.knots <= 21
            && d.interpolant != Interpolant::ExactCircle
            && d.max_mm <= 0.01));
        assert!(r.torques.stall_ratio > 1.0 && !r.conditioning.singular);
    }

    #[test]
    fn i0_changes_the_dynamic_torques_only() {
        let a = plan_report(&dtu(), &task()).unwrap();
        let no_i0 = plan_model(None, Some(0.0)).unwrap();
        let b = plan_report(&no_i0, &task()).unwrap();
        assert_eq!(a.torques.peak_gravity_nmm, b.torques.peak_gravity_nmm);
        assert_ne!(a.torques.peak_dynamic_nmm, b.torques.peak_dynamic_nmm);
    }
}
