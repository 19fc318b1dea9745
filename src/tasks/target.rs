//! Where a task runs: the simulated arm (default, arm-hw's in-process servo bus on a
//! virtual clock) or a real one on a serial port.

use std::ops::ControlFlow;

use anyhow::{Context, Result, bail};
use arm_core::dynamics::AX12A_STALL_TORQUE;
use arm_core::{ArmModel, Joints};
use arm_hw::Protocol;
use arm_hw::arm::{
    Arm, ArmState, Calibration, CycleInfo, FollowError, FollowOptions, FollowReport, OnAlarm,
    OnError, Released,
};
use arm_hw::health::ServoReading;
use arm_hw::sim::{ServoBus, SimTransport};
use arm_hw::transport::{SerialTransport, Transport};

use crate::record::JointSample;
use crate::tasks::spec::TargetSpec;

/// A measured state as a joint sample: angles, rates, and torques from the servos' loads
/// (fractions of the stall torque, the plan's [`AX12A_STALL_TORQUE`]).
#[must_use]
pub fn joint_sample(s: &ArmState) -> JointSample {
    JointSample {
        position: s.q,
        velocity: s.qd,
        effort: s.load * AX12A_STALL_TORQUE,
    }
}

/// An arm a task can drive.
pub trait ArmTarget {
    /// `simulated` or the port.
    fn name(&self) -> String;
    /// The calibration in use.
    fn calibration(&self) -> &Calibration;
    /// The calibration in use, as text for the recording's metadata.
    fn calibration_text(&self) -> String {
        self.calibration()
            .to_toml()
            .unwrap_or_else(|e| format!("# calibration not serialisable: {e}"))
    }
    /// Move smoothly to `q` (rad) within `duration` seconds.
    fn go_to(&mut self, q: &Joints, duration: f64) -> Result<()>;
    /// Follow a trajectory ([`Arm::follow_with`]); the arm is stopped as the options say
    /// on an error, a stop request or a `Break` from `on_cycle`.
    fn follow(
        &mut self,
        trajectory: &mut dyn FnMut(f64) -> Joints,
        opts: &FollowOptions,
        on_cycle: &mut dyn FnMut(&CycleInfo) -> ControlFlow<()>,
    ) -> Result<FollowReport, FollowError>;
    /// Read the arm's present state without commanding anything.
    fn read(&mut self) -> Result<JointSample>;
    /// Read the joint angles alone (rad), the quickest read.
    fn positions(&mut self) -> Result<Joints>;
    /// Send one goal (rad) to every joint, checked against the calibration's limits
    /// ([`Arm::command`]); for a loop that computes its goals as it goes.
    fn command(&mut self, q: &Joints) -> Result<()>;
    /// The bus's clock, s: virtual on the simulator, the wall clock on a port.
    fn now(&self) -> f64;
    /// Wait until the bus's clock reads `t` s (the simulator's clock advances at once;
    /// a port sleeps).
    fn sleep_until(&mut self, t: f64);
    /// The simulator behind a simulated arm (`None` for a real one).
    fn sim(&mut self) -> Option<&mut ServoBus>;
    /// Put the simulated arm at `q` instantly (an error on a real arm).
    fn place(&mut self, q: &Joints) -> Result<()>;
    /// Stop safely after an error outside a motion: hold the present position.
    fn stop(&mut self);
    /// Turn every joint's torque off (limp: moved by hand), or on holding where the arm
    /// is (its goal written first, so that nothing jumps).
    fn set_torque(&mut self, on: bool) -> Result<()>;
    /// Let `seconds` pass on the arm's clock (the simulator's virtual one, or the wall's).
    fn wait(&mut self, seconds: f64) -> Result<()>;
    /// The health watch's last reading of each joint's servo.
    fn health(&self) -> [Option<ServoReading>; 4];
    /// End the run ([`Arm::release`]): to the rest pose and torque off (`rest`), or hold;
    /// after a health fault no move, limp or holding as `on_alarm` says.
    fn release(&mut self, rest: bool, on_alarm: OnAlarm) -> Result<Released>;
}

/// A transport that may be the simulator.
trait MaybeSim: Transport {
    fn sim(&mut self) -> Option<&mut ServoBus>;
}

impl MaybeSim for SimTransport {
    fn sim(&mut self) -> Option<&mut ServoBus> {
        Some(SimTransport::sim(self))
    }
}

impl MaybeSim for SerialTransport {
    fn sim(&mut self) -> Option<&mut ServoBus> {
        None
    }
}

struct HwTarget<T: Transport> {
    arm: Arm<T>,
    name: String,
}

impl<T: MaybeSim> ArmTarget for HwTarget<T> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn calibration(&self) -> &Calibration {
        self.arm.calibration()
    }

    fn go_to(&mut self, q: &Joints, duration: f64) -> Result<()> {
        let here = self.arm.positions().context("cannot read the arm")?;
        if (here - q).amax() < 1e-3 {
            return Ok(());
        }
        self.arm
            .move_to(q, duration, None)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(())
    }

    fn follow(
        &mut self,
        trajectory: &mut dyn FnMut(f64) -> Joints,
        opts: &FollowOptions,
        on_cycle: &mut dyn FnMut(&CycleInfo) -> ControlFlow<()>,
    ) -> Result<FollowReport, FollowError> {
        self.arm.follow_with(trajectory, opts, on_cycle)
    }

    fn read(&mut self) -> Result<JointSample> {
        let s = self.arm.state().context("cannot read the arm's state")?;
        Ok(joint_sample(&s))
    }

    fn positions(&mut self) -> Result<Joints> {
        self.arm
            .positions()
            .map_err(|e| anyhow::anyhow!("cannot read the arm's positions: {e}"))
    }

    fn command(&mut self, q: &Joints) -> Result<()> {
        self.arm
            .command(q)
            .map_err(|e| anyhow::anyhow!("cannot send the goal: {e}"))
    }

    fn now(&self) -> f64 {
        self.arm.now()
    }

    fn sleep_until(&mut self, t: f64) {
        if t.is_finite() && t >= 0.0 {
            self.arm
                .bus_mut()
                .transport_mut()
                .sleep_until(std::time::Duration::from_secs_f64(t));
        }
    }

    fn sim(&mut self) -> Option<&mut ServoBus> {
        self.arm.bus_mut().transport_mut().sim()
    }

    fn place(&mut self, q: &Joints) -> Result<()> {
        self.arm
            .calibration()
            .check(q, None)
            .context("--from is outside the limits")?;
        let Some(sim) = self.sim() else {
            bail!("--from only applies to the simulated arm; a real arm starts where it is");
        };
        sim.place(q);
        // Goals follow the placement, so the arm holds there.
        self.arm.command(q).context("cannot hold the placed pose")?;
        Ok(())
    }

    fn stop(&mut self) {
        self.arm.safe_stop(OnError::Hold);
    }

    fn set_torque(&mut self, on: bool) -> Result<()> {
        if on {
            // Goal = present first (clamped into the limits), so that nothing jumps.
            self.arm.torque_on().context("cannot turn the torque on")
        } else {
            self.arm.torque_off().context("cannot turn the torque off")
        }
    }

    fn wait(&mut self, seconds: f64) -> Result<()> {
        self.arm
            .wait(seconds)
            .context("cannot wait on the arm's clock")
    }

    fn health(&self) -> [Option<ServoReading>; 4] {
        self.arm.health().readings()
    }

    fn release(&mut self, rest: bool, on_alarm: OnAlarm) -> Result<Released> {
        self.arm.release(rest, on_alarm).map_err(|e| {
            anyhow::anyhow!("{e}; the arm did not reach its rest pose and holds, torque on")
        })
    }
}

/// End a run on `target`: unless `spec.rest` is off, Ctrl-C stopped the run or a health
/// fault is latched, the arm goes gently to its rest pose ([`Calibration::rest_pose`]) and
/// its torque goes off; after a fault it goes limp at once ([`AlarmAction::ServoOff`]) or
/// holds, without moving. The way to the rest pose is checked against the table first; if
/// it would touch it the arm holds where it is. Returns what the arm was left in.
///
/// # Errors
/// The rest move failed (the arm holds, torque on).
pub fn end_run(
    model: &ArmModel,
    target: &mut dyn ArmTarget,
    spec: &TargetSpec,
    on_alarm: crate::tasks::spec::AlarmAction,
) -> Result<Released> {
    use crate::tasks::spec::AlarmAction;
    let on_alarm = match on_alarm {
        AlarmAction::ServoOff => OnAlarm::ServoOff,
        AlarmAction::Hold => OnAlarm::AsOnError,
    };
    let interrupted =
        crate::tasks::run_circle::interrupt_flag().load(std::sync::atomic::Ordering::Relaxed);
    let faulted = target.health().iter().flatten().any(|r| r.fault);
    let mut rest = spec.rest && !interrupted;
    if rest && !faulted {
        if let Ok(here) = target.read().map(|s| s.position) {
            let to = target.calibration().rest_pose();
            // The same straight joint-space path Arm::rest follows, checked for the table.
            if let Err(e) = crate::tasks::motion::plan_joint_move(model, &here, &to, 1.0, 0.0) {
                eprintln!(
                    "warning: not going to the rest pose ({e:#}); the arm holds where it is, torque on"
                );
                rest = false;
            }
        }
    }
    target.release(rest, on_alarm)
}

fn calibration(spec: &TargetSpec) -> Result<Calibration> {
    spec.validate()?;
    let protocol = if spec.protocol == 2 {
        Protocol::V2
    } else {
        Protocol::V1
    };
    match &spec.calibration {
        Some(p) => Calibration::load(p)
            .with_context(|| format!("cannot use the calibration {}", p.display())),
        None => Ok(Calibration::course(protocol)),
    }
}

/// The servos' EEPROM against the profile: with `write`, the cells that differ are
/// written (the user's consent: `--write-eeprom`) and said so; without, each difference is
/// a warning that says how to write it. A real servo's EEPROM wears, so nothing is ever
/// written that already holds the value.
fn eeprom<T: Transport>(arm: &mut Arm<T>, write: bool) -> Result<()> {
    if !write {
        crate::cmd::setup::warn_eeprom_differences(arm);
        return Ok(());
    }
    let cal = arm.calibration().clone();
    let diffs = arm_hw::setup::eeprom_differences(arm.bus_mut(), &cal)
        .context("cannot compare the servos' EEPROM with the profile")?;
    for (j, c) in &diffs {
        let jc = cal.joints[*j];
        arm_hw::setup::apply(arm.bus_mut(), jc.model, jc.id, c).with_context(|| {
            format!(
                "joint {}: cannot write {} to EEPROM",
                j + 1,
                c.register.name
            )
        })?;
        eprintln!(
            "joint {}: wrote EEPROM {} = {} (was {})",
            j + 1,
            c.register.name,
            c.to,
            c.from
        );
    }
    Ok(())
}

/// What can be checked of the arm `spec` names before anything is planned or printed:
/// its calibration file reads, and its port exists (the real opening comes later, with
/// the run).
///
/// # Errors
/// A calibration that cannot be used; a port that does not exist.
pub fn preflight(spec: &TargetSpec) -> Result<()> {
    calibration(spec)?;
    if let Some(port) = &spec.port {
        if !std::path::Path::new(port).exists() {
            anyhow::bail!(
                "cannot open the arm on {port}: no such device; check the path (ls /dev/ttyUSB* /dev/ttyACM*) and the cable, or leave out --port for the simulated arm"
            );
        }
    }
    Ok(())
}

/// Open the arm `spec` names and turn its torque on (holding where it is).
///
/// # Errors
/// A bad calibration or protocol; a port that cannot be opened; a servo that does not
/// answer.
pub fn open_target(_model: &ArmModel, spec: &TargetSpec) -> Result<Box<dyn ArmTarget>> {
    let cal = calibration(spec)?;
    match &spec.port {
        Some(port) => {
            let mut arm = Arm::open(&cal, Some(port)).with_context(|| {
                format!("cannot open the arm on {port}; check the cable, power and --calibration")
            })?;
            eeprom(&mut arm, spec.write_eeprom)?;
            arm.torque_on().context("cannot turn the torque on")?;
            Ok(Box::new(HwTarget {
                arm,
                name: port.clone(),
            }))
        }
        None => {
            let t = spec.habits.transport(
                cal.protocol,
                arm_hw::sim::ServoBus::course_arm(cal.protocol),
                1_000_000,
            )?;
            let bus = arm_hw::Bus::new(t, cal.protocol);
            let mut arm = Arm::new(bus, cal).context("cannot start the simulated arm")?;
            if spec.write_eeprom {
                eeprom(&mut arm, true)?;
            }
            arm.torque_on()
                .context("cannot turn the simulated arm's torque on")?;
            Ok(Box::new(HwTarget {
                arm,
                name: "simulated".to_owned(),
            }))
        }
    }
}

/// The simulated servos' habits (`arm-cli sim serve --help` says what each one does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimHabits {
    /// Factory-fresh servos instead of the set-up arm: this many, all ID 1.
    pub factory_fresh: Option<u8>,
    /// Only servo K (1-based, in bus order) plugged in.
    pub plug: Option<u8>,
    /// The USB adapter's latency timer, ms (0 = none).
    pub latency_timer_ms: f64,
    /// How the servos move.
    pub motion: arm_hw::sim::Motion,
    /// Supply voltage, V.
    pub supply_v: f64,
    /// Source resistance of the supply, ohm.
    pub supply_ohms: f64,
    /// A heating fault: servo ID and its warming, deg C per second.
    pub heat: Option<(u8, f64)>,
}

impl Default for SimHabits {
    fn default() -> Self {
        SimHabits {
            factory_fresh: None,
            plug: None,
            latency_timer_ms: 0.0,
            motion: arm_hw::sim::Motion::Ideal,
            supply_v: 12.0,
            supply_ohms: 0.0,
            heat: None,
        }
    }
}

impl SimHabits {
    /// Build the simulated bus: factory-fresh servos, or `arm` (the set-up arm) with the
    /// habits applied.
    ///
    /// # Errors
    /// Out-of-range values, a servo that is not on the bus.
    pub fn bus(
        &self,
        protocol: arm_hw::Protocol,
        arm: arm_hw::sim::ServoBus,
    ) -> Result<arm_hw::sim::ServoBus> {
        use arm_hw::sim::{ServoBus, Supply};
        let model = match protocol {
            arm_hw::Protocol::V1 => arm_hw::tables::Model::Ax12a,
            arm_hw::Protocol::V2 => arm_hw::tables::Model::Xl430W250,
        };
        let mut bus = match self.factory_fresh {
            Some(n) => ServoBus::factory_fresh(model, usize::from(n)),
            None => arm,
        };
        if let Some(k) = self.plug {
            if k == 0 || usize::from(k) > bus.servos().len() {
                bail!("--plug {k}: the bus has only {} servos", bus.servos().len());
            }
            bus.plug_only(Some(usize::from(k) - 1));
        }
        bus.set_motion(self.motion);
        let (v, ohms) = (self.supply_v, self.supply_ohms);
        if !(v.is_finite() && (0.0..=30.0).contains(&v)) {
            bail!("--supply-v must be 0..=30 V, not {v}");
        }
        if !(ohms.is_finite() && (0.0..=100.0).contains(&ohms)) {
            bail!("--supply-ohms must be 0..=100 ohm, not {ohms}");
        }
        bus.set_supply(Supply { volts: v, ohms });
        let lt = self.latency_timer_ms;
        if !(lt.is_finite() && (0.0..=255.0).contains(&lt)) {
            bail!("--latency-timer-ms must be 0..=255 (the FTDI range), not {lt}");
        }
        if let Some((id, rate)) = self.heat {
            if !(rate.is_finite() && rate > 0.0) {
                bail!("--heat-rate must be > 0 deg C per second");
            }
            if !bus.heat(id, rate) {
                bail!("--heat-servo {id}: no servo with that ID on the simulated bus");
            }
        }
        Ok(bus)
    }

    /// The bus in-process, behind a transport at `baud`, with the latency timer.
    ///
    /// # Errors
    /// As [`SimHabits::bus`].
    pub fn transport(
        &self,
        protocol: arm_hw::Protocol,
        arm: arm_hw::sim::ServoBus,
        baud: u32,
    ) -> Result<arm_hw::sim::SimTransport> {
        let mut t = arm_hw::sim::SimTransport::new(self.bus(protocol, arm)?, baud);
        t.set_latency_timer_ms(self.latency_timer_ms);
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::spec::AlarmAction;
    use arm_hw::tables::ax12a;

    /// Each servo's torque and its position as a joint angle by the course arm's mapping
    /// (512 at q_centre, 300/1023 deg a tick).
    fn servos(target: &mut dyn ArmTarget) -> (Vec<bool>, Vec<f64>) {
        let q_centre = [0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0];
        let sim = target.sim().expect("simulated");
        let s = sim.servos();
        let on = s
            .iter()
            .map(|s| s.get(&ax12a::TORQUE_ENABLE) != 0)
            .collect();
        let q = (0..4)
            .map(|j| {
                q_centre[j] + (s[j].position_ticks() - 512.0) * (300.0f64 / 1023.0).to_radians()
            })
            .collect();
        (on, q)
    }

    #[test]
    fn a_run_ends_at_the_rest_pose_unless_told_or_faulted() {
        let m = ArmModel::dtu();
        let spec = TargetSpec::default();
        let mut target = open_target(&m, &spec).unwrap();
        target
            .go_to(&Joints::new(0.4, 1.3, -0.9, 0.2), 2.0)
            .unwrap();
        let r = end_run(&m, target.as_mut(), &spec, AlarmAction::ServoOff).unwrap();
        assert_eq!(r, Released::Rested);
        let rest = target.calibration().rest_pose();
        let (on, q) = servos(target.as_mut());
        assert_eq!(on, [false; 4]);
        for j in 0..4 {
            assert!((q[j] - rest[j]).abs() < 0.03, "joint {}: {q:?}", j + 1);
        }
        // --no-rest: it holds where it is.
        let no_rest = TargetSpec {
            rest: false,
            ..TargetSpec::default()
        };
        let mut target = open_target(&m, &no_rest).unwrap();
        let r = end_run(&m, target.as_mut(), &no_rest, AlarmAction::ServoOff).unwrap();
        assert_eq!(r, Released::Held);
        assert_eq!(servos(target.as_mut()).0, [true; 4]);
    }

    #[test]
    fn a_health_fault_ends_the_run_limp_or_holding_without_a_move() {
        let m = ArmModel::dtu();
        let spec = TargetSpec::default();
        for (action, want) in [
            (AlarmAction::ServoOff, Released::Limp),
            (AlarmAction::Hold, Released::Held),
        ] {
            let mut target = open_target(&m, &spec).unwrap();
            let sim = target.sim().unwrap();
            sim.heat(3, 40.0);
            sim.servo_mut(3).unwrap().set(&ax12a::SHUTDOWN, 0);
            let mut d = crate::tasks::drive::Driver::new(target.as_mut(), None, 0, false).unwrap();
            d.on_alarm = action;
            let q = d.q;
            let e = d.hold(&q, 5.0).unwrap_err().to_string();
            assert!(e.contains("joint 3"), "{e}");
            let goals = target.sim().unwrap().stats().goal_writes;
            let (_, before) = servos(target.as_mut());
            let r = end_run(&m, target.as_mut(), &spec, action).unwrap();
            assert_eq!(r, want, "{action:?}");
            assert_eq!(
                target.sim().unwrap().stats().goal_writes,
                goals,
                "{action:?}: a goal was sent"
            );
            let (on, after) = servos(target.as_mut());
            assert_eq!(on, [want == Released::Held; 4], "{action:?}");
            assert!((after[2] - before[2]).abs() < 0.01, "{action:?}: {after:?}");
        }
    }
}
