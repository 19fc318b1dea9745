//! One way to drive a task's trajectories on an arm: [`ArmTarget::follow`], that is
//! arm-hw's `Arm::follow` (one follower for the CLI, Python and every task), paced on the
//! wall clock unless fast, each cycle recorded, the task's clock kept, Ctrl-C obeyed.
//!
//! What the arm is left in (until the task's end, [`crate::tasks::target::end_run`], sends
//! it to its rest pose): after a normal end it holds the last goal, torque on; after
//! Ctrl-C it holds where it is, torque on; after a servo alarm (overload, overheating)
//! that servo's torque is off and the other joints hold (with
//! [`AlarmAction::Hold`](crate::tasks::spec::AlarmAction::Hold) every joint holds); after
//! any other error every joint holds where it is.

use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use arm_core::{ArmModel, Joints, forward};
use arm_hw::arm::{
    CycleInfo, FollowError, FollowOptions, FollowReport, OnAlarm, OnError, StopReason,
};

use crate::record::{JointSample, Recorder};
use crate::tasks::motion::Move;
use crate::tasks::run_circle::interrupt_flag;
use crate::tasks::spec::{AlarmAction, CONTROL_RATE_HZ};
use crate::tasks::target::{ArmTarget, joint_sample};

/// How often the servos' health is recorded, s of task time.
pub const HEALTH_PERIOD_S: f64 = 1.0;

/// What one follower run did.
#[derive(Debug, Clone)]
pub struct Followed {
    /// The follower's report.
    pub report: FollowReport,
    /// The goals sent, rad.
    pub goals: Vec<Joints>,
    /// The measured states (None where the read failed).
    pub measured: Vec<Option<JointSample>>,
}

impl Followed {
    /// `true` when Ctrl-C stopped the motion (the arm holds where it is).
    #[must_use]
    pub fn interrupted(&self) -> bool {
        self.report.stopped == Some(StopReason::Requested)
    }
}

/// Drives a task's trajectories on an arm.
pub struct Driver<'a> {
    /// The arm.
    pub target: &'a mut dyn ArmTarget,
    /// Where the cycles are recorded (`None`: not recorded).
    pub recorder: Option<&'a mut Recorder>,
    /// Stamp of the task's time 0, ns since the epoch.
    pub start_ns: u64,
    /// Trajectory time so far, s.
    pub t: f64,
    /// The last goal sent (moves start from it, so that the goals are continuous).
    pub q: Joints,
    /// What a servo alarm does.
    pub on_alarm: AlarmAction,
    /// Task time of the last `/servo_health` recorded, s.
    last_health_t: Option<f64>,
    realtime: bool,
    wall0: Instant,
}

/// Where a driver left off (the task's clock, the last goal), for the next driver on the
/// same arm to carry on from ([`Driver::resume`]).
#[derive(Debug, Clone, Copy)]
pub struct DriveState {
    /// Stamp of the task's time 0, ns since the epoch.
    pub start_ns: u64,
    /// Trajectory time so far, s.
    pub t: f64,
    /// The last goal sent.
    pub q: Joints,
    last_health_t: Option<f64>,
    realtime: bool,
    wall0: Instant,
}

impl<'a> Driver<'a> {
    /// A driver carrying on where `state` left off.
    pub fn resume(
        target: &'a mut dyn ArmTarget,
        recorder: Option<&'a mut Recorder>,
        state: DriveState,
    ) -> Self {
        Driver {
            target,
            recorder,
            start_ns: state.start_ns,
            t: state.t,
            q: state.q,
            on_alarm: AlarmAction::default(),
            last_health_t: state.last_health_t,
            realtime: state.realtime,
            wall0: state.wall0,
        }
    }

    /// Where this driver is, for [`Driver::resume`].
    #[must_use]
    pub fn state(&self) -> DriveState {
        DriveState {
            start_ns: self.start_ns,
            t: self.t,
            q: self.q,
            last_health_t: self.last_health_t,
            realtime: self.realtime,
            wall0: self.wall0,
        }
    }

    /// A driver starting where the arm is; `realtime` paces the cycles on the wall clock.
    ///
    /// # Errors
    /// The arm cannot be read.
    pub fn new(
        target: &'a mut dyn ArmTarget,
        recorder: Option<&'a mut Recorder>,
        start_ns: u64,
        realtime: bool,
    ) -> Result<Self> {
        let q = target.read()?.position;
        Ok(Driver {
            target,
            recorder,
            start_ns,
            t: 0.0,
            q,
            on_alarm: AlarmAction::default(),
            last_health_t: None,
            realtime,
            wall0: Instant::now(),
        })
    }

    /// On a driver paced on the wall clock (not `--fast`), sleep until the task's time `t`
    /// (s) is due; returns how late it already was, s (0 when on time or not paced).
    #[must_use]
    pub fn pace(&self, t: f64) -> f64 {
        if !self.realtime || !t.is_finite() {
            return 0.0;
        }
        let due = self.wall0 + Duration::from_secs_f64(t.max(0.0));
        let now = Instant::now();
        match due.checked_duration_since(now) {
            Some(rest) => {
                std::thread::sleep(rest);
                0.0
            }
            None => now.duration_since(due).as_secs_f64(),
        }
    }

    /// The follower's options for `cycles` at the control rate: hold on an error and on
    /// Ctrl-C, a servo alarm as [`Driver::on_alarm`] says, the whole state read.
    #[must_use]
    pub fn options(&self, cycles: usize) -> FollowOptions {
        let mut o = FollowOptions::new(
            CONTROL_RATE_HZ,
            cycles.saturating_sub(1) as f64 / CONTROL_RATE_HZ,
        );
        o.on_error = OnError::Hold;
        o.on_alarm = match self.on_alarm {
            AlarmAction::ServoOff => OnAlarm::ServoOff,
            AlarmAction::Hold => OnAlarm::AsOnError,
        };
        o.stop = Some(interrupt_flag());
        o.read_state = true;
        o
    }

    /// Follow `commands` (one per control cycle: the position, and the velocity and torque
    /// recorded as commanded) with `opts` (from [`Driver::options`]). After Ctrl-C the
    /// result says [`Followed::interrupted`].
    ///
    /// # Errors
    /// The follower's error (saying what the arm was left in), or a recording that cannot
    /// be written.
    pub fn follow(&mut self, commands: &[JointSample], opts: &FollowOptions) -> Result<Followed> {
        let n = commands.len();
        let rate = opts.rate_hz;
        let mut at = |t: f64| commands[((t * rate).round() as usize).min(n - 1)].position;
        let (mut goals, mut measured) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut record_error = None;
        let (t0, start_ns, realtime, wall0) = (self.t, self.start_ns, self.realtime, self.wall0);
        let recorder = &mut self.recorder;
        let last_health_t = &mut self.last_health_t;
        let mut on_cycle = |c: &CycleInfo| {
            let t = t0 + c.t;
            if realtime {
                let due = wall0 + Duration::from_secs_f64(t);
                if let Some(rest) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(rest);
                }
            }
            let m = c.state.as_ref().map(joint_sample);
            goals.push(c.goal);
            measured.push(m);
            let cmd = JointSample {
                position: c.goal,
                ..commands[c.index.min(n - 1)]
            };
            if let (Some(rec), Some(m)) = (recorder.as_deref_mut(), m.as_ref()) {
                let stamp = start_ns + (t * 1e9).round() as u64;
                if let Err(e) = rec.record_cycle(stamp, &cmd, m) {
                    record_error = Some(e);
                    return ControlFlow::Break(());
                }
                // The servos' health about once a second (the watch reads at least that often).
                if last_health_t.is_none_or(|l| t - l >= HEALTH_PERIOD_S) {
                    if let Err(e) = rec.record_health(stamp, &c.health) {
                        record_error = Some(e);
                        return ControlFlow::Break(());
                    }
                    if c.health.iter().any(Option::is_some) {
                        *last_health_t = Some(t);
                    }
                }
            }
            ControlFlow::Continue(())
        };
        if n == 0 {
            bail!("an empty trajectory");
        }
        let result = self.target.follow(&mut at, opts, &mut on_cycle);
        if let (Err(e), Some(rec)) = (&result, self.recorder.as_deref_mut()) {
            // What the watch read last, so that a recording of a health stop shows why.
            let t = self.t + e.report.cycles as f64 / rate;
            let stamp = self.start_ns + (t * 1e9).round() as u64;
            let _ = rec.record_health(stamp, &self.target.health());
        }
        let report = result.map_err(|e| follow_failure(&e, self.t, opts))?;
        self.t += report.cycles as f64 / rate;
        if let Some(last) = goals.last() {
            self.q = *last;
        }
        if let Some(e) = record_error {
            return Err(
                anyhow::Error::new(e).context("the recording failed; the arm holds its position")
            );
        }
        Ok(Followed {
            report,
            goals,
            measured,
        })
    }

    /// [`Driver::follow`], with Ctrl-C as an error.
    fn follow_all(&mut self, commands: &[JointSample], opts: &FollowOptions) -> Result<Followed> {
        let f = self.follow(commands, opts)?;
        if f.interrupted() {
            bail!(
                "stopped by Ctrl-C at t = {:.2} s; the arm holds its position",
                self.t
            );
        }
        Ok(f)
    }

    /// Follow a planned move.
    ///
    /// # Errors
    /// As [`Driver::follow`], and Ctrl-C.
    pub fn run(&mut self, mv: &Move) -> Result<Followed> {
        let commands: Vec<JointSample> = mv
            .samples
            .iter()
            .map(|(_, s)| JointSample {
                position: s.q,
                velocity: s.qd,
                effort: Joints::zeros(),
            })
            .collect();
        let opts = self.options(commands.len());
        self.follow_all(&commands, &opts)
    }

    /// Hold `q` for `seconds`; returns the last measurement.
    ///
    /// # Errors
    /// As [`Driver::follow`], and Ctrl-C.
    pub fn hold(&mut self, q: &Joints, seconds: f64) -> Result<JointSample> {
        let n = (seconds * CONTROL_RATE_HZ).ceil().max(1.0) as usize;
        let cmd = JointSample::still(*q);
        let mut opts = self.options(n);
        // A sag correction steps the goal by up to a few tenths of a radian.
        opts.max_start_distance = 0.5;
        let f = self.follow_all(&vec![cmd; n], &opts)?;
        f.measured
            .into_iter()
            .rev()
            .flatten()
            .next()
            .context("no cycle of the hold could read the arm")
    }

    /// Hold `want`, then correct the goal by what the encoders measure, `rounds` times
    /// ([`crate::tasks::motion::correct_sag`]), each goal held `seconds`. Returns the last
    /// goal and measurement.
    ///
    /// # Errors
    /// As [`Driver::follow`].
    pub fn settle(
        &mut self,
        model: &ArmModel,
        want: &Joints,
        rounds: usize,
        seconds: f64,
    ) -> Result<(Joints, JointSample)> {
        crate::tasks::motion::correct_sag(model, want, rounds, |g| self.hold(g, seconds))
    }
}

/// The error of a failed follower run, saying what the arm was left in.
fn follow_failure(e: &FollowError, t0: f64, opts: &FollowOptions) -> anyhow::Error {
    let t = t0 + e.report.cycles as f64 / opts.rate_hz;
    let left = match (e.report.servo_off, opts.on_error) {
        (Some(j), OnError::Hold) => {
            format!("joint {j}'s torque is now off after its alarm, the other joints hold")
        }
        (Some(j), OnError::TorqueOff) => {
            format!("joint {j}'s torque is now off after its alarm, and so is every joint's")
        }
        (None, OnError::Hold) => "the arm holds its position".to_owned(),
        (None, OnError::TorqueOff) => "the arm's torque is off".to_owned(),
    };
    anyhow::anyhow!("{} at t = {t:.2} s; {left}", e.error)
}

/// Fails, naming the joint furthest from `want`, when it is more than `tolerance_rad` off.
///
/// # Errors
/// The lagging joint, by how much, and how far the tip is from where it should be.
pub fn check_arrival(
    model: &ArmModel,
    want: &Joints,
    measured: &Joints,
    tolerance_rad: f64,
) -> Result<()> {
    let off = want - measured;
    let (j, d) = off
        .iter()
        .map(|d| d.abs())
        .enumerate()
        .fold((0, 0.0), |a, (j, d)| if d > a.1 { (j, d) } else { a });
    if d > tolerance_rad || d.is_nan() {
        let tip = |q: &Joints| forward(model, q).stylus(model).translation.vector;
        bail!(
            "the arm did not arrive: joint {} is {:.3} rad ({:.1} deg) from its target (tolerance {:.3} rad), the tip {:.1} mm from where it should be; check the calibration's speed limits (max_speed), the load and the power",
            j + 1,
            d,
            d.to_degrees(),
            tolerance_rad,
            (tip(want) - tip(measured)).norm() * 1000.0
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrival_names_the_lagging_joint() {
        let m = ArmModel::dtu();
        let want = Joints::new(0.0, 1.5, -0.5, -0.3);
        check_arrival(&m, &want, &want, 0.01).unwrap();
        let lagging = Joints::new(0.0, 1.5, -0.2, -0.3);
        let e = check_arrival(&m, &want, &lagging, 0.01)
            .unwrap_err()
            .to_string();
        assert!(e.contains("joint 3 is 0.300 rad"), "{e}");
        assert!(e.contains("max_speed"), "{e}");
    }

    #[test]
    fn an_alarm_turns_its_servo_off_and_says_so() {
        use crate::tasks::spec::TargetSpec;
        use crate::tasks::target::open_target;
        use arm_hw::sim::Alarm;
        use arm_hw::tables::ax12a;
        for (action, servo_off) in [(AlarmAction::ServoOff, true), (AlarmAction::Hold, false)] {
            let m = ArmModel::dtu();
            let mut target = open_target(&m, &TargetSpec::default()).unwrap();
            let sim = target.sim().unwrap();
            // Firmware that keeps the torque on after an overload (shutdown bits cleared).
            sim.servo_mut(2).unwrap().set(&ax12a::SHUTDOWN, 0);
            let at = sim.time() + 0.2;
            sim.schedule_alarm(2, at, Alarm::Overload);
            let mut d = Driver::new(target.as_mut(), None, 0, false).unwrap();
            d.on_alarm = action;
            let q = d.q;
            let e = d.hold(&q, 1.0).unwrap_err().to_string();
            assert!(e.contains("joint 2") && e.contains("overload"), "{e}");
            assert_eq!(e.contains("joint 2's torque is now off"), servo_off, "{e}");
            let sim = target.sim().unwrap();
            for s in sim.servos() {
                let on = s.get(&ax12a::TORQUE_ENABLE) != 0;
                assert_eq!(on, !(servo_off && s.id() == 2), "servo {}: {e}", s.id());
            }
        }
    }
}
