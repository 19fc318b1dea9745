//! `rings`: circles drawn on the table; the camera looks down, each circle is found in the
//! image ([`arm_vision::marks::find_rings`]: ellipse fits in the image, circle fits on the
//! table plane), and the stylus touches each centre. The figure: how far each touch
//! landed from the drawn circle's true centre, mm.

use anyhow::{Context, Result, bail};
use arm_core::{ArmModel, Joints, Pose};
use arm_vision::Intrinsics;
use arm_vision::camera::{pixels_to_plane, world_to_pixels};
use arm_vision::marks::{FoundRing, Mark, find_rings};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::session::{Session, TableView, Task, table_view};

/// The rings task (SI units where a name carries none; `_mm` says otherwise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RingsTask {
    /// Seed of the drawn circles and the rendering noise.
    pub seed: u64,
    /// Number of circles drawn.
    pub rings: usize,
    /// Smallest and largest radius, mm.
    pub radius_mm: [f64; 2],
    /// Pen width, mm.
    pub pen_mm: f64,
    /// The table point the camera looks down on, x y mm.
    pub view_mm: [f64; 2],
    /// Camera height above the table, mm (lower ones are tried when out of reach).
    pub camera_height_mm: f64,
    /// Table height, m.
    pub table_z: f64,
}

impl Default for RingsTask {
    fn default() -> Self {
        RingsTask {
            seed: 1,
            rings: 3,
            radius_mm: [6.0, 15.0],
            pen_mm: 1.5,
            view_mm: [145.0, 0.0],
            camera_height_mm: 150.0,
            table_z: 0.0,
        }
    }
}

/// What [`RingsTask`]'s `validate` plans: the view and the drawn circles.
#[derive(Debug, Clone)]
pub struct RingsPlan {
    /// The configuration the camera looks from.
    pub view: Joints,
    /// The camera's pose there.
    pub camera: Pose,
    /// The circles drawn: centre x y and radius, m.
    pub circles: Vec<[f64; 3]>,
}

/// One touch.
#[derive(Debug, Clone, Serialize)]
pub struct RingTouch {
    /// The ring found: centre on the table, mm.
    pub found_mm: [f64; 2],
    /// Its radius, mm.
    pub found_radius_mm: f64,
    /// The drawn circle it is nearest to: centre, mm.
    pub true_mm: [f64; 2],
    /// That circle's radius, mm.
    pub true_radius_mm: f64,
    /// The measured tip at the touch, mm.
    pub tip_mm: [f64; 3],
    /// Distance of the found centre from the true one, mm.
    pub found_error_mm: f64,
    /// Distance of the measured tip from the true centre on the table, mm: the figure.
    pub error_mm: f64,
}

/// What the rings task did.
#[derive(Debug, Clone, Serialize)]
pub struct RingsReport {
    /// The scene's seed.
    pub seed: u64,
    /// `simulated` or the port.
    pub target: String,
    /// Circles drawn.
    pub rings: usize,
    /// Rings found in the image.
    pub found: usize,
    /// The touches, one per ring found.
    pub touches: Vec<RingTouch>,
    /// Drawn circles no touch landed inside (their centre's half radius).
    pub missed: usize,
    /// Largest touch error, mm.
    pub max_error_mm: f64,
    /// Mean touch error, mm.
    pub mean_error_mm: f64,
    /// The recording, when recorded.
    pub recording: Option<String>,
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!("{field}: must be between {lo} and {hi}, got {v}");
    }
    Ok(())
}

impl RingsTask {
    /// Check every setting; the error names the field (and its flag).
    ///
    /// # Errors
    /// The first invalid setting.
    pub fn check(&self) -> Result<()> {
        if !(1..=12).contains(&self.rings) {
            bail!(
                "rings (--rings): must be between 1 and 12, got {}",
                self.rings
            );
        }
        in_range("pen_mm (--pen-mm)", self.pen_mm, 0.3, 5.0)?;
        in_range(
            "radius_mm",
            self.radius_mm[0],
            2.0 * self.pen_mm.max(0.0),
            40.0,
        )?;
        in_range("radius_mm", self.radius_mm[1], self.radius_mm[0], 40.0)?;
        in_range("view_mm", self.view_mm[0], -300.0, 300.0)?;
        in_range("view_mm", self.view_mm[1], -300.0, 300.0)?;
        in_range("camera_height_mm", self.camera_height_mm, 80.0, 400.0)?;
        in_range("table_z", self.table_z, -1.0, 1.0)
    }
}

/// `n` random circles (x y r, m) of radius in `radius` in the image of a camera `sight`
/// (intrinsics, pose, table height m), each inside the image by `margin_px` and apart from
/// the others by `gap` (m).
///
/// # Errors
/// Not all circles fit.
pub fn random_circles(
    seed: u64,
    n: usize,
    radius: [f64; 2],
    gap: f64,
    sight: (&Intrinsics, &Pose, f64),
    margin_px: f64,
) -> Result<Vec<[f64; 3]>> {
    let (intr, camera, table_z) = sight;
    let mut rng = StdRng::seed_from_u64(seed);
    let (w, h) = (f64::from(intr.width), f64::from(intr.height));
    let mut out: Vec<[f64; 3]> = Vec::new();
    for _ in 0..n * 500 {
        if out.len() == n {
            break;
        }
        let px = Point2::new(rng.random_range(0.0..w), rng.random_range(0.0..h));
        let Some(c) = pixels_to_plane(intr, camera, &[px], table_z)?
            .first()
            .copied()
        else {
            continue;
        };
        let r = rng.random_range(radius[0]..=radius[1]);
        let rim: Vec<Point3<f64>> = (0..16)
            .map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 16.0;
                c + Vector3::new(a.cos(), a.sin(), 0.0) * r
            })
            .collect();
        let inside = world_to_pixels(intr, camera, &rim).is_ok_and(|px| {
            px.iter().all(|q| {
                q.x >= margin_px && q.y >= margin_px && q.x <= w - margin_px && q.y <= h - margin_px
            })
        });
        let free = out
            .iter()
            .all(|o| (Vector2::new(o[0], o[1]) - c.xy().coords).norm() >= o[2] + r + gap);
        if inside && free {
            out.push([c.x, c.y, r]);
        }
    }
    if out.len() < n {
        bail!(
            "rings (--rings): only {} of {n} circles fit apart in the camera's view",
            out.len()
        );
    }
    Ok(out)
}

/// The drawn circle nearest to `found`.
fn nearest(circles: &[[f64; 3]], found: &FoundRing) -> Option<[f64; 3]> {
    circles.iter().copied().min_by(|a, b| {
        let d = |c: &[f64; 3]| (c[0] - found.centre_m[0]).hypot(c[1] - found.centre_m[1]);
        d(a).total_cmp(&d(b))
    })
}

impl Task for RingsTask {
    const NAME: &'static str = "rings";
    type Plan = RingsPlan;
    type Output = RingsReport;

    fn validate(&self, model: &ArmModel) -> Result<RingsPlan> {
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
        // Four pen widths from the border and from each other: the finder's closing
        // (three pen widths) sees table around every ring.
        let circles = random_circles(
            self.seed,
            self.rings,
            [self.radius_mm[0] / 1000.0, self.radius_mm[1] / 1000.0],
            4.0 * self.pen_mm / 1000.0,
            (&intr, &camera, self.table_z),
            4.0 * pen_px,
        )?;
        Ok(RingsPlan {
            view,
            camera,
            circles,
        })
    }

    fn run(&self, plan: RingsPlan, s: &mut Session) -> Result<RingsReport> {
        let pen = self.pen_mm / 1000.0;
        s.table_z = self.table_z;
        s.set_marks(
            plan.circles
                .iter()
                .map(|c| Mark::Ring {
                    centre_m: [c[0], c[1]],
                    radius_m: c[2],
                    width_m: pen,
                })
                .collect(),
        )?;
        s.move_to(&plan.view).context("cannot reach the view")?;
        let image = s.look()?;
        let camera = s.camera_pose()?;
        let mut found = find_rings(&image, &Intrinsics::c270(), &camera, self.table_z, pen)
            .context("cannot find the rings in the camera image")?;
        // Around the base, right to left: short moves between touches.
        found.sort_by(|a, b| {
            a.centre_m[1]
                .atan2(a.centre_m[0])
                .total_cmp(&b.centre_m[1].atan2(b.centre_m[0]))
        });
        let mut touches = Vec::new();
        for f in &found {
            let t = s.touch(f.centre_m).with_context(|| {
                format!(
                    "cannot touch the ring at ({:.1}, {:.1}) mm",
                    f.centre_m[0] * 1000.0,
                    f.centre_m[1] * 1000.0
                )
            })?;
            let Some(truth) = nearest(&plan.circles, f) else {
                continue;
            };
            let tip = Vector3::from(t.tip_m);
            let error = (tip - Vector3::new(truth[0], truth[1], self.table_z)).norm();
            touches.push(RingTouch {
                found_mm: [f.centre_m[0] * 1000.0, f.centre_m[1] * 1000.0],
                found_radius_mm: f.radius_m * 1000.0,
                true_mm: [truth[0] * 1000.0, truth[1] * 1000.0],
                true_radius_mm: truth[2] * 1000.0,
                tip_mm: [tip.x * 1000.0, tip.y * 1000.0, tip.z * 1000.0],
                found_error_mm: (truth[0] - f.centre_m[0]).hypot(truth[1] - f.centre_m[1]) * 1000.0,
                error_mm: error * 1000.0,
            });
        }
        let missed = plan
            .circles
            .iter()
            .filter(|c| {
                !touches.iter().any(|t| {
                    (t.tip_mm[0] / 1000.0 - c[0]).hypot(t.tip_mm[1] / 1000.0 - c[1]) < c[2] / 2.0
                })
            })
            .count();
        let errors: Vec<f64> = touches.iter().map(|t| t.error_mm).collect();
        let max_error_mm = errors.iter().copied().fold(0.0, f64::max);
        let mean_error_mm = if errors.is_empty() {
            0.0
        } else {
            errors.iter().sum::<f64>() / errors.len() as f64
        };
        Ok(RingsReport {
            seed: self.seed,
            target: s.target_name(),
            rings: plan.circles.len(),
            found: found.len(),
            touches,
            missed,
            max_error_mm,
            mean_error_mm,
            recording: s.recording_path(),
        })
    }
}

/// Print a rings report as text.
pub fn print_report(r: &RingsReport) {
    println!(
        "rings (seed {}, {} arm): {} circles drawn, {} found",
        r.seed, r.target, r.rings, r.found
    );
    println!(
        "{:>3} {:>17} {:>9} {:>17} {:>9} {:>10} {:>9}",
        "#", "found mm", "r mm", "true mm", "r mm", "found err", "touch err"
    );
    for (i, t) in r.touches.iter().enumerate() {
        println!(
            "{:>3} {:>8.2} {:>8.2} {:>9.2} {:>8.2} {:>8.2} {:>9.2} {:>10.3} {:>9.3}",
            i + 1,
            t.found_mm[0],
            t.found_mm[1],
            t.found_radius_mm,
            t.true_mm[0],
            t.true_mm[1],
            t.true_radius_mm,
            t.found_error_mm,
            t.error_mm
        );
    }
    println!(
        "  touched {} centres, missed {} circles; touch error from the true centre max {:.3} mm, mean {:.3} mm",
        r.touches.len(),
        r.missed,
        r.max_error_mm,
        r.mean_error_mm
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::camera_view;
    use arm_vision::marks::width_px;
    use arm_vision::scene::{SceneConfig, render_scene};

    #[test]
    fn every_ring_is_found_with_its_centre_and_radius() {
        let model = ArmModel::dtu();
        let (_, camera) = camera_view(&model, [0.145, 0.0], 0.15, 0.0).unwrap();
        let intr = Intrinsics::c270();
        let pen = 0.0015;
        let px = width_px(&intr, &camera, 0.0, pen).unwrap();
        for seed in 0..3 {
            let circles = random_circles(
                seed,
                4,
                [0.006, 0.015],
                4.0 * pen,
                (&intr, &camera, 0.0),
                4.0 * px,
            )
            .unwrap();
            let mut sc = SceneConfig::new(seed, camera);
            sc.candies = Some(Vec::new());
            sc.marks = circles
                .iter()
                .map(|c| Mark::Ring {
                    centre_m: [c[0], c[1]],
                    radius_m: c[2],
                    width_m: pen,
                })
                .collect();
            let image = render_scene(&sc).unwrap().image;
            let found = find_rings(&image, &intr, &camera, 0.0, pen).unwrap();
            assert_eq!(found.len(), circles.len(), "seed {seed}");
            for f in &found {
                let c = nearest(&circles, f).unwrap();
                let d = (c[0] - f.centre_m[0]).hypot(c[1] - f.centre_m[1]);
                assert!(d < 0.2e-3, "seed {seed}: centre {d} m off");
                assert!((f.radius_m - c[2]).abs() < 0.2e-3, "seed {seed}: radius");
                // The image ellipse's centre is near the projected circle centre.
                let p =
                    world_to_pixels(&intr, &camera, &[Point3::new(c[0], c[1], 0.0)]).unwrap()[0];
                assert!((p.x - f.ellipse_px[0]).hypot(p.y - f.ellipse_px[1]) < 2.0);
            }
        }
    }

    #[test]
    fn bad_settings_name_their_field() {
        let d = RingsTask::default;
        for (t, field) in [
            (RingsTask { rings: 0, ..d() }, "rings"),
            (
                RingsTask {
                    pen_mm: f64::NAN,
                    ..d()
                },
                "pen_mm",
            ),
            (
                RingsTask {
                    radius_mm: [10.0, 5.0],
                    ..d()
                },
                "radius_mm",
            ),
            (
                RingsTask {
                    camera_height_mm: 10.0,
                    ..d()
                },
                "camera_height_mm",
            ),
        ] {
            let e = format!("{:#}", Task::validate(&t, &ArmModel::dtu()).unwrap_err());
            assert!(e.contains(field), "{e}");
        }
    }
}
