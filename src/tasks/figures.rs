//! The figures of problems 7-10 (`--plots DIR`): tip path against the exact circle for
//! the assignment's 5-knot quintic and for an improved plan, joint trajectories,
//! condition numbers along both paths, static torques against phi and dynamic torques
//! against time.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use crate::plan::PlanConfig;
use anyhow::{Context, Result};
use arm_core::ArmModel;

use crate::plots::{Figure, Mark, Series, save};
use crate::tasks::plan::{ReportPlan, plan_circle, same_time};
use crate::tasks::spec::Interpolant;

/// Samples of the report's plotted plans.
pub const PLOT_SAMPLES: usize = 401;
/// Knots of the improved plan (every configuration of problem 3 is a knot).
pub const IMPROVED_KNOTS: usize = 37;

/// The plotted plans.
pub type PlotPlan = ReportPlan;

/// The task's plan (`base`, at its samples) and the improved one (a quintic through
/// [`IMPROVED_KNOTS`] knots in the same total time), for plotting.
///
/// # Errors
/// A plan that cannot be made.
pub fn plans(model: &ArmModel, base: &PlanConfig) -> Result<(Box<PlotPlan>, Box<PlotPlan>)> {
    let improved = same_time(base, crate::plan::Interpolant::Quintic, IMPROVED_KNOTS);
    let a = plan_circle(model, base).context("cannot plan the task's circle")?;
    let b = plan_circle(model, &improved).context("cannot plan the improved circle")?;
    Ok((a, b))
}

fn label(p: &PlotPlan) -> String {
    let name = Interpolant::from(p.config.interpolant).name();
    format!("{} knots, {name}", p.config.knots)
}

/// The circle angle of a point (rad, 0..2 pi) in the circle's own (u, v) axes.
fn phi_of(cfg: &PlanConfig, p: &nalgebra::Vector3<f64>) -> f64 {
    let d = p - cfg.circle.centre;
    let a = d.dot(&cfg.circle.v).atan2(d.dot(&cfg.circle.u));
    if a < 0.0 { a + 2.0 * PI } else { a }
}

const MM: f64 = 1000.0;

/// Build every circle figure (no drawing).
#[must_use]
pub fn circle_figures(five: &PlotPlan, improved: &PlotPlan) -> Vec<Figure> {
    let [statics, dynamics] = torque_figures(five);
    vec![
        tip_figure(five, improved),
        deviation_figure(five, improved),
        joints_figure(five),
        condition_figure(five, improved),
        statics,
        dynamics,
    ]
}

/// Problem 7: the tip paths in the circle's plane against the exact circle.
fn tip_figure(five: &PlotPlan, improved: &PlotPlan) -> Figure {
    let cfg = &five.config;
    let c = &cfg.circle;
    // Tip path in the circle's plane: horizontal u (y0 for the DTU circle), vertical v (z0).
    let uv = |p: &nalgebra::Vector3<f64>| {
        let d = p - c.centre;
        (d.dot(&c.u) * MM, d.dot(&c.v) * MM)
    };
    let exact: Vec<_> = (0..=360)
        .map(|k| uv(&c.point(f64::from(k) * PI / 180.0)))
        .collect();
    let tip_five: Vec<_> = five.samples().iter().map(|s| uv(&s.tip)).collect();
    let tip_improved: Vec<_> = improved.samples().iter().map(|s| uv(&s.tip)).collect();
    let knot_pts: Vec<_> = (0..cfg.knots)
        .map(|k| uv(&c.point(2.0 * PI * k as f64 / (cfg.knots - 1) as f64)))
        .collect();
    let mut tip = Figure::new(
        "tip_path",
        "Problem 7: stylus tip path against the exact circle",
        "along u (y0 here), mm from the centre",
        "along v (z0 here), mm from the centre",
    )
    .with(
        Series::line(format!("exact circle, R = {:.0} mm", c.radius * MM), exact)
            .with_mark(Mark::Reference),
    )
    .with(Series::line(
        format!(
            "{} (max dev {:.2} mm, {} samples)",
            label(five),
            five.deviation.max * MM,
            five.config.samples
        ),
        tip_five,
    ))
    .with(Series::line(
        format!(
            "{} (max dev {:.3} mm, {} samples)",
            label(improved),
            improved.deviation.max * MM,
            improved.config.samples
        ),
        tip_improved,
    ))
    .with(Series::line("knots", knot_pts).with_mark(Mark::Points));
    tip.equal_aspect = true;

    tip
}

/// Problem 7: the tip's distance from the circle over time.
fn deviation_figure(five: &PlotPlan, improved: &PlotPlan) -> Figure {
    let dev = |p: &PlotPlan| -> Vec<(f64, f64)> {
        p.samples()
            .iter()
            .map(|s| (s.t, s.deviation * MM))
            .collect()
    };
    Figure::new(
        "tip_deviation",
        "Problem 7: distance of the tip from the exact circle",
        "time, s",
        "deviation, mm",
    )
    .with(Series::line(label(five), dev(five)))
    .with(Series::line(label(improved), dev(improved)))
}

/// `fig` with one line per joint `j`, `{prefix}1` to `{prefix}4`, of `point(item, j)`.
fn per_joint<T>(
    fig: Figure,
    prefix: &str,
    items: &[T],
    point: impl Fn(&T, usize) -> (f64, f64),
) -> Figure {
    (0..4).fold(fig, |f, j| {
        let points = items.iter().map(|x| point(x, j)).collect();
        f.with(Series::line(format!("{prefix}{}", j + 1), points))
    })
}

/// Problem 6: the joint trajectories and the knots.
fn joints_figure(five: &PlotPlan) -> Figure {
    let cfg = &five.config;
    let joints_title = format!(
        "Problem 6: joint trajectories ({}, {:.2} s per segment)",
        label(five),
        cfg.segment_time
    );
    let mut joints = Figure::new("joints", &joints_title, "time, s", "joint angle, rad");
    joints = per_joint(joints, "q", five.samples(), |s, j| (s.t, s.state.q[j]));
    let knot_times: Vec<_> = five
        .knots()
        .iter()
        .enumerate()
        .flat_map(|(k, st)| {
            let t = k as f64 * cfg.segment_time;
            (0..4).map(move |j| (t, st.q[j]))
        })
        .collect();
    joints = joints.with(Series::line("knots", knot_times).with_mark(Mark::Points));

    joints
}

/// Problem 8: the condition numbers along both paths.
fn condition_figure(five: &PlotPlan, improved: &PlotPlan) -> Figure {
    let cfg = &five.config;
    let deg = 180.0 / PI;
    Figure::new(
        "condition",
        "Problem 8: condition number of the stylus Jacobian (mm units)",
        "phi, deg",
        "condition number",
    )
    .with(
        Series::line(
            "problem 3 configurations",
            five.configurations()
                .iter()
                .map(|p| (p.phi * deg, p.condition))
                .collect(),
        )
        .with_mark(Mark::Points),
    )
    .with(Series::line(
        format!("{} path", label(five)),
        sorted_by_phi(
            five.samples()
                .iter()
                .map(|s| (phi_of(cfg, &s.tip) * deg, s.condition)),
        ),
    ))
    .with(
        Series::line(
            format!("{} path", label(improved)),
            sorted_by_phi(
                improved
                    .samples()
                    .iter()
                    .map(|s| (phi_of(cfg, &s.tip) * deg, s.condition)),
            ),
        )
        .with_mark(Mark::ThinLine),
    )
}

/// Problems 9 and 10: the static torques of the payload, the dynamic torques.
fn torque_figures(five: &PlotPlan) -> [Figure; 2] {
    let cfg = &five.config;
    let deg = 180.0 / PI;
    let statics_title = format!(
        "Problem 9: joint torques holding {} N at the tip (tau = J^T F)",
        cfg.payload
    );
    let mut statics = Figure::new("static_torques", &statics_title, "phi, deg", "torque, N mm");
    statics = per_joint(statics, "tau", five.configurations(), |p, j| {
        (p.phi * deg, p.tau_payload[j] * MM)
    });

    let dynamics_title = format!(
        "Problem 10: joint torques along the {} trajectory holding {} N, D q'' + C q' + g - J^T F",
        label(five),
        cfg.payload
    );
    let mut dynamics = Figure::new("dynamic_torques", &dynamics_title, "time, s", "torque, N m");
    dynamics = per_joint(dynamics, "tau", five.samples(), |s, j| {
        (s.t, s.tau_total()[j])
    });
    [statics, dynamics]
}

fn sorted_by_phi(it: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let mut v: Vec<_> = it.collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// Plan, build and draw every circle figure into `dir`; returns the files written.
pub fn write_circle_plots(model: &ArmModel, base: &PlanConfig, dir: &Path) -> Result<Vec<PathBuf>> {
    let (five, improved) = plans(model, base)?;
    let mut out = Vec::new();
    for fig in circle_figures(&five, &improved) {
        out.extend(save(&fig, dir)?);
    }
    Ok(out)
}
