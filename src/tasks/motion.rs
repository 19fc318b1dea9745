//! Point-to-point moves: IK to the target, a rest-to-rest quintic in joint space, every
//! sample checked (joint limits, tip above the table) before anything moves.

use anyhow::{Context, Result, bail};
use arm_core::ik::{TipTarget, ik_closest};
use arm_core::trajectory::{JointState, Quintic};
use arm_core::{ArmModel, Joints, forward};

use crate::record::{JointSample, Recorder};
use crate::tasks::target::ArmTarget;

/// Control rate of moves, Hz.
pub const MOVE_RATE_HZ: f64 = 100.0;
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

/// Duration of a move: about 1 rad/s on the joint that moves most, at least 0.5 s.
#[must_use]
pub fn move_duration(from: &Joints, to: &Joints) -> f64 {
    // A rest-to-rest quintic peaks at 1.875 x the mean speed.
    let span = (to - from).amax();
    (span * 1.875 / 1.0).max(0.5)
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
        let kin = forward(model, &s.q);
        let low = kin
            .frames
            .iter()
            .skip(2)
            .map(|f| f.translation.vector.z)
            .chain(std::iter::once(kin.stylus(model).translation.vector.z))
            .fold(f64::INFINITY, f64::min);
        if low < table_z + TABLE_CLEARANCE_M - 1e-9 {
            bail!(
                "the path goes {:.1} mm below the table at t = {t:.2} s; nothing moved (pick another target or go through a higher point)",
                (table_z - low) * 1000.0
            );
        }
        samples.push((t, s));
    }
    Ok(Move { samples })
}

/// Plan a move of the tip to `target` (m, rad pitch), on the IK branch closest to `from`.
pub fn plan_tip_move(
    model: &ArmModel,
    from: &Joints,
    target: &TipTarget,
    table_z: f64,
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
    plan_joint_move(model, from, &q, move_duration(from, &q), table_z)
}

/// Drive a planned move on `target`, recording each cycle; `t0_ns` is the stamp of the
/// move's start. Returns the last measured sample.
pub fn drive(
    target: &mut dyn ArmTarget,
    mv: &Move,
    mut recorder: Option<&mut Recorder>,
    t0_ns: u64,
    realtime: bool,
) -> Result<JointSample> {
    let dt = 1.0 / MOVE_RATE_HZ;
    let wall0 = std::time::Instant::now();
    let mut last = None;
    let stop = crate::tasks::run_circle::interrupt_flag();
    for (t, s) in &mv.samples {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            bail!("stopped by Ctrl-C at t = {t:.2} s; the arm holds its position");
        }
        if realtime {
            let due = wall0 + std::time::Duration::from_secs_f64(*t);
            let now = std::time::Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        let m = target.cycle(&s.q, dt)?;
        if let Some(rec) = recorder.as_deref_mut() {
            rec.record_cycle(
                t0_ns + (t * 1e9).round() as u64,
                &JointSample {
                    position: s.q,
                    velocity: s.qd,
                    effort: Joints::zeros(),
                },
                &m,
            )?;
        }
        last = Some(m);
    }
    last.context("an empty move")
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_ends_at_its_target_and_rests() {
        let m = ArmModel::dtu();
        let from = home();
        let to = Joints::new(0.3, 1.2, -0.8, -0.4);
        let mv = plan_joint_move(&m, &from, &to, 1.0, 0.0).unwrap();
        let (_, last) = mv.samples.last().unwrap();
        assert!((last.q - to).amax() < 1e-12);
        assert!(last.qd.amax() < 1e-12);
        assert_eq!(mv.samples.len(), 101);
    }

    #[test]
    fn a_target_outside_the_limits_is_refused() {
        let m = ArmModel::dtu();
        let to = Joints::new(3.0, 1.2, -0.8, -0.4);
        let e = plan_joint_move(&m, &home(), &to, 1.0, 0.0).unwrap_err();
        assert!(format!("{e:#}").contains("joint limits"), "{e:#}");
    }

    #[test]
    fn a_path_through_the_table_is_refused() {
        let m = ArmModel::dtu();
        // Stretched out horizontally, then down: the stylus hits the table.
        let to = Joints::new(0.0, 0.0, -0.2, -1.2);
        let e = plan_joint_move(&m, &home(), &to, 1.0, 0.0).unwrap_err();
        assert!(format!("{e:#}").contains("below the table"), "{e:#}");
    }

    #[test]
    fn an_unreachable_tip_is_refused() {
        let m = ArmModel::dtu();
        let e = plan_tip_move(&m, &home(), &TipTarget::new(0.5, 0.0, 0.1, 0.0), 0.0).unwrap_err();
        assert!(format!("{e:#}").contains("out of reach"), "{e:#}");
    }
}
