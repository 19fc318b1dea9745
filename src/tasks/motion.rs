//! Point-to-point moves: IK to the target, a rest-to-rest quintic in joint space, every
//! sample checked (joint limits, tip above the table) before anything moves.

use anyhow::{Context, Result};
use arm_core::ik::{TipTarget, ik_closest};
use arm_core::trajectory::{JointState, Quintic};
use arm_core::{ArmModel, Joints, forward};

use nalgebra::Vector3;
use serde::Serialize;

use crate::record::JointSample;
use crate::session::{Session, Task, run_task};
use crate::tasks::drive::check_arrival;
use crate::tasks::spec::{CONTROL_RATE_HZ, MoveGoal, MoveTask, Outputs, TargetSpec};

/// Control rate of moves, Hz.
pub const MOVE_RATE_HZ: f64 = CONTROL_RATE_HZ;
/// The tip may not go below this height above the table during a move, m (the touch
/// itself ends exactly at its target).
pub const TABLE_CLEARANCE_M: f64 = 0.0;

/// The home configuration: every servo at its centre (the pose drawn in frames.png).
#[must_use]
pub fn home() -> Joints {
    Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0)
}

/// A checked move: samples at [`MOVE_RATE_HZ`], from rest to rest.
#[derive(Debug, Clone)]
pub struct Move {
    /// Time from the start (s) and the joint state.
    pub samples: Vec<(f64, JointState)>,
}

impl Move {
    /// The last configuration.
    #[must_use]
    pub fn end(&self) -> Option<Joints> {
        self.samples.last().map(|(_, s)| s.q)
    }
}

/// Duration of a move: at most 1 rad/s on each joint and at most 90 % of the joint's
/// speed limit (`max_speed_rad_s`, the calibration's), at least 0.5 s.
#[must_use]
pub fn move_duration(from: &Joints, to: &Joints, max_speed_rad_s: &[f64; 4]) -> f64 {
    // A rest-to-rest quintic peaks at 1.875 x the mean speed.
    (0..4)
        .map(|j| {
            let peak = (0.9 * max_speed_rad_s[j]).clamp(1e-3, 1.0);
            (to[j] - from[j]).abs() * 1.875 / peak
        })
        .fold(0.5, f64::max)
}

/// Plan a joint-space move; refused (nothing moves) when any sample leaves the limits or
/// puts the tip below `table_z`.
pub fn plan_joint_move(
    model: &ArmModel,
    from: &Joints,
    to: &Joints,
    duration: f64,
    table_z: f64,
) -> Result<Move> {
    model
        .check_limits(to)
        .context("the target configuration is outside the joint limits; nothing moved")?;
    let rest = |q: &Joints| JointState {
        q: *q,
        qd: Joints::zeros(),
        qdd: Joints::zeros(),
    };
    let seg = Quintic::new(&rest(from), &rest(to), duration)
        .context("cannot plan the move (check the duration)")?;
    let n = (duration * MOVE_RATE_HZ).ceil().max(1.0) as usize;
    let mut samples = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = duration * k as f64 / n as f64;
        let s = seg.eval(t);
        model.check_limits(&s.q).with_context(|| {
            format!("the path leaves the joint limits at t = {t:.2} s; nothing moved")
        })?;
        crate::session::check_above_table(
            model,
            [(t, s.q)],
            table_z + TABLE_CLEARANCE_M,
            "the path",
        )?;
        samples.push((t, s));
    }
    Ok(Move { samples })
}

/// Plan a move of the tip to `target` (m, rad pitch), on the IK branch closest to `from`,
/// within the joints' speed limits `max_speed_rad_s`.
pub fn plan_tip_move(
    model: &ArmModel,
    from: &Joints,
    target: &TipTarget,
    table_z: f64,
    max_speed_rad_s: &[f64; 4],
) -> Result<Move> {
    let sol = ik_closest(model, target, from).with_context(|| {
        format!(
            "the target ({:.1}, {:.1}, {:.1}) mm with pitch {:.3} rad is out of reach; nothing moved",
            target.position.x * 1000.0,
            target.position.y * 1000.0,
            target.position.z * 1000.0,
            target.pitch
        )
    })?;
    let q = sol
        .valid()
        .context("the target needs a configuration outside the joint limits; nothing moved")?;
    plan_joint_move(
        model,
        from,
        &q,
        move_duration(from, &q, max_speed_rad_s),
        table_z,
    )
}

/// Servos with a P-like compliance (the AX-12A's compliance slope, and the simulator's
/// model of it) sag under the arm's weight. Hold `want`, then correct the goal by what the
/// encoders measure, `rounds` times, keeping the goal inside the limits. `hold` commands a
/// goal for a while and returns the last measured sample. Returns the last goal and sample.
pub fn correct_sag(
    model: &ArmModel,
    want: &Joints,
    rounds: usize,
    mut hold: impl FnMut(&Joints) -> Result<JointSample>,
) -> Result<(Joints, JointSample)> {
    let mut goal = *want;
    let mut m = hold(&goal)?;
    for _ in 0..rounds {
        let next = goal + (want - m.position);
        if model.check_limits(&next).is_err() {
            break;
        }
        goal = next;
        m = hold(&goal)?;
    }
    Ok((goal, m))
}

/// What a move did.
#[derive(Debug, Clone, Serialize)]
pub struct MoveReport {
    /// `simulated` or the port.
    pub target: String,
    /// The planned duration, s.
    pub duration_s: f64,
    /// The measured joint angles at the end, rad.
    pub q: [f64; 4],
    /// The measured tip at the end, mm.
    pub tip_mm: [f64; 3],
}

/// Run a move on the arm `spec` names: planned within the joint limits, the calibration's
/// speed limits and above the table before anything moves, followed, the sag at the end
/// corrected, and the arrival checked against the task's tolerance. The arm then goes to
/// its rest pose and its torque off ([`crate::tasks::target::end_run`]; `spec.rest` off: it
/// holds the end).
///
/// # Errors
/// A target out of reach or outside the limits (nothing moved), an arm that cannot be
/// opened, a failed cycle, an arm that did not arrive (naming the joint that lags).
pub fn run_move(
    model: &ArmModel,
    task: &MoveTask,
    spec: &TargetSpec,
    out: &Outputs,
) -> Result<MoveReport> {
    run_task(model, task, spec, out)
}

impl Task for MoveTask {
    const NAME: &'static str = "move";
    type Plan = MoveTask;
    type Output = MoveReport;

    fn validate(&self, _model: &ArmModel) -> Result<MoveTask> {
        MoveTask::validate(*self)
    }

    fn run(&self, task: MoveTask, s: &mut Session) -> Result<MoveReport> {
        if let Some(q0) = task.from {
            s.place(&Joints::from(q0))?;
        }
        let from = s.read()?.position;
        let max_speed = s.max_speeds();
        let model = *s.model();
        // Planned and checked in full before anything moves.
        let mv = match task.goal {
            MoveGoal::Tip { xyz_mm, pitch_rad } => {
                let p = Vector3::from(xyz_mm) / 1000.0;
                let tip = TipTarget::new(p.x, p.y, p.z, pitch_rad);
                plan_tip_move(&model, &from, &tip, s.table_z, &max_speed)?
            }
            MoveGoal::Home => {
                let to = home();
                plan_joint_move(
                    &model,
                    &from,
                    &to,
                    move_duration(&from, &to, &max_speed),
                    s.table_z,
                )?
            }
        };
        let want = mv.end().unwrap_or(from);
        let last = s.run_move(&mv)?;
        check_arrival(&model, &want, &last.position, task.tolerance_rad)?;
        let tip = forward(&model, &last.position)
            .stylus(&model)
            .translation
            .vector
            * 1000.0;
        Ok(MoveReport {
            target: s.target_name(),
            duration_s: mv.samples.last().map_or(0.0, |(t, _)| *t),
            q: [
                last.position[0],
                last.position[1],
                last.position[2],
                last.position[3],
            ],
            tip_mm: [tip.x, tip.y, tip.z],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_ends_at_its_target_and_rests() {
        let m = ArmModel::dtu();
        let from = home();
        let to = Joints::new(0.3, 1.2, -0.8, -0.4);
        let mv = plan_joint_move(&m, &from, &to, 1.0, 0.0).unwrap();
        // 0.8 rad on joint 3 at a peak of 1 rad/s; a joint limited to 0.2 rad/s slows the
        // move to a peak of 0.18 rad/s.
        assert!((move_duration(&from, &to, &[3.0; 4]) - 0.8 * 1.875).abs() < 1e-12);
        let slow = move_duration(&from, &to, &[3.0, 3.0, 0.2, 3.0]);
        assert!((slow - 0.8 * 1.875 / 0.18).abs() < 1e-12);
        let (_, last) = mv.samples.last().unwrap();
        assert!((last.q - to).amax() < 1e-12);
        assert!(last.qd.amax() < 1e-12);
        assert_eq!(mv.samples.len(), 101);
    }

    #[test]
    fn joint_moves_outside_the_limits_or_through_the_table_are_refused() {
        let m = ArmModel::dtu();
        for (to, why) in [
            (Joints::new(3.0, 1.2, -0.8, -0.4), "joint limits"),
            // Stretched out horizontally, then down: the stylus hits the table.
            (Joints::new(0.0, 0.0, -0.2, -1.2), "below the table"),
        ] {
            let e = plan_joint_move(&m, &home(), &to, 1.0, 0.0).unwrap_err();
            assert!(format!("{e:#}").contains(why), "{e:#}");
        }
    }

    #[test]
    fn an_unreachable_tip_is_refused() {
        let m = ArmModel::dtu();
        let e = plan_tip_move(
            &m,
            &home(),
            &TipTarget::new(0.5, 0.0, 0.1, 0.0),
            0.0,
            &[3.0; 4],
        )
        .unwrap_err();
        assert!(format!("{e:#}").contains("out of reach"), "{e:#}");
    }
}
