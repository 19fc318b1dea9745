//! `replay`: run a taught episode (or any recording's measured path) on the arm again.
//! The taught samples are smoothed (averaged over windows of `knot_s`, then a C2 cubic
//! spline through the averages, at rest at both ends: encoder steps and a shaking hand
//! give no jerk), checked against the joint limits, the calibration's speed limits and
//! the table (nothing trusted from the recording), the arm goes to the path's start, and
//! the session's follower runs it, recorded and live like every task. The figure: how far
//! the measured tip stayed from the taught tip, mm.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use arm_core::trajectory::{CubicSpline, JointState, SplineEnds};
use arm_core::{ArmModel, Joints, forward};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::record::read::interpolate;
use crate::session::{Session, Task};
use crate::tasks::spec::{CONTROL_RATE_HZ, Tracking};

/// The most spline knots a replay uses (at the default 0.1 s, a path of 400 s).
const MAX_KNOTS: usize = 4096;

/// The replay task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayTask {
    /// The recording (`teach --out`, or any `--record` file).
    pub recording: PathBuf,
    /// Which of its episodes, from 0.
    pub episode: usize,
    /// Replay speed: 1 as taught, 0.5 half as fast.
    pub speed: f64,
    /// The smoothing window and the spline's knot spacing, s of taught time.
    pub knot_s: f64,
    /// Lead and sag correction of the follower.
    pub tracking: Tracking,
}

impl Default for ReplayTask {
    fn default() -> Self {
        ReplayTask {
            recording: PathBuf::new(),
            episode: 0,
            speed: 1.0,
            knot_s: 0.1,
            tracking: Tracking::default(),
        }
    }
}

/// What [`ReplayTask`]'s `validate` plans.
#[derive(Debug, Clone)]
pub struct ReplayPlan {
    /// The episode's task text.
    pub task: String,
    /// The taught angles, `(ns from the episode's start, q)`.
    pub taught: Vec<(u64, Joints)>,
    /// The smoothed path at the control rate, `(s from its start, state)`.
    pub path: Vec<(f64, JointState)>,
    /// Knots of the spline.
    pub knots: usize,
}

/// What the replay did.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub recording: String,
    /// The episode replayed and its task text.
    pub episode: usize,
    /// Its task text.
    pub task: String,
    /// Samples of the taught episode.
    pub taught_samples: usize,
    /// Length of the taught episode, s.
    pub taught_seconds: f64,
    /// Length of the replay, s.
    pub replay_seconds: f64,
    /// The replay speed.
    pub speed: f64,
    /// Knots of the smoothing spline.
    pub knots: usize,
    /// Largest distance of the smoothed path's tip from the taught tip, mm.
    pub smoothing_max_mm: f64,
    /// Largest distance of the measured tip from the taught tip at the same moment of the
    /// path, mm.
    pub max_deviation_mm: f64,
    /// RMS of that distance, mm.
    pub rms_deviation_mm: f64,
    /// Largest distance of the measured tip from the taught tip's path (anywhere on it),
    /// mm.
    pub max_path_deviation_mm: f64,
    /// The recording of the replay.
    pub replay_recording: Option<String>,
}

/// The taught angles at `t` s from the episode's start (linear between samples).
fn taught_at(taught: &[(u64, Joints)], t: f64) -> Joints {
    interpolate(taught, secs_to_ns(t))
}

fn secs_to_ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn ns_to_secs(t: u64) -> f64 {
    t as f64 / 1e9
}

/// Smooth `taught` (`(ns from the episode's start, q)`, sorted, spanning at least two
/// windows): the averages over
/// windows of about `knot_s` centred on evenly spaced knots, the spline through them at
/// rest at both ends, traversed at `speed`, sampled at the control rate.
///
/// # Errors
/// Too short or too long a path, a spline that cannot be made.
pub fn smooth(
    taught: &[(u64, Joints)],
    knot_s: f64,
    speed: f64,
) -> Result<(Vec<(f64, JointState)>, usize)> {
    let (Some(first), Some(last)) = (taught.first(), taught.last()) else {
        bail!("the episode has no samples");
    };
    let span = ns_to_secs(last.0 - first.0);
    if span < 2.0 * knot_s {
        bail!(
            "the episode lasts {span:.2} s, shorter than two smoothing windows of {knot_s} s; teach a longer one or give a smaller knot_s"
        );
    }
    let segments = (span / knot_s).round().max(1.0) as usize;
    if segments + 1 > MAX_KNOTS {
        bail!(
            "the episode needs {} knots at knot_s = {knot_s} s, more than {MAX_KNOTS}; give a larger knot_s or a shorter episode",
            segments + 1
        );
    }
    let step = span / segments as f64;
    let knots: Vec<Joints> = (0..=segments)
        .map(|k| {
            let tk = ns_to_secs(first.0) + k as f64 * step;
            // A triangular window reaching the neighbouring knots.
            let (sum, weight) = taught
                .iter()
                .map(|(t, q)| (q, 1.0 - (ns_to_secs(*t) - tk).abs() / step))
                .filter(|(_, w)| *w > 0.0)
                .fold((Joints::zeros(), 0.0), |(s, ws), (q, w)| {
                    (s + q * w, ws + w)
                });
            if weight > 0.0 {
                sum / weight
            } else {
                taught_at(taught, tk)
            }
        })
        .collect();
    let h = step / speed;
    let spline = Box::new(
        CubicSpline::<MAX_KNOTS>::through(
            &knots,
            h,
            SplineEnds::Clamped {
                start: Joints::zeros(),
                end: Joints::zeros(),
            },
        )
        .context("cannot fit the smoothing spline")?,
    );
    let n = (spline.duration() * CONTROL_RATE_HZ).round() as usize;
    let path = (0..=n)
        .map(|i| {
            let t = i as f64 / CONTROL_RATE_HZ;
            (t, spline.eval(t))
        })
        .collect();
    Ok((path, knots.len()))
}

/// Distance of `p` from the polyline `line`, m.
fn polyline_distance(line: &[Vector3<f64>], p: &Vector3<f64>) -> f64 {
    if let [only] = line {
        return (p - only).norm();
    }
    line.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let u = if d.norm_squared() > 0.0 {
                ((p - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p - (w[0] + d * u)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

impl Task for ReplayTask {
    const NAME: &'static str = "replay";
    type Plan = ReplayPlan;
    type Output = ReplayReport;

    fn validate(&self, model: &ArmModel) -> Result<ReplayPlan> {
        if self.recording.as_os_str().is_empty() {
            bail!("recording: give the recording to replay (arm-cli replay FILE.mcap)");
        }
        if !(self.speed.is_finite() && (0.05..=2.0).contains(&self.speed)) {
            bail!("speed: 0.05 to 2 (1 = as taught), got {}", self.speed);
        }
        if !(self.knot_s.is_finite() && (0.02..=1.0).contains(&self.knot_s)) {
            bail!("knot_s: 0.02 to 1 s, got {}", self.knot_s);
        }
        self.tracking.validate()?;
        let rec = crate::record::read::read_recording(&self.recording)
            .with_context(|| format!("recording: {}", self.recording.display()))?;
        for d in &rec.damage {
            eprintln!(
                "{}: damaged: {d}; replaying what is sound",
                self.recording.display()
            );
        }
        let (ep, states) = rec.episode_states(self.episode).context("episode")?;
        let Some(t0) = states.first().map(|s| s.0) else {
            bail!("episode: episode {} has no joint states", self.episode);
        };
        let taught: Vec<(u64, Joints)> = states.iter().map(|(t, m)| (t - t0, m.position)).collect();
        let (path, knots) = smooth(&taught, self.knot_s, self.speed)?;
        for (t, s) in &path {
            model.check_limits(&s.q).with_context(|| {
                format!("the taught path leaves the joint limits at {t:.2} s of the replay; nothing moved")
            })?;
        }
        Ok(ReplayPlan {
            task: ep.task.clone(),
            taught,
            path,
            knots,
        })
    }

    fn run(&self, plan: ReplayPlan, session: &mut Session) -> Result<ReplayReport> {
        let max = session.max_speeds();
        for (t, s) in &plan.path {
            if let Some(j) = (0..4).find(|&j| s.qd[j].abs() > max[j]) {
                bail!(
                    "the replay moves joint {} at {:.2} rad/s at {t:.2} s, above its limit {:.2} rad/s; give a lower --speed (now {}); nothing moved",
                    j + 1,
                    s.qd[j].abs(),
                    max[j],
                    self.speed
                );
            }
        }
        session.check_table(plan.path.iter().map(|(t, s)| (*t, s.q)), "the taught path")?;
        let Some((_, start)) = plan.path.first() else {
            bail!("the replay has no path");
        };
        session
            .move_to(&start.q)
            .context("cannot move to the taught path's start")?;
        let followed = session.follow_path(&plan.path, &self.tracking)?;
        let model = *session.model();
        let tip = |q: &Joints| forward(&model, q).stylus(&model).translation.vector;
        let taught_tips: Vec<Vector3<f64>> = plan.taught.iter().map(|(_, q)| tip(q)).collect();
        let mut devs = Vec::new();
        let mut path_max: f64 = 0.0;
        for (i, m) in followed.measured.iter().enumerate() {
            let Some(m) = m else { continue };
            let at = i as f64 / CONTROL_RATE_HZ * self.speed;
            let p = tip(&m.position);
            devs.push((p - tip(&taught_at(&plan.taught, at))).norm());
            path_max = path_max.max(polyline_distance(&taught_tips, &p));
        }
        if devs.is_empty() {
            bail!("no cycle of the replay could read the arm");
        }
        let smoothing_max = plan
            .path
            .iter()
            .map(|(t, s)| (tip(&s.q) - tip(&taught_at(&plan.taught, t * self.speed))).norm())
            .fold(0.0, f64::max);
        let mm = 1000.0;
        Ok(ReplayReport {
            recording: self.recording.display().to_string(),
            episode: self.episode,
            task: plan.task,
            taught_samples: plan.taught.len(),
            taught_seconds: plan.taught.last().map_or(0.0, |s| ns_to_secs(s.0)),
            replay_seconds: plan.path.last().map_or(0.0, |s| s.0),
            speed: self.speed,
            knots: plan.knots,
            smoothing_max_mm: smoothing_max * mm,
            max_deviation_mm: devs.iter().copied().fold(0.0, f64::max) * mm,
            rms_deviation_mm: (devs.iter().map(|d| d * d).sum::<f64>() / devs.len() as f64).sqrt()
                * mm,
            max_path_deviation_mm: path_max * mm,
            replay_recording: session.recording_path(),
        })
    }
}

/// Print the report as text.
pub fn print_report(r: &ReplayReport) {
    println!(
        "replayed episode {} of {} ({}): {:.1} s taught, {:.1} s at speed {}",
        r.episode, r.recording, r.task, r.taught_seconds, r.replay_seconds, r.speed
    );
    println!(
        "  smoothing: {} knots, the smoothed tip at most {:.2} mm from the taught one",
        r.knots, r.smoothing_max_mm
    );
    println!(
        "  tip vs taught tip at the same moment: max {:.2} mm, rms {:.2} mm; from the taught path anywhere: max {:.2} mm",
        r.max_deviation_mm, r.rms_deviation_mm, r.max_path_deviation_mm
    );
    if let Some(p) = &r.replay_recording {
        println!("recorded: {p}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{JointSample, Recorder, RunInfo};
    use crate::tasks::spec::{Outputs, TargetSpec};

    /// A clean taught path: rest, a smooth swing, rest (10 s).
    fn clean(t: f64) -> Joints {
        let s = 0.5 - 0.5 * (core::f64::consts::PI * t / 10.0).cos();
        Joints::new(0.6 * s, 1.3 - 0.3 * s, -0.5 * s, -0.4 * s)
    }

    /// AX-12 encoder steps: 300 degrees over 1024 ticks.
    fn quantised(q: Joints) -> Joints {
        let tick = 300f64.to_radians() / 1024.0;
        q.map(|x| (x / tick).round() * tick)
    }

    #[test]
    fn smoothing_takes_the_encoder_steps_out_and_keeps_the_path() {
        let taught: Vec<(u64, Joints)> = (0..=500)
            .map(|i| (i * 20_000_000, quantised(clean(i as f64 / 50.0))))
            .collect();
        let (path, knots) = smooth(&taught, 0.1, 1.0).unwrap();
        assert_eq!(knots, 101);
        // Within a fraction of a tick of the clean path; at rest at both ends.
        let tick = 300f64.to_radians() / 1024.0;
        for (t, s) in &path {
            assert!(
                (s.q - clean(*t)).amax() < 0.5 * tick,
                "at {t}: {}",
                (s.q - clean(*t)).amax()
            );
        }
        assert!(path[0].1.qd.amax() < 1e-9 && path.last().unwrap().1.qd.amax() < 1e-9);
        // The raw samples' second differences jump by a tick per step squared; the smoothed
        // path's acceleration is a small part of that (where the arm barely moves no filter
        // sees below a tick: the knots there are up to half a tick off).
        let peak = 0.6 * (core::f64::consts::PI / 10.0).powi(2) / 2.0;
        let raw_acc = taught
            .windows(3)
            .map(|w| ((w[2].1 - 2.0 * w[1].1 + w[0].1) * 2500.0).amax())
            .fold(0.0, f64::max);
        let acc = path.iter().map(|(_, s)| s.qdd.amax()).fold(0.0, f64::max);
        assert!(
            raw_acc > 10.0 * peak,
            "the raw samples are noisy: {raw_acc}"
        );
        assert!(
            acc < raw_acc / 10.0,
            "the smoothed acceleration {acc} vs the raw samples' {raw_acc}"
        );
        // At half speed the same path takes twice as long.
        let (slow, _) = smooth(&taught, 0.1, 0.5).unwrap();
        assert!((slow.last().unwrap().0 - 20.0).abs() < 0.011);
    }

    #[test]
    fn a_taught_path_through_the_table_is_refused_before_anything_moves() {
        let model = ArmModel::dtu();
        let dir = std::env::temp_dir().join(format!("arm-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("low.mcap");
        let start_ns = 1_000_000_000;
        let mut rec = Recorder::create(&path, &model, &RunInfo::default(), start_ns).unwrap();
        // Down from the upright pose until the stylus is far below the table.
        for i in 0..=200 {
            let s = i as f64 / 200.0;
            let q = Joints::new(0.0, 1.5 - 1.2 * s, -1.2 * s, -0.8 * s);
            let stamp = start_ns + i * 20_000_000;
            rec.record_measured(stamp, &JointSample::still(q)).unwrap();
        }
        rec.finish().unwrap();
        let task = ReplayTask {
            recording: path.clone(),
            ..ReplayTask::default()
        };
        let out = Outputs {
            fast: true,
            record: None,
            force: false,
            plots: None,
            command_line: String::new(),
            live: None,
        };
        let e = crate::session::run_task(&model, &task, &TargetSpec::default(), &out)
            .expect_err("through the table");
        let e = format!("{e:#}");
        assert!(e.contains("table") && e.contains("nothing moved"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
