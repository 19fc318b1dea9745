//! `follow`: leader and follower. One arm (the leader) has its torque off and is moved by
//! hand (a simulated leader by a [`ScriptedHand`]); it is read every cycle and the other
//! arm (the follower, the session's arm) follows it within its own limits: every goal is
//! clamped to the follower's calibration (joint limits, speed limits) and checked against
//! the table before it is sent ([`guard_goal`]); the leader is never trusted.
//!
//! The loop is written here rather than through [`crate::tasks::drive::Driver::follow`]:
//! arm-hw's follower samples and checks a whole trajectory before the first cycle, and a
//! leader's path is only known as it is read.
//!
//! The figures: the latency from the leader's read to the follower's goal written, and how
//! far the follower's measured angles stay from the leader's. The run is one episode of
//! the recording: the leader's angles as `/joint_commands` (the action), the follower's
//! measured state as `/joint_states` (the observation).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use arm_core::{ArmModel, Joints};
use arm_hw::arm::Calibration;
use serde::{Deserialize, Serialize};

use crate::record::JointSample;
use crate::record::read::EpisodeMark;
use crate::session::{Session, Task, check_above_table};
use crate::tasks::hand::ScriptedHand;
use crate::tasks::run_circle::interrupt_flag;
use crate::tasks::spec::TargetSpec;
use crate::tasks::target::open_target;

/// The follower's goal steps are kept under this fraction of its speed limits.
const SPEED_MARGIN: f64 = 0.95;
/// The first part of the run left out of the tracking figure, s (the follower starts at
/// rest where the leader is; the figure is about the following).
pub const SETTLE_S: f64 = 0.2;
/// The follower has fallen behind when a joint is this far from its goal, rad ...
const BEHIND_RAD: f64 = 0.2;
/// ... for this long, s.
const BEHIND_S: f64 = 0.3;
/// A cycle that starts this late on the wall clock stops the run, s.
const LATE_S: f64 = 0.1;
/// Length of the scripted hand's path on a simulated leader, s (repeated for longer runs:
/// it ends where it starts, at rest).
pub const HAND_PATH_S: f64 = 10.0;
/// Failed reads in a row (of either arm) that stop the run.
const MAX_FAILED_READS: u32 = 3;

/// The follow task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowTask {
    /// The leader's serial port; the simulated leader (moved by a scripted hand) when
    /// absent.
    pub leader_port: Option<String>,
    /// The leader's calibration file (TOML); the course arm's when absent.
    pub leader_calibration: Option<std::path::PathBuf>,
    /// Dynamixel protocol of a simulated leader without a calibration: 1 or 2.
    pub leader_protocol: u8,
    /// How long the follower follows, s.
    pub seconds: f64,
    /// Control rate: the leader is read and the follower's goal written this often, Hz.
    pub rate_hz: f64,
    /// What the episode shows (the recording's `/episode` task text).
    pub task_text: String,
}

impl Default for FollowTask {
    fn default() -> Self {
        FollowTask {
            leader_port: None,
            leader_calibration: None,
            leader_protocol: 1,
            seconds: 10.0,
            rate_hz: 100.0,
            task_text: "follow the leader arm".to_owned(),
        }
    }
}

/// What [`FollowTask`]'s `validate` hands to `run`: the leader's arm.
#[derive(Debug, Clone)]
pub struct FollowPlan {
    /// The leader.
    pub leader: TargetSpec,
}

/// Median, 99th percentile and largest of a set of times, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median, ms.
    pub median_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
}

impl Spread {
    /// The spread of `v` (ms); zeros for none.
    #[must_use]
    pub fn of(v: &[f64]) -> Spread {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return Spread {
                median_ms: 0.0,
                p99_ms: 0.0,
                max_ms: 0.0,
            };
        }
        s.sort_by(f64::total_cmp);
        let at = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
        Spread {
            median_ms: at(0.5),
            p99_ms: at(0.99),
            max_ms: s[s.len() - 1],
        }
    }
}

/// What the follow did.
#[derive(Debug, Clone, Serialize)]
pub struct FollowReport {
    /// `simulated` or the leader's port.
    pub leader: String,
    /// `simulated` or the follower's port.
    pub follower: String,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Cycles run (leader read, follower goal written, follower read).
    pub cycles: usize,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Latency from the start of the leader's read to the follower's goal written, ms.
    pub latency: Spread,
    /// What the latency is made of.
    pub latency_basis: String,
    /// The host's share of it (wall clock), ms.
    pub latency_host: Spread,
    /// The simulated buses' share of it (their virtual clocks; 0 on ports), ms.
    pub latency_bus: Spread,
    /// Cycles measured for the tracking figure (after the first [`SETTLE_S`]).
    pub tracking_samples: usize,
    /// Largest |follower measured - leader read| per joint, deg.
    pub tracking_max_deg: [f64; 4],
    /// Rms of the same per joint, deg.
    pub tracking_rms_deg: [f64; 4],
    /// The largest of [`FollowReport::tracking_max_deg`], deg.
    pub tracking_worst_deg: f64,
    /// Cycles whose goal was clamped to the follower's joint or speed limits.
    pub clamped_cycles: usize,
    /// Cycles whose goal was refused (below the table or not finite): the follower held.
    pub refused_cycles: usize,
    /// Reads that failed (and were retried the next cycle).
    pub failed_reads: usize,
    /// The episode's task text.
    pub task_text: String,
    /// The recording, when recorded.
    pub recording: Option<String>,
}

/// What [`guard_goal`] did to a leader's angles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Guarded {
    /// Sent as read.
    Free,
    /// Clamped to the follower's joint or speed limits.
    Clamped,
    /// Refused (below the table, or not finite): the previous goal is held.
    Refused,
}

/// The follower's next goal for the leader's angles `leader` (rad): within `cal`'s joint
/// limits, at most `period` s of its speed limits (times a margin) from `previous` (the
/// last goal sent), and with no part of the arm below `table_z` (m); otherwise
/// `previous` is held.
#[must_use]
pub fn guard_goal(
    model: &ArmModel,
    cal: &Calibration,
    table_z: f64,
    period: f64,
    previous: &Joints,
    leader: &Joints,
) -> (Joints, Guarded) {
    if !leader.iter().all(|v| v.is_finite()) {
        return (*previous, Guarded::Refused);
    }
    let mut kind = Guarded::Free;
    let mut goal = *previous;
    for j in 0..4 {
        let c = cal.joints[j];
        let step = c.max_speed * period * SPEED_MARGIN;
        let within = leader[j].clamp(c.min, c.max);
        let q = within.clamp(previous[j] - step, previous[j] + step);
        if q != leader[j] {
            kind = Guarded::Clamped;
        }
        goal[j] = q.clamp(c.min, c.max);
    }
    if check_above_table(model, [(0.0, goal)], table_z, "the follower's goal").is_err() {
        return (*previous, Guarded::Refused);
    }
    (goal, kind)
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!("{field}: must be between {lo} and {hi}, got {v}");
    }
    Ok(())
}

/// Per joint: largest |d| and rms of the rows of `d`.
fn max_rms(d: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
    let mut max = [0.0; 4];
    let mut rms = [0.0; 4];
    for row in d {
        for j in 0..4 {
            max[j] = f64::max(max[j], row[j].abs());
            rms[j] += row[j] * row[j];
        }
    }
    if !d.is_empty() {
        for r in &mut rms {
            *r = (*r / d.len() as f64).sqrt();
        }
    }
    (max, rms)
}

impl Task for FollowTask {
    const NAME: &'static str = "follow";
    type Plan = FollowPlan;
    type Output = FollowReport;

    fn validate(&self, _model: &ArmModel) -> Result<FollowPlan> {
        in_range("seconds (--seconds)", self.seconds, 0.1, 3600.0)?;
        in_range("rate_hz (--rate)", self.rate_hz, 10.0, 500.0)?;
        if self.task_text.trim().is_empty() || self.task_text.len() > 1000 {
            bail!("task_text (--task-text): must be 1 to 1000 characters");
        }
        let leader = TargetSpec {
            port: self.leader_port.clone(),
            calibration: self.leader_calibration.clone(),
            protocol: self.leader_protocol,
            // The leader is put down where it is; the session rests the follower only.
            rest: false,
            ..TargetSpec::default()
        };
        leader
            .validate()
            .context("leader_protocol (--leader-protocol)")?;
        Ok(FollowPlan { leader })
    }

    fn run(&self, plan: FollowPlan, s: &mut Session) -> Result<FollowReport> {
        let model = *s.model();
        let mut leader = open_target(&model, &plan.leader).context("cannot open the leader arm")?;
        leader
            .set_torque(false)
            .context("cannot turn the leader's torque off")?;
        let q0 = leader
            .read()
            .context("cannot read the leader arm")?
            .position;
        self.follow_leader(s, leader.as_mut(), &q0)
    }
}

impl FollowTask {
    /// Follow `leader` (torque off, read at `q0`; a simulated one is moved by the
    /// scripted hand) with the session's arm for [`FollowTask::seconds`].
    ///
    /// # Errors
    /// The leader's pose below the table, a follower that cannot get there, a leader or
    /// follower that cannot be read three cycles in a row, a follower that falls behind,
    /// a recording that fails, Ctrl-C (the follower holds its position).
    #[allow(
        clippy::too_many_lines,
        reason = "one control loop, read top to bottom"
    )]
    pub fn follow_leader(
        &self,
        s: &mut Session,
        leader: &mut dyn crate::tasks::target::ArmTarget,
        q0: &Joints,
    ) -> Result<FollowReport> {
        let q0 = *q0;
        let model = *s.model();
        let table_z = s.table_z;
        let period = 1.0 / self.rate_hz;
        let leader_sim = leader.sim().is_some();
        let hand = leader_sim.then_some(ScriptedHand {
            start: q0,
            duration: HAND_PATH_S,
        });
        // The follower goes to where the leader is with a planned move (limits, speeds and
        // the table checked) before following.
        let cal = s.drive(false, |d| Ok(d.target.calibration().clone()))?;
        let (start, kind) = guard_goal(&model, &cal, table_z, f64::INFINITY, &q0, &q0);
        if kind == Guarded::Refused {
            bail!("the leader's pose puts the follower below the table; move the leader up");
        }
        if (s.goal()? - start).amax() > 1e-3 {
            s.move_to(&start)
                .context("cannot bring the follower to the leader's pose")?;
        }
        let follower_sim = s.drive(false, |d| Ok(d.target.sim().is_some()))?;
        let n = (self.seconds * self.rate_hz).round() as usize + 1;
        let task_text = self.task_text.clone();
        let stop = interrupt_flag();
        let mut lat = Vec::with_capacity(n);
        let mut lat_host = Vec::with_capacity(n);
        let mut lat_bus = Vec::with_capacity(n);
        let mut diffs: Vec<[f64; 4]> = Vec::with_capacity(n);
        let (mut clamped, mut refused, mut failed) = (0usize, 0usize, 0usize);
        let mut cycles = 0usize;
        s.drive(true, |d| {
            let t_start = d.t;
            let start_ns = d.start_ns;
            let stamp = |t: f64| start_ns + (t.max(0.0) * 1e9).round() as u64;
            let (f0, l0) = (d.target.now(), leader.now());
            let mut goal = d.q;
            let mut fails_in_a_row = 0u32;
            let mut behind_since: Option<f64> = None;
            if let Some(rec) = d.recorder.as_deref_mut() {
                rec.record_episode(
                    stamp(t_start),
                    &EpisodeMark {
                        event: "start".to_owned(),
                        index: 0,
                        task: task_text.clone(),
                    },
                )?;
            }
            // The episode's end is marked however the loop ends (Ctrl-C, an error), so
            // that the recording's marks pair.
            let mut last_t = 0.0;
            let looped = (|| -> Result<()> {
                let mut last_health: Option<f64> = None;
                for k in 0..n {
                    let t = k as f64 * period;
                    last_t = t;
                    if stop.load(std::sync::atomic::Ordering::Relaxed) {
                        d.target.stop();
                        d.t = t_start + t;
                        bail!("stopped by Ctrl-C at t = {t:.2} s; the follower holds its position");
                    }
                    let late = d.pace(t_start + t);
                    if late > LATE_S {
                        d.target.stop();
                        bail!(
                            "the follower fell behind: cycle {k} started {:.0} ms late on the wall clock (the host is too slow for --rate {}); it holds its position",
                            late * 1000.0,
                            self.rate_hz
                        );
                    }
                    // Both buses' clocks advance together (virtual on a simulator).
                    d.target.sleep_until(f0 + t);
                    leader.sleep_until(l0 + t);
                    if let Some(h) = &hand {
                        if let Some(sim) = leader.sim() {
                            sim.move_by_hand(&h.at(t.rem_euclid(HAND_PATH_S)));
                        }
                    }
                    let wall = Instant::now();
                    let lv0 = leader.now();
                    let read = leader.positions();
                    let lv1 = leader.now();
                    let lead = match read {
                        Ok(m) => m,
                        Err(e) => {
                            failed += 1;
                            fails_in_a_row += 1;
                            if fails_in_a_row >= MAX_FAILED_READS {
                                d.target.stop();
                                return Err(e.context(format!(
                                    "cannot read the leader arm ({fails_in_a_row} cycles in a row, at t = {t:.2} s); the follower holds its position"
                                )));
                            }
                            continue;
                        }
                    };
                    let (g, kind) = guard_goal(&model, &cal, table_z, period, &goal, &lead);
                    match kind {
                        Guarded::Free => {}
                        Guarded::Clamped => clamped += 1,
                        Guarded::Refused => refused += 1,
                    }
                    let fv0 = d.target.now();
                    if let Err(e) = d.target.command(&g) {
                        d.target.stop();
                        return Err(e.context(format!(
                            "at t = {t:.2} s; the follower holds its position"
                        )));
                    }
                    let fv1 = d.target.now();
                    let host = wall.elapsed().as_secs_f64();
                    let bus = if leader_sim { lv1 - lv0 } else { 0.0 }
                        + if follower_sim { fv1 - fv0 } else { 0.0 };
                    lat.push((host + bus) * 1000.0);
                    lat_host.push(host * 1000.0);
                    lat_bus.push(bus * 1000.0);
                    goal = g;
                    d.q = g;
                    cycles = k + 1;
                    let measured = match d.target.read() {
                        Ok(m) => m,
                        Err(e) => {
                            failed += 1;
                            fails_in_a_row += 1;
                            if fails_in_a_row >= MAX_FAILED_READS {
                                d.target.stop();
                                return Err(e.context(format!(
                                    "cannot read the follower arm ({fails_in_a_row} cycles in a row, at t = {t:.2} s); it holds its position"
                                )));
                            }
                            continue;
                        }
                    };
                    fails_in_a_row = 0;
                    let off = (measured.position - g).amax();
                    if off > BEHIND_RAD {
                        let since = *behind_since.get_or_insert(t);
                        if t - since >= BEHIND_S {
                            d.target.stop();
                            bail!(
                                "the follower fell behind: a joint stayed {:.1} deg or more from its goal for {:.1} s (at t = {t:.2} s); check its power, load and speed limits (max_speed); it holds its position",
                                BEHIND_RAD.to_degrees(),
                                BEHIND_S
                            );
                        }
                    } else {
                        behind_since = None;
                    }
                    if t >= SETTLE_S {
                        let dq = measured.position - lead;
                        diffs.push(core::array::from_fn(|j| dq[j].to_degrees()));
                    }
                    if let Some(rec) = d.recorder.as_deref_mut() {
                        let at = stamp(t_start + t);
                        let action = JointSample::still(lead);
                        rec.record_cycle(at, &action, &measured)
                            .context("the recording failed")?;
                        if last_health.is_none_or(|l| t - l >= crate::tasks::drive::HEALTH_PERIOD_S) {
                            rec.record_health(at, &d.target.health())
                                .context("the recording failed")?;
                            last_health = Some(t);
                        }
                    }
                }
                Ok(())
            })();
            d.t = t_start + last_t;
            if let Some(rec) = d.recorder.as_deref_mut() {
                let marked = rec.record_episode(
                    stamp(d.t),
                    &EpisodeMark {
                        event: "end".to_owned(),
                        index: 0,
                        task: task_text.clone(),
                    },
                );
                looped?;
                marked?;
                return Ok(());
            }
            looped
        })?;
        let (max, rms) = max_rms(&diffs);
        let basis = match (leader_sim, follower_sim) {
            (true, true) => {
                "the host's computation (wall clock) plus the simulated buses' time (the leader's read and the follower's goal write on their virtual clocks at 1 Mbps)"
            }
            (false, false) => "the wall clock (both arms on ports)",
            _ => "the wall clock plus the simulated arm's bus time (its virtual clock)",
        };
        Ok(FollowReport {
            leader: leader.name(),
            follower: s.target_name(),
            rate_hz: self.rate_hz,
            cycles,
            duration_s: n.saturating_sub(1) as f64 * period,
            latency: Spread::of(&lat),
            latency_basis: basis.to_owned(),
            latency_host: Spread::of(&lat_host),
            latency_bus: Spread::of(&lat_bus),
            tracking_samples: diffs.len(),
            tracking_max_deg: max,
            tracking_rms_deg: rms,
            tracking_worst_deg: max.iter().copied().fold(0.0, f64::max),
            clamped_cycles: clamped,
            refused_cycles: refused,
            failed_reads: failed,
            task_text: self.task_text.clone(),
            recording: s.recording_path(),
        })
    }
}

/// Print a follow report as text.
pub fn print_report(r: &FollowReport) {
    println!(
        "follow: {} cycles at {:.0} Hz ({:.1} s), leader {}, follower {}",
        r.cycles, r.rate_hz, r.duration_s, r.leader, r.follower
    );
    println!(
        "  latency, leader read to follower goal written: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        r.latency.median_ms, r.latency.p99_ms, r.latency.max_ms
    );
    println!(
        "    ({}: host median {:.3} ms, bus median {:.3} ms)",
        r.latency_basis, r.latency_host.median_ms, r.latency_bus.median_ms
    );
    let deg = |v: &[f64; 4]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "  follower - leader after the first {SETTLE_S} s ({} samples), deg per joint: max {} , rms {}",
        r.tracking_samples,
        deg(&r.tracking_max_deg),
        deg(&r.tracking_rms_deg)
    );
    println!(
        "  goals clamped to the follower's limits: {}, refused (table): {}, failed reads: {}",
        r.clamped_cycles, r.refused_cycles, r.failed_reads
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_hw::Protocol;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    #[test]
    fn a_wild_leader_never_takes_the_follower_outside_its_limits_or_below_the_table() {
        let model = ArmModel::dtu();
        let cal = Calibration::course(Protocol::V1);
        let table_z = 0.0;
        let period = 0.01;
        let mut rng = StdRng::seed_from_u64(7);
        let mut goal = cal.rest_pose();
        let (mut clamped, mut refused) = (0, 0);
        for k in 0..5000 {
            // A leader anywhere, far outside the limits, jumping, now and then NaN;
            // every fifth stretch pulls straight down through the table.
            let leader = if k % 997 == 0 {
                Joints::new(f64::NAN, 0.0, 0.0, 0.0)
            } else if (k / 200) % 5 == 4 {
                Joints::new(0.0, -0.3, 0.5, 1.2)
            } else {
                Joints::from_fn(|_, _| rng.random_range(-4.0..4.0))
            };
            let (g, kind) = guard_goal(&model, &cal, table_z, period, &goal, &leader);
            match kind {
                Guarded::Clamped => clamped += 1,
                Guarded::Refused => refused += 1,
                Guarded::Free => {}
            }
            cal.check(&g, None).unwrap();
            check_above_table(&model, [(0.0, g)], table_z, "goal").unwrap();
            for j in 0..4 {
                let step = (g[j] - goal[j]).abs();
                let max = cal.joints[j].max_speed * period;
                assert!(
                    step <= max + 1e-12,
                    "cycle {k} joint {j}: {step} rad in {period} s"
                );
            }
            goal = g;
        }
        // The test exercised both guards.
        assert!(clamped > 1000 && refused > 0, "{clamped} {refused}");
    }

    #[test]
    fn a_leader_within_the_limits_is_followed_as_read() {
        let model = ArmModel::dtu();
        let cal = Calibration::course(Protocol::V1);
        let from = cal.rest_pose();
        let to = from + Joints::new(0.001, -0.001, 0.001, 0.0);
        let (g, kind) = guard_goal(&model, &cal, 0.0, 0.01, &from, &to);
        assert_eq!((g, kind), (to, Guarded::Free));
    }

    #[test]
    fn a_leader_that_stops_answering_ends_the_run_with_an_error_the_follower_holding() {
        use crate::tasks::spec::Outputs;
        let model = ArmModel::dtu();
        let out = Outputs {
            fast: true,
            ..Outputs::default()
        };
        let spec = TargetSpec::default();
        let mut s = Session::open(&model, &spec, &out, "follow", String::new()).unwrap();
        let mut leader = open_target(&model, &spec).unwrap();
        leader.set_torque(false).unwrap();
        let q0 = leader.read().unwrap().position;
        // From now on the leader's servos never answer.
        leader.sim().unwrap().set_faults(arm_hw::sim::Faults {
            missing_reply: 1.0,
            ..arm_hw::sim::Faults::default()
        });
        let task = FollowTask::default();
        let t0 = Instant::now();
        let e = task
            .follow_leader(&mut s, leader.as_mut(), &q0)
            .unwrap_err();
        let e = format!("{e:#}");
        assert!(
            e.contains("cannot read the leader arm (3 cycles in a row"),
            "{e}"
        );
        assert!(e.contains("the follower holds"), "{e}");
        assert!(t0.elapsed().as_secs() < 30, "it took {:?}", t0.elapsed());
        // The follower was not sent anywhere: it holds where it started.
        let here = s.read().unwrap().position;
        assert!((here - q0).amax() < 0.01, "{here:?} vs {q0:?}");
        s.end::<()>(Ok(())).unwrap();
    }

    #[test]
    fn the_spread_is_median_p99_and_max() {
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        let s = Spread::of(&v);
        assert_eq!((s.median_ms, s.p99_ms, s.max_ms), (100.0, 198.0, 200.0));
    }
}
