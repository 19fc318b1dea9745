//! `arm-cli report`: the assignment's answers, problems 1-10 and 11b, computed and written
//! as Markdown with tables and figures (the document a student would hand in).

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::plan::PlanConfig;
use anyhow::{Context, Result};
use arm_core::ik::{TipTarget, ik_all};
use arm_core::jacobian::{inverse_velocity, jacobian_camera, jacobian_stylus};
use arm_core::{ArmModel, Joints, Pose, forward};
use nalgebra::Vector3;

use crate::tasks::circle::{CircleReport, circle_report};
use crate::tasks::figures::{PLOT_SAMPLES, PlotPlan, circle_figures, plans};
use crate::tasks::probe::{ProbeReport, ProbeTask};
use crate::tasks::run_circle::RunSummary;

/// What the report contains besides the computed answers.
#[derive(Debug, Clone)]
pub struct ReportInputs {
    /// The arm.
    pub model: ArmModel,
    /// Where the model came from (for the text).
    pub model_source: String,
    /// A simulated probe run for 11b, when one was made.
    pub probe: Option<ProbeReport>,
    /// The probe's settings.
    pub probe_config: ProbeTask,
    /// The circle run on the simulated arm, when one was made.
    pub circle_run: Option<RunSummary>,
}

fn pose_table(out: &mut String, p: &Pose, unit_mm: bool) {
    let h = p.to_homogeneous();
    let s = if unit_mm { 1000.0 } else { 1.0 };
    out.push_str("| | | | |\n|---:|---:|---:|---:|\n");
    for i in 0..4 {
        let f = |j: usize| {
            if j == 3 && i < 3 {
                h[(i, j)] * s
            } else {
                h[(i, j)]
            }
        };
        let _ = writeln!(
            out,
            "| {:.4} | {:.4} | {:.4} | {:.2} |",
            f(0),
            f(1),
            f(2),
            f(3)
        );
    }
    out.push('\n');
}

fn jacobian_table(out: &mut String, j: &arm_core::Jacobian) {
    out.push_str("| row | joint 1 | joint 2 | joint 3 | joint 4 |\n|---|---:|---:|---:|---:|\n");
    let names = ["vx (mm/rad)", "vy", "vz", "wx (rad/rad)", "wy", "wz"];
    for (i, name) in names.iter().enumerate() {
        let s = if i < 3 { 1000.0 } else { 1.0 };
        let _ = writeln!(
            out,
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} |",
            j[(i, 0)] * s,
            j[(i, 1)] * s,
            j[(i, 2)] * s,
            j[(i, 3)] * s
        );
    }
    out.push('\n');
}

fn q_str(q: &Joints) -> String {
    format!("({:.4}, {:.4}, {:.4}, {:.4})", q[0], q[1], q[2], q[3])
}

/// Write `DIR/report.md` and its figures into `DIR/figures`; returns the report's path.
pub fn write_report(inputs: &ReportInputs, dir: &Path) -> Result<PathBuf> {
    let m = &inputs.model;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create {}; check the path", dir.display()))?;
    let fig_dir = dir.join("figures");
    // The assignment's task, sampled finely for the figures and problem 7's figures.
    let base = PlanConfig {
        samples: PLOT_SAMPLES,
        ..*crate::tasks::spec::CircleTask::default().validate()?.plan()
    };
    let (five, improved) = plans(m, &base)?;
    let figs = circle_figures(&five, &improved);
    for f in &figs {
        crate::plots::save(f, &fig_dir)?;
    }
    let cr = circle_report(m, &five);
    let mut o = String::new();
    header(&mut o, &inputs.model_source);
    problem1(&mut o, m);
    problem2(&mut o, m)?;
    problem3(&mut o, &cr);
    problem4(&mut o, m, &cr);
    problem5(&mut o, m, &cr)?;
    problem6(&mut o, &five);
    problem7(&mut o, &five, &improved);
    problem8(&mut o, &five);
    problem9(&mut o, &cr);
    problem10(&mut o, &five);
    if let Some(r) = &inputs.circle_run {
        circle_run(&mut o, r);
    }
    problem11b(&mut o, inputs.probe.as_ref());
    let path = dir.join("report.md");
    std::fs::write(&path, o).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(path)
}

/// The title and what the numbers are.
fn header(o: &mut String, model_source: &str) {
    let _ = writeln!(
        o,
        "# DTU 34753 Robotics: the arm assignment, computed\n\n\
         Every number below is computed by `arm-cli report` (arm toolkit {}) from the arm model \
         ({}); nothing is typed in. Lengths in mm unless stated, angles in rad, torques in N m \
         or N mm as stated.\n",
        env!("CARGO_PKG_VERSION"),
        model_source
    );
}

/// Problem 1: the DH table, the closed-form tip and two poses.
fn problem1(o: &mut String, m: &ArmModel) {
    o.push_str("## Problem 1: forward kinematics\n\n");
    o.push_str(
        "Standard DH, `T(i-1,i) = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, with the table of the model:\n\n\
         | joint | d (mm) | a (mm) | alpha (rad) |\n|---|---:|---:|---:|\n",
    );
    for (i, r) in m.dh.iter().enumerate() {
        let _ = writeln!(
            o,
            "| {} | {:.1} | {:.1} | {:.4} |",
            i + 1,
            r.d * 1000.0,
            r.a * 1000.0,
            r.alpha
        );
    }
    o.push_str("\nT40 = T01 T12 T23 T34 is the stylus; T50 = T40 T45 (the camera).");
    let ct = m.camera.translation.vector * 1000.0;
    let _ = writeln!(
        o,
        " T45 is a translation of ({:.1}, {:.1}, {:.1}) mm in frame 4. For the DTU arm, with \
         c_i = cos q_i, c23 = cos(q2 + q3), ... the tip is\n\n\
         `o4 = (c1 (93 c2 + 93 c23 + 50 c234), s1 (93 c2 + 93 c23 + 50 c234), 50 + 93 s2 + 93 s23 + 50 s234)` mm.\n",
        ct.x, ct.y, ct.z
    );
    let q_ex = Joints::new(0.0, PI / 2.0, 0.0, 0.0);
    let q_ex2 = Joints::new(0.3, 1.2, -0.9, -0.4);
    for q in [q_ex, q_ex2] {
        let k = forward(m, &q);
        let _ = writeln!(o, "At q = {}: T40 (translation in mm) =\n", q_str(&q));
        pose_table(o, &k.stylus(m), true);
        o.push_str("and T50 =\n\n");
        pose_table(o, &k.camera(m), true);
    }
}

/// Problem 2: every IK branch of the circle's first point.
fn problem2(o: &mut String, m: &ArmModel) -> Result<()> {
    o.push_str("## Problem 2: inverse kinematics\n\n");
    o.push_str(
        "Closed form from o4 and the stylus pitch phi (the z-component of x4 is sin phi): q1 = \
         atan2(y, x); the wrist point is the tip pulled back 50 mm along the stylus; q2, q3 solve \
         the planar two-link problem (elbow up q3 < 0, elbow down q3 > 0); q4 = phi - q2 - q3. \
         Reaching over the back (q1 + pi) gives two more. Example, the first point of the circle:\n\n\
         | branch | q1 | q2 | q3 | q4 | within limits | FK error (mm) |\n|---|---:|---:|---:|---:|---|---:|\n",
    );
    let target = TipTarget::new(0.150, 0.032, 0.120, 0.0);
    let sols = ik_all(m, &target).context("the example IK target is out of reach")?;
    for s in &sols {
        let tip = forward(m, &s.q).stylus(m).translation.vector;
        let _ = writeln!(
            o,
            "| {:?} {:?} | {:.4} | {:.4} | {:.4} | {:.4} | {} | {:.1e} |",
            s.branch.base,
            s.branch.elbow,
            s.q[0],
            s.q[1],
            s.q[2],
            s.q[3],
            if s.is_valid() { "yes" } else { "no" },
            (tip - target.position).norm() * 1000.0
        );
    }
    o.push('\n');
    Ok(())
}

/// Problem 3: the 37 configurations of the circle.
fn problem3(o: &mut String, cr: &CircleReport) {
    o.push_str("## Problem 3: the circle\n\n");
    o.push_str(
        "Centre (150, 0, 120) mm, radius 32 mm in the plane x = 150, p(phi) = c + R (0, cos phi, \
         sin phi), stylus horizontal, elbow up, 37 configurations:\n\n\
         | j | phi | q1 | q2 | q3 | q4 | tip error (mm) |\n|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in &cr.rows {
        let _ = writeln!(
            o,
            "| {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.1e} |",
            r.j, r.phi, r.q[0], r.q[1], r.q[2], r.q[3], r.tip_error_mm
        );
    }
    let _ = writeln!(
        o,
        "\nEvery configuration puts the tip on the circle to {:.1e} mm.\n",
        cr.max_tip_error_mm
    );
}

/// Problem 4: the stylus and camera Jacobians at four points.
fn problem4(o: &mut String, m: &ArmModel, cr: &CircleReport) {
    o.push_str("## Problem 4: Jacobians\n\nGeometric, base frame, linear part in mm/rad.\n\n");
    for (j, phi) in [(0usize, "0"), (9, "pi/2"), (18, "pi"), (27, "3 pi/2")] {
        let q = Joints::from(cr.rows[j].q);
        let k = forward(m, &q);
        let _ = writeln!(o, "### phi = {phi}\n\nStylus:\n");
        jacobian_table(o, &jacobian_stylus(m, &k));
        o.push_str("Camera:\n\n");
        jacobian_table(o, &jacobian_camera(m, &k));
    }
}

/// Problem 5: joint velocities for a tip velocity.
fn problem5(o: &mut String, m: &ArmModel, cr: &CircleReport) -> Result<()> {
    let q9 = Joints::from(cr.rows[9].q);
    let qd = inverse_velocity(m, &forward(m, &q9), &Vector3::new(0.0, -0.003, 0.0), 0.0)
        .context("problem 5: the arm is singular at phi = pi/2")?;
    let _ = writeln!(
        o,
        "## Problem 5: joint velocities\n\nAt phi = pi/2, tip velocity (0, -3, 0) mm/s with the \
         stylus kept horizontal (q2' + q3' + q4' = 0), from the 4x4 task Jacobian:\n\n\
         q' = ({:.5}, {:.5}, {:.5}, {:.5}) rad/s.\n",
        qd[0], qd[1], qd[2], qd[3]
    );
    Ok(())
}

/// Problem 6: the quintic segments' coefficients.
fn problem6(o: &mut String, five: &PlotPlan) {
    o.push_str(
        "## Problem 6: quintic segments\n\nKnots j = 0, 9, 18, 27, 36, 2 s apart, tip velocities \
         (0,0,0), (0,-27,0), (0,0,-27), (0,27,0), (0,0,0) mm/s (stylus horizontal), zero \
         accelerations at every knot. Each segment q(t) = c0 + c1 t + ... + c5 t^5, t in 0..2 s:\n\n",
    );
    if let Some(segs) = five.segments() {
        for (s, seg) in segs.iter().enumerate() {
            let name = char::from(b'A' + u8::try_from(s).unwrap_or(25).min(25));
            let _ = writeln!(
                o,
                "**Segment {name}**\n\n| joint | c0 | c1 | c2 | c3 | c4 | c5 |\n|---|---:|---:|---:|---:|---:|---:|"
            );
            for j in 0..4 {
                let c = seg.coefficients(j);
                let _ = writeln!(
                    o,
                    "| {} | {:.6} | {:.6} | {:.6} | {:.6} | {:.7} | {:.7} |",
                    j + 1,
                    c[0],
                    c[1],
                    c[2],
                    c[3],
                    c[4],
                    c[5]
                );
            }
            o.push('\n');
        }
    }
    o.push_str("![joint trajectories](figures/joints.png)\n\n");
}

/// Problem 7: the tip path's deviation, 5 knots against 37.
fn problem7(o: &mut String, five: &PlotPlan, improved: &PlotPlan) {
    let _ = writeln!(
        o,
        "## Problem 7: the tip path\n\nThe 5-knot quintic misses the circle by up to {:.2} mm \
         (rms {:.2} mm). Using every configuration of problem 3 as a knot (37 knots, the same \
         8 s, tangent speed 2 pi R / 8 s) cuts the deviation to {:.3} mm (rms {:.4} mm); \
         both over {} samples of the 8 s.\n\n\
         ![tip path](figures/tip_path.png)\n\n![deviation](figures/tip_deviation.png)\n",
        five.deviation.max * 1000.0,
        five.deviation.rms * 1000.0,
        improved.deviation.max * 1000.0,
        improved.deviation.rms * 1000.0,
        improved.config.samples
    );
}

/// Problem 8: condition numbers along the circle and the path.
fn problem8(o: &mut String, five: &PlotPlan) {
    let cc = &five.circle_conditioning;
    let pc = &five.path_conditioning;
    let _ = writeln!(
        o,
        "## Problem 8: singularities\n\nCondition number of the stylus Jacobian (linear part in \
         mm): {:.1} .. {:.1} on the configurations of problem 3 and {:.1} .. {:.1} along the \
         interpolated path; the smallest singular value stays at {:.3} (mm units) or more. {}\n\n\
         ![condition numbers](figures/condition.png)\n",
        cc.min_condition,
        cc.max_condition,
        pc.min_condition,
        pc.max_condition,
        cc.min_sigma.min(pc.min_sigma),
        if cc.singular() || pc.singular() {
            "Some points are near a singularity."
        } else {
            "There is no singularity on either path."
        }
    );
}

/// Problem 9: static torques for 1 N at the tip.
fn problem9(o: &mut String, cr: &CircleReport) {
    let _ = writeln!(
        o,
        "## Problem 9: statics\n\ntau = J^T F for 1 N along -z0 at the tip (the arm's own mass \
         neglected). Peak |tau| over the circle: ({:.1}, {:.1}, {:.1}, {:.1}) N mm; at phi = 0: \
         ({:.1}, {:.1}, {:.1}, {:.1}) N mm.\n\n![static torques](figures/static_torques.png)\n",
        cr.peak_static_torque_nmm[0],
        cr.peak_static_torque_nmm[1],
        cr.peak_static_torque_nmm[2],
        cr.peak_static_torque_nmm[3],
        cr.rows[0].static_torque_nmm[0],
        cr.rows[0].static_torque_nmm[1],
        cr.rows[0].static_torque_nmm[2],
        cr.rows[0].static_torque_nmm[3]
    );
}

/// Problem 10: the dynamic torques along the trajectory.
fn problem10(o: &mut String, five: &PlotPlan) {
    let t = &five.torques;
    let _ = writeln!(
        o,
        "## Problem 10: dynamics\n\nD(q) q'' + C(q, q') q' + g(q) = tau, with D from the \
         centre-of-mass Jacobians and the model's rotated inertias, C from the \
         Christoffel symbols and g from the potential energy. Along the 5-knot trajectory the \
         peak |tau| is ({:.4}, {:.4}, {:.4}, {:.4}) N m, of which gravity alone ({:.4}, {:.4}, \
         {:.4}, {:.4}) N m: the motion is slow, gravity dominates. With the 1 N payload the worst \
         joint is {} and the AX-12A's 1.5 N m stall torque is {:.1} times the load.\n\n\
         ![dynamic torques](figures/dynamic_torques.png)\n",
        t.dynamic[0],
        t.dynamic[1],
        t.dynamic[2],
        t.dynamic[3],
        t.gravity[0],
        t.gravity[1],
        t.gravity[2],
        t.gravity[3],
        t.worst_joint,
        t.stall_ratio
    );
}

/// The circle run on the simulated arm.
fn circle_run(o: &mut String, r: &RunSummary) {
    let _ = writeln!(
        o,
        "### Running it\n\nThe 5-knot trajectory sampled at 100 Hz and sent to the simulated \
         AX-12A arm (Protocol 1.0 bus at 1 Mbps on a virtual clock): {} of {} cycles, loop rate \
         {:.1} Hz. Planned minus measured joint angles, max ({:.4}, {:.4}, {:.4}, {:.4}) rad, \
         rms ({:.4}, {:.4}, {:.4}, {:.4}) rad; the measured tip is up to {:.2} mm (rms {:.2} mm) \
         from the planned one and up to {:.2} mm from the exact circle. The goals led the plan \
         by {:.0} ms and carried an integral correction of the servos' sag (gain {:.1}/s): \
         their proportional compliance lags behind the goals and sags under the arm's \
         weight (one step of the AX-12A's encoder is 0.29 degrees).\n",
        r.cycles,
        r.planned_cycles,
        r.loop_rate_hz,
        r.max_joint_error_rad[0],
        r.max_joint_error_rad[1],
        r.max_joint_error_rad[2],
        r.max_joint_error_rad[3],
        r.rms_joint_error_rad[0],
        r.rms_joint_error_rad[1],
        r.rms_joint_error_rad[2],
        r.rms_joint_error_rad[3],
        r.max_tip_error_mm,
        r.rms_tip_error_mm,
        r.max_circle_error_mm,
        r.lead_ms,
        r.tracking_gain
    );
}

/// Problem 11b: the probe run's touches.
fn problem11b(o: &mut String, probe: Option<&ProbeReport>) {
    o.push_str("## Problem 11b: see and touch the red candies\n\n");
    match probe {
        Some(r) => {
            let _ = writeln!(
                o,
                "A simulated run: {} candies ({} red) at random (seed {}) in the probe area \
                 (100..190 mm from the base, within 35 deg of x0), the camera moved to {} views \
                 chosen to cover the area (share unseen {:.1} %), images rendered from the \
                 camera's pose, red found by an HSV threshold that wraps around H = 180, \
                 centroids back-projected onto the table, then approach, touch (the stylus tip \
                 on the candy's top, 4 mm), retract.\n\n\
                 | # | x (mm) | y (mm) | pitch (deg) | nearest candy | horizontal error (mm) | 3-D error (mm) | on a red candy |\n\
                 |---:|---:|---:|---:|---|---:|---:|---|",
                r.candies,
                r.reds,
                r.seed,
                r.views,
                r.unseen_fraction * 100.0
            );
            for (i, t) in r.touches.iter().enumerate() {
                if let Some(why) = &t.skipped {
                    let _ = writeln!(o, "| {} | | | | skipped: {why} | | | no |", i + 1);
                    continue;
                }
                let cells = t.cells().join(" | ");
                let hit = if t.hit { "yes" } else { "no" };
                let _ = writeln!(o, "| {} | {cells} | {hit} |", i + 1);
            }
            let _ = writeln!(
                o,
                "\nTouched {} of {} red candies, missed {}, wrong touches {}; touch error max \
                 {:.2} mm, mean {:.2} mm.\n\n![map](figures/probe_map.png)\n\n![a view](figures/probe_view_01.png)\n",
                r.touches.iter().filter(|t| t.hit).count(),
                r.reds,
                r.missed.len(),
                r.wrong,
                r.max_error_mm,
                r.mean_error_mm
            );
        }
        None => o.push_str("Not run (use `arm-cli report` without `--no-probe`).\n"),
    }
}
