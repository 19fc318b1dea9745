//! `trace`: follow a line drawn on the table with the stylus. The camera looks down on
//! the table, the line's centreline is found in the image ([`arm_vision::marks::find_line`]),
//! mapped to the table with the camera pose, and traced at a constant tip speed touching
//! the table. The figure: how far the measured tip stayed from the drawn line, mm.

use anyhow::{Context, Result, bail};
use arm_core::ik::{TipTarget, ik_closest};
use arm_core::trajectory::JointState;
use arm_core::{ArmModel, Joints, Pose, forward};
use arm_vision::Intrinsics;
use arm_vision::camera::{pixels_to_plane, world_to_pixels};
use arm_vision::marks::{Mark, find_line, polyline_distance};
use nalgebra::{Point2, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::session::{Session, TableView, Task, table_view};
use crate::tasks::spec::{CONTROL_RATE_HZ, Tracking};

/// Distance of the approach point above the line's ends, back along the stylus, m (the
/// kit's touch approach).
const APPROACH_M: f64 = 0.030;
/// Time of the tip's speed ramps at the start and end of the trace, s (a cosine ramp: the
/// joints start and stop without a jump in velocity).
const RAMP_S: f64 = 0.5;

/// The trace task (SI units where a name carries none; `_mm`, `_mm_s` say otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraceTask {
    /// Seed of the drawn line (its shape) and the rendering noise.
    pub seed: u64,
    /// Pen width, mm.
    pub pen_mm: f64,
    /// Length of the drawn line, mm.
    pub length_mm: f64,
    /// Tip speed along the line, mm/s.
    pub speed_mm_s: f64,
    /// The table point the camera looks down on, x y mm.
    pub view_mm: [f64; 2],
    /// Camera height above the table, mm (lower ones are tried when out of reach).
    pub camera_height_mm: f64,
    /// Table height, m.
    pub table_z: f64,
    /// Lead and sag correction of the trace.
    pub tracking: Tracking,
    /// An explicit line (x y mm vertices) instead of a random one.
    pub line_mm: Option<Vec<[f64; 2]>>,
}

impl Default for TraceTask {
    fn default() -> Self {
        TraceTask {
            seed: 1,
            pen_mm: 1.5,
            length_mm: 80.0,
            speed_mm_s: 20.0,
            view_mm: [145.0, 0.0],
            camera_height_mm: 150.0,
            table_z: 0.0,
            tracking: Tracking::default(),
            line_mm: None,
        }
    }
}

/// What [`TraceTask`]'s `validate` plans: the view and the drawn line.
#[derive(Debug, Clone)]
pub struct TracePlan {
    /// The configuration the camera looks from.
    pub view: Joints,
    /// The camera's pose there.
    pub camera: Pose,
    /// The drawn line's centreline, m.
    pub line: Vec<[f64; 2]>,
}

/// What the trace did.
#[derive(Debug, Clone, Serialize)]
pub struct TraceReport {
    /// The scene's seed.
    pub seed: u64,
    /// `simulated` or the port.
    pub target: String,
    /// The drawn line's length, mm.
    pub line_length_mm: f64,
    /// Points of the centreline found in the image.
    pub found_points: usize,
    /// Largest and rms distance of the found centreline from the drawn one, mm.
    pub found_max_mm: f64,
    /// Rms of the same.
    pub found_rms_mm: f64,
    /// Length of the traced path, mm.
    pub path_length_mm: f64,
    /// Stylus pitch of the trace, rad.
    pub pitch_rad: f64,
    /// Tip speed, mm/s.
    pub speed_mm_s: f64,
    /// Duration of the trace, s.
    pub duration_s: f64,
    /// Measured samples of the trace.
    pub samples: usize,
    /// Largest distance of the measured tip from the drawn line (on the table), mm: the
    /// figure.
    pub max_mm: f64,
    /// Rms of the same, mm.
    pub rms_mm: f64,
    /// The recording, when recorded.
    pub recording: Option<String>,
}

fn bad<T>(field: &str, reason: impl std::fmt::Display) -> Result<T> {
    bail!("{field}: {reason}")
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        return bad(field, format!("must be between {lo} and {hi}, got {v}"));
    }
    Ok(())
}

impl TraceTask {
    /// Check every setting; the error names the field (and its flag).
    ///
    /// # Errors
    /// The first invalid setting.
    pub fn check(&self) -> Result<()> {
        in_range("pen_mm (--pen-mm)", self.pen_mm, 0.3, 5.0)?;
        in_range("length_mm (--length-mm)", self.length_mm, 10.0, 200.0)?;
        in_range("speed_mm_s (--speed-mm-s)", self.speed_mm_s, 1.0, 100.0)?;
        in_range("view_mm", self.view_mm[0], -300.0, 300.0)?;
        in_range("view_mm", self.view_mm[1], -300.0, 300.0)?;
        in_range("camera_height_mm", self.camera_height_mm, 80.0, 400.0)?;
        in_range("table_z", self.table_z, -1.0, 1.0)?;
        in_range("tracking.lead_ms", self.tracking.lead_ms, 0.0, 200.0)?;
        in_range("tracking.gain_per_s", self.tracking.gain_per_s, 0.0, 50.0)?;
        if let Some(l) = &self.line_mm {
            if !(2..=arm_vision::marks::MAX_LINE_POINTS).contains(&l.len()) {
                return bad(
                    "line_mm",
                    format!("takes 2 to 10000 points, got {}", l.len()),
                );
            }
            if l.iter().flatten().any(|v| !v.is_finite()) {
                return bad("line_mm", "every coordinate must be a finite number (mm)");
            }
        }
        Ok(())
    }
}

/// A smooth random line of `length` (m) about the table point `c`, every point (grown by
/// `margin_px`) inside the image of `camera`: a sine of random amplitude, waves and
/// direction, shrunk until it fits.
///
/// # Errors
/// No line fits the image.
pub fn random_line(
    seed: u64,
    length: f64,
    intr: &Intrinsics,
    camera: &Pose,
    table_z: f64,
    margin_px: f64,
) -> Result<Vec<[f64; 2]>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let centre = pixels_to_plane(intr, camera, &[Point2::new(intr.cx, intr.cy)], table_z)?
        .first()
        .map(|p| p.xy())
        .context("the camera does not see the table")?;
    let fits = |pts: &[[f64; 2]]| -> bool {
        let p3: Vec<_> = pts
            .iter()
            .map(|p| nalgebra::Point3::new(p[0], p[1], table_z))
            .collect();
        world_to_pixels(intr, camera, &p3).is_ok_and(|px| {
            px.iter().all(|q| {
                q.x >= margin_px
                    && q.y >= margin_px
                    && q.x <= f64::from(intr.width) - margin_px
                    && q.y <= f64::from(intr.height) - margin_px
            })
        })
    };
    let mut scale = 1.0;
    for _ in 0..200 {
        let ang = rng.random_range(0.0..std::f64::consts::TAU);
        let waves = rng.random_range(0.5..1.5);
        let amp = rng.random_range(0.08..0.2);
        let phase = rng.random_range(0.0..std::f64::consts::TAU);
        let (u, v) = (
            Vector2::new(ang.cos(), ang.sin()),
            Vector2::new(-ang.sin(), ang.cos()),
        );
        // The chord shrinks until the curve (amplitude relative to the chord) has `length`.
        let n = 200;
        let shape: Vec<Vector2<f64>> = (0..=n)
            .map(|k| {
                let s = k as f64 / n as f64;
                let y = amp * (std::f64::consts::TAU * waves * s + phase).sin();
                Vector2::new(s - 0.5, y - amp * phase.sin())
            })
            .collect();
        let unit_len: f64 = shape.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let chord = length * scale / unit_len;
        let pts: Vec<[f64; 2]> = shape
            .iter()
            .map(|s| {
                let p = centre.coords + (u * s.x + v * s.y) * chord;
                [p.x, p.y]
            })
            .collect();
        if fits(&pts) {
            return Ok(pts);
        }
        scale *= 0.99;
    }
    bail!("length_mm (--length-mm): no line of that length fits the camera's view")
}

/// A point at arc length `s` along `pts` (cumulative lengths `cum`).
fn at_length(pts: &[Point2<f64>], cum: &[f64], s: f64) -> Point2<f64> {
    let k = cum.partition_point(|&c| c < s).clamp(1, pts.len() - 1);
    let (a, b) = (cum[k - 1], cum[k]);
    let f = if b > a {
        ((s - a) / (b - a)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    pts[k - 1] + (pts[k] - pts[k - 1]) * f
}

/// Arc length travelled at time `t` of a trace of `total` m at `speed` m/s, ramped up and
/// down over [`RAMP_S`] with a cosine; and the trace's duration.
fn arc_length(t: f64, total: f64, speed: f64) -> (f64, f64) {
    let r = RAMP_S;
    let ramp = |t: f64| {
        speed / 2.0 * (t - r / std::f64::consts::PI * (std::f64::consts::PI * t / r).sin())
    };
    let duration = total / speed + r;
    let s = if t < r {
        ramp(t)
    } else if t > duration - r {
        total - ramp((duration - t).max(0.0))
    } else {
        speed * r / 2.0 + speed * (t - r)
    };
    (s.clamp(0.0, total), duration)
}

/// Plan the trace of `pts` (table x y, m) on the table `table_z` at `speed` (m/s):
/// joint states at the control rate with the steepest stylus pitch (straight down to
/// -45 deg) that reaches every point from `from`.
///
/// # Errors
/// A path too short or out of reach at every pitch.
pub fn plan_trace(
    model: &ArmModel,
    pts: &[Point2<f64>],
    table_z: f64,
    speed: f64,
    from: &Joints,
) -> Result<(f64, Vec<(f64, JointState)>)> {
    let mut cum = vec![0.0];
    for w in pts.windows(2) {
        cum.push(cum.last().copied().unwrap_or(0.0) + (w[1] - w[0]).norm());
    }
    let total = cum.last().copied().unwrap_or(0.0);
    if pts.len() < 2 || total < speed * RAMP_S {
        bail!(
            "the line found is {:.1} mm long, too short to trace at {:.0} mm/s",
            total * 1000.0,
            speed * 1000.0
        );
    }
    let (_, duration) = arc_length(0.0, total, speed);
    let dt = 1.0 / CONTROL_RATE_HZ;
    let n = (duration / dt).ceil() as usize;
    let points: Vec<Point2<f64>> = (0..=n)
        .map(|k| at_length(pts, &cum, arc_length(k as f64 * dt, total, speed).0))
        .collect();
    for deg in [
        -90.0f64, -85.0, -80.0, -75.0, -70.0, -65.0, -60.0, -55.0, -50.0, -45.0,
    ] {
        let pitch = deg.to_radians();
        let mut q = *from;
        let mut qs = Vec::with_capacity(points.len());
        for p in &points {
            let target = TipTarget::new(p.x, p.y, table_z, pitch);
            let Some(next) = ik_closest(model, &target, &q)
                .ok()
                .and_then(|s| s.valid().ok())
            else {
                break;
            };
            q = next;
            qs.push(q);
        }
        if qs.len() < points.len() {
            continue;
        }
        let m = qs.len();
        let states = (0..m)
            .map(|k| {
                let (a, b) = (qs[k.saturating_sub(1)], qs[(k + 1).min(m - 1)]);
                let span = ((k + 1).min(m - 1) - k.saturating_sub(1)) as f64 * dt;
                let qd = if span > 0.0 {
                    (b - a) / span
                } else {
                    Joints::zeros()
                };
                let qdd = if k > 0 && k + 1 < m {
                    (qs[k + 1] - qs[k] * 2.0 + qs[k - 1]) / (dt * dt)
                } else {
                    Joints::zeros()
                };
                (k as f64 * dt, JointState { q: qs[k], qd, qdd })
            })
            .collect();
        return Ok((pitch, states));
    }
    bail!("the line found is out of reach at every stylus pitch between -90 and -45 deg")
}

/// What [`trace_on`] did.
#[derive(Debug, Clone, Serialize)]
pub struct Traced {
    /// The stylus pitch, rad.
    pub pitch_rad: f64,
    /// The planned path, at the control rate.
    #[serde(skip)]
    pub path: Vec<(f64, JointState)>,
    /// The measured tip at every cycle of the trace, m.
    pub tips_m: Vec<[f64; 3]>,
}

/// Trace the table path `pts` (x y, m, in order) on the table `table_z` at `speed` (m/s)
/// with the session's arm: above the start, down on it, along the path at constant speed
/// ([`plan_trace`], IK branches closest to `from`) with `tracking`, and up again. Returns
/// the measured tip of every cycle along the path.
///
/// # Errors
/// A path too short or out of reach (nothing moved), a failed move.
pub fn trace_on(
    s: &mut Session,
    pts: &[Point2<f64>],
    table_z: f64,
    speed: f64,
    tracking: &Tracking,
    from: &Joints,
) -> Result<Traced> {
    let model = *s.model();
    let (pitch, path) = plan_trace(&model, pts, table_z, speed, from)?;
    let first = path.first().map(|(_, st)| st.q).context("an empty path")?;
    let last = path.last().map(|(_, st)| st.q).context("an empty path")?;
    let lift = |q: &Joints| {
        let tip = forward(&model, q).stylus(&model).translation.vector;
        let az = tip.y.atan2(tip.x);
        let axis = Vector3::new(az.cos() * pitch.cos(), az.sin() * pitch.cos(), pitch.sin());
        tip - axis * APPROACH_M
    };
    s.move_tip(&lift(&first), pitch)
        .context("cannot reach above the path's start")?;
    let start = forward(&model, &first).stylus(&model).translation.vector;
    s.move_tip(&start, pitch)
        .context("cannot put the stylus on the path's start")?;
    let followed = s.follow_path(&path, tracking)?;
    s.move_tip(&lift(&last), pitch)
        .context("cannot lift the stylus from the path's end")?;
    let tips_m = followed
        .measured
        .iter()
        .flatten()
        .map(|m| {
            let tip = forward(&model, &m.position)
                .stylus(&model)
                .translation
                .vector;
            [tip.x, tip.y, tip.z]
        })
        .collect();
    Ok(Traced {
        pitch_rad: pitch,
        path,
        tips_m,
    })
}

/// Distance of `tip` (m) from the line `line` on the table `table_z`, m.
fn line_distance(line: &[[f64; 2]], tip: &Vector3<f64>, table_z: f64) -> f64 {
    polyline_distance(line, [tip.x, tip.y]).hypot(tip.z - table_z)
}

impl Task for TraceTask {
    const NAME: &'static str = "trace";
    type Plan = TracePlan;
    type Output = TraceReport;

    fn validate(&self, model: &ArmModel) -> Result<TracePlan> {
        self.check()?;
        let TableView {
            q: view,
            camera,
            pen_px,
        } = table_view(
            model,
            self.view_mm,
            self.camera_height_mm,
            self.table_z,
            self.pen_mm,
        )?;
        let intr = Intrinsics::c270();
        let line = match &self.line_mm {
            Some(l) => l.iter().map(|p| [p[0] / 1000.0, p[1] / 1000.0]).collect(),
            // Four pen widths of table around the line: the finder's closing (three) fits.
            None => random_line(
                self.seed,
                self.length_mm / 1000.0,
                &intr,
                &camera,
                self.table_z,
                4.0 * pen_px,
            )?,
        };
        Ok(TracePlan { view, camera, line })
    }

    fn run(&self, plan: TracePlan, s: &mut Session) -> Result<TraceReport> {
        let pen = self.pen_mm / 1000.0;
        s.table_z = self.table_z;
        s.set_marks(vec![Mark::Line {
            points_m: plan.line.clone(),
            width_m: pen,
        }])?;
        let view = s.move_to(&plan.view).context("cannot reach the view")?;
        let image = s.look()?;
        let camera = s.camera_pose()?;
        let intr = Intrinsics::c270();
        let found = find_line(&image, &intr, &camera, self.table_z, pen)
            .context("cannot find the drawn line in the camera image")?;
        let d: Vec<f64> = found
            .iter()
            .map(|p| polyline_distance(&plan.line, [p.x, p.y]))
            .collect();
        let (found_max, found_rms) = max_rms(&d);
        let t = trace_on(
            s,
            &found,
            self.table_z,
            self.speed_mm_s / 1000.0,
            &self.tracking,
            &view,
        )?;
        let (pitch, path) = (t.pitch_rad, &t.path);
        let dist: Vec<f64> = t
            .tips_m
            .iter()
            .map(|tip| line_distance(&plan.line, &Vector3::from(*tip), self.table_z) * 1000.0)
            .collect();
        if dist.is_empty() {
            bail!("no cycle of the trace could read the arm");
        }
        let (max_mm, rms_mm) = max_rms(&dist);
        let length = |p: &[Point2<f64>]| p.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>();
        let line_pts: Vec<Point2<f64>> =
            plan.line.iter().map(|p| Point2::new(p[0], p[1])).collect();
        Ok(TraceReport {
            seed: self.seed,
            target: s.target_name(),
            line_length_mm: length(&line_pts) * 1000.0,
            found_points: found.len(),
            found_max_mm: found_max * 1000.0,
            found_rms_mm: found_rms * 1000.0,
            path_length_mm: length(&found) * 1000.0,
            pitch_rad: pitch,
            speed_mm_s: self.speed_mm_s,
            duration_s: path.last().map_or(0.0, |(t, _)| *t),
            samples: dist.len(),
            max_mm,
            rms_mm,
            recording: s.recording_path(),
        })
    }
}

/// Largest value and root mean square of `v` (0 for none).
fn max_rms(v: &[f64]) -> (f64, f64) {
    let max = v.iter().copied().fold(0.0, f64::max);
    let rms = if v.is_empty() {
        0.0
    } else {
        (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
    };
    (max, rms)
}

/// Print a trace report as text.
pub fn print_report(r: &TraceReport) {
    println!(
        "trace (seed {}, {} arm): a {:.1} mm line, centreline found at {} points (max {:.3} mm, rms {:.3} mm from the drawn line)",
        r.seed, r.target, r.line_length_mm, r.found_points, r.found_max_mm, r.found_rms_mm
    );
    println!(
        "  traced {:.1} mm at {:.0} mm/s in {:.1} s, stylus pitch {:.0} deg",
        r.path_length_mm,
        r.speed_mm_s,
        r.duration_s,
        r.pitch_rad.to_degrees()
    );
    println!(
        "  measured tip from the drawn line over {} samples: max {:.3} mm, rms {:.3} mm",
        r.samples, r.max_mm, r.rms_mm
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::camera_view;
    use arm_vision::marks::width_px;
    use arm_vision::scene::{SceneConfig, render_scene};

    fn scene(seed: u64, pen: f64) -> (Vec<[f64; 2]>, arm_vision::Image, Pose) {
        let model = ArmModel::dtu();
        let (_, camera) = camera_view(&model, [0.145, 0.0], 0.15, 0.0).unwrap();
        let intr = Intrinsics::c270();
        let px = width_px(&intr, &camera, 0.0, pen).unwrap();
        let line = random_line(seed, 0.08, &intr, &camera, 0.0, 4.0 * px).unwrap();
        let mut sc = SceneConfig::new(seed, camera);
        sc.candies = Some(Vec::new());
        sc.marks = vec![Mark::Line {
            points_m: line.clone(),
            width_m: pen,
        }];
        (line, render_scene(&sc).unwrap().image, camera)
    }

    #[test]
    fn the_centreline_is_found_within_a_tenth_of_the_pen() {
        for seed in 0..3 {
            let pen = 0.0015;
            let (line, image, camera) = scene(seed, pen);
            let found = find_line(&image, &Intrinsics::c270(), &camera, 0.0, pen).unwrap();
            let d: Vec<f64> = found
                .iter()
                .map(|p| polyline_distance(&line, [p.x, p.y]))
                .collect();
            let (max, rms) = max_rms(&d);
            assert!(
                max < 0.3e-3 && rms < 0.1e-3,
                "seed {seed}: max {max} rms {rms}"
            );
            // In order, end to end: consecutive points about a pen width apart, and the
            // ends near the line's ends.
            for w in found.windows(2) {
                assert!((w[1] - w[0]).norm() < 2.5 * pen, "seed {seed}: a gap");
            }
            let ends = [line[0], line[line.len() - 1]];
            for e in [found[0], found[found.len() - 1]] {
                let near = ends
                    .iter()
                    .map(|p| (Vector2::new(p[0], p[1]) - e.coords).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(near < 2.0 * pen, "seed {seed}: an end {near} m off");
            }
        }
    }

    #[test]
    fn bad_settings_name_their_field() {
        let d = TraceTask::default;
        for (t, field) in [
            (TraceTask { pen_mm: 0.0, ..d() }, "pen_mm"),
            (
                TraceTask {
                    speed_mm_s: f64::NAN,
                    ..d()
                },
                "speed_mm_s",
            ),
            (
                TraceTask {
                    length_mm: 1e4,
                    ..d()
                },
                "length_mm",
            ),
            (
                TraceTask {
                    line_mm: Some(vec![[0.0, 0.0]]),
                    ..d()
                },
                "line_mm",
            ),
            (
                TraceTask {
                    line_mm: Some(vec![[0.0, 0.0], [f64::INFINITY, 1.0]]),
                    ..d()
                },
                "line_mm",
            ),
        ] {
            let e = format!("{:#}", Task::validate(&t, &ArmModel::dtu()).unwrap_err());
            assert!(e.contains(field), "{e}");
        }
    }
}
