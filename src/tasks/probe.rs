//! Problem 11b, see and touch: a seeded random scene of candies in the probe area, the
//! camera moved to as many downward views as the area needs, each image rendered from the
//! camera's pose (forward kinematics of the measured joint angles), red candies detected and
//! back-projected onto the table, then for each one an approach, a touch (stylus tip at the
//! candy's top) and a retract. Every touch is scored against the ground truth in mm.

use std::f64::consts::PI;
use std::path::Path;

use anyhow::{Context, Result, bail};
use arm_core::ik::{TipTarget, ik_closest};
use arm_core::{ArmModel, Joints, Pose, forward};
use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, pixels_to_plane, world_to_pixels};
use arm_vision::detect::{Blob, DetectorParams, Method, candy_area_px, detect};
use arm_vision::scene::{Candy, CandyColour, SceneConfig, render_scene};
use arm_vision::{Image, Intrinsics, PixelFormat};
use nalgebra::{Point2, Point3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::plots::{self, Figure, Marker, Series};
use crate::record::msgs::{
    CircleAnnotation, Color, ImageAnnotations, Point2 as AnnPoint, TextAnnotation, Time,
};
use crate::record::{Recorder, RunInfo, now_ns};
use crate::tasks::drive::Driver;
use crate::tasks::motion::{move_duration, plan_joint_move, plan_tip_move};
use crate::tasks::spec::{Outputs, TargetSpec};
use crate::tasks::target::open_target;

/// The probe area of `spec/ARM.md`: radius 100..190 mm, |azimuth| <= 35 deg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sector {
    /// Inner radius, m.
    pub r_min: f64,
    /// Outer radius, m.
    pub r_max: f64,
    /// Half opening angle, rad.
    pub half_angle: f64,
}

impl Sector {
    /// The course's probe area.
    #[must_use]
    pub fn course() -> Self {
        Sector {
            r_min: 0.100,
            r_max: 0.190,
            half_angle: 35f64.to_radians(),
        }
    }

    /// `true` when (x, y) lies in the sector grown by `tol` metres.
    #[must_use]
    pub fn contains(&self, x: f64, y: f64, tol: f64) -> bool {
        let r = x.hypot(y);
        let a = y.atan2(x).abs();
        r >= self.r_min - tol && r <= self.r_max + tol && a * r <= self.half_angle * r + tol
    }
}

/// The probe task (problem 11b): the scene and how the arm looks and touches (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbeTask {
    /// Seed of the scene (positions, colours, rendering noise).
    pub seed: u64,
    /// Number of candies.
    pub candies: usize,
    /// Share of red candies (at least one).
    pub red_fraction: f64,
    /// The area.
    pub sector: Sector,
    /// Table height, m.
    pub table_z: f64,
    /// Highest camera above the table, m (lower ones are tried when out of reach).
    pub camera_height: f64,
    /// Distance of the approach point from the touch point, back along the stylus, m.
    pub approach: f64,
    /// Time held at each view and each touch before measuring, s.
    pub hold: f64,
    /// The candy detector: `paper` (white paper) or `any-surface` (any table and light);
    /// the candy size comes from the camera pose either way.
    pub detector: Method,
}

impl Default for ProbeTask {
    fn default() -> Self {
        ProbeTask {
            seed: 11,
            candies: 20,
            red_fraction: 0.35,
            sector: Sector::course(),
            table_z: 0.0,
            camera_height: 0.150,
            approach: 0.030,
            hold: 0.3,
            detector: Method::Paper,
        }
    }
}

impl ProbeTask {
    /// Read a probe task from a TOML file.
    ///
    /// # Errors
    /// An unreadable file, unknown fields, wrong types (the message names the field).
    pub fn load(path: &Path) -> Result<Self> {
        crate::tasks::spec::load(path)
    }

    /// Check every setting; the error names the field (and its flag).
    ///
    /// # Errors
    /// The first invalid setting.
    pub fn validate(&self) -> Result<Self> {
        if !(1..=60).contains(&self.candies) {
            bail!(
                "candies (--candies): must be between 1 and 60 (the probe area holds about 60 Smarties), got {}",
                self.candies
            );
        }
        let s = &self.sector;
        let checks = [
            ("red_fraction", self.red_fraction, 0.0, 1.0),
            ("table_z", self.table_z, -1.0, 1.0),
            ("camera_height", self.camera_height, 0.08, 1.0),
            ("approach", self.approach, 0.0, 0.2),
            ("hold", self.hold, 0.01, 10.0),
            ("sector.r_min", s.r_min, 0.0, 1.0),
            ("sector.r_max", s.r_max, s.r_min + 0.01, 1.0),
            ("sector.half_angle", s.half_angle, 0.01, PI),
        ];
        for (field, v, lo, hi) in checks {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                bail!("{field}: must be between {lo} and {hi}, got {v}");
            }
        }
        Ok(*self)
    }

    /// The settings as TOML (for the recording's metadata).
    #[must_use]
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# not serialisable: {e}"))
    }
}

/// Candy size of a Smartie (spec/ARM.md), m.
pub const CANDY_DIAMETER_M: f64 = 0.011;
/// Candy height, m.
pub const CANDY_HEIGHT_M: f64 = 0.004;
/// A touch counts as on a candy when the tip is within this horizontal distance of its
/// centre, m (its radius).
pub const HIT_RADIUS_M: f64 = CANDY_DIAMETER_M / 2.0;

/// A seeded scene of `n` candies in the sector: the reds mostly in touching rows of 1..4
/// (0.1 mm apart), every other candy at least 2 mm from its neighbours.
pub fn random_scene(cfg: &ProbeTask) -> Result<Vec<Candy>> {
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let n = cfg.candies;
    let reds = ((n as f64 * cfg.red_fraction).round() as usize).clamp(1, n.max(1));
    let others = [
        CandyColour::Orange,
        CandyColour::Pink,
        CandyColour::Brown,
        CandyColour::Yellow,
        CandyColour::Green,
        CandyColour::Blue,
    ];
    let s = &cfg.sector;
    let mut out: Vec<Candy> = Vec::with_capacity(n);
    let mut tries = 0usize;
    while out.len() < n {
        tries += 1;
        if tries > 200_000 {
            anyhow::bail!("cannot place {n} candies 2 mm apart in the probe area; ask for fewer");
        }
        // Uniform over the area, with the whole candy inside the sector.
        let margin = CANDY_DIAMETER_M / 2.0;
        let r = (rng.random_range((s.r_min + margin).powi(2)..(s.r_max - margin).powi(2))).sqrt();
        let a = rng.random_range(-s.half_angle..s.half_angle) * (1.0 - margin / r);
        let (x, y) = (r * a.cos(), r * a.sin());
        let clear = out
            .iter()
            .all(|c| (c.centre.x - x).hypot(c.centre.y - y) >= CANDY_DIAMETER_M + 0.002);
        if !clear {
            continue;
        }
        let colour = if out.len() < reds {
            CandyColour::Red
        } else {
            others[rng.random_range(0..others.len())]
        };
        out.push(Candy {
            colour,
            centre: Point3::new(x, y, cfg.table_z + CANDY_HEIGHT_M / 2.0),
        });
        // Touching reds: a row of up to three more along a random direction.
        if colour == CandyColour::Red {
            let ang: f64 = rng.random_range(0.0..2.0 * PI);
            let step = CANDY_DIAMETER_M + 0.0001;
            for i in 1..=rng.random_range(0..=3) {
                let (u, v) = (
                    x + ang.cos() * step * f64::from(i),
                    y + ang.sin() * step * f64::from(i),
                );
                let fits = out.len() < reds
                    && s.contains(u, v, -CANDY_DIAMETER_M / 2.0)
                    && out
                        .iter()
                        .all(|c| (c.centre.x - u).hypot(c.centre.y - v) >= step - 1e-9);
                if !fits {
                    break;
                }
                out.push(Candy {
                    colour,
                    centre: Point3::new(u, v, cfg.table_z + CANDY_HEIGHT_M / 2.0),
                });
            }
        }
    }
    Ok(out)
}

/// One viewing pose: the tip target and the camera's optical frame there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The joint angles, rad.
    pub q: Joints,
    /// Camera optical frame in the base frame.
    pub camera: Pose,
}

/// The configuration (closest to `q_ref`) that puts the camera's optical centre at
/// `cam_xy` (m) and `height` (m, base frame) with the stylus at `pitch` (rad), if any.
pub fn tip_for_camera(
    model: &ArmModel,
    cam_xy: (f64, f64),
    height: f64,
    pitch: f64,
    q_ref: &Joints,
) -> Option<Joints> {
    // Guess the tip under the camera, then correct by where the camera really ends up.
    let mut tip = Vector3::new(cam_xy.0, cam_xy.1, height);
    for _ in 0..3 {
        let q = ik_closest(model, &TipTarget::new(tip.x, tip.y, tip.z, pitch), q_ref)
            .ok()?
            .valid()
            .ok()?;
        let cam = forward(model, &q).camera_optical(model).translation.vector;
        let err = Vector3::new(cam_xy.0, cam_xy.1, height) - cam;
        if err.norm() < 1e-6 {
            return Some(q);
        }
        tip += err;
    }
    let q = ik_closest(model, &TipTarget::new(tip.x, tip.y, tip.z, pitch), q_ref)
        .ok()?
        .valid()
        .ok()?;
    Some(q)
}

/// Views looking straight down (stylus vertical) that together see the whole sector
/// (candies at least `margin_px` inside an image), greedily chosen; returns them and the
/// share of the sector left unseen.
pub fn plan_views(
    model: &ArmModel,
    cfg: &ProbeTask,
    intr: &Intrinsics,
) -> Result<(Vec<View>, f64)> {
    let s = &cfg.sector;
    let zc = cfg.table_z + CANDY_CENTRE_HEIGHT_M;
    let mut points = Vec::new();
    let step = 0.004;
    let mut r = s.r_min;
    while r <= s.r_max + 1e-9 {
        let n = ((2.0 * s.half_angle * r) / step).ceil().max(1.0) as usize;
        for k in 0..=n {
            let a = -s.half_angle + 2.0 * s.half_angle * k as f64 / n as f64;
            points.push(Point3::new(r * a.cos(), r * a.sin(), zc));
        }
        r += step;
    }
    let margin = 40.0;
    let (w, h) = (f64::from(intr.width), f64::from(intr.height));
    let home = crate::tasks::motion::home();
    let mut candidates: Vec<(View, Vec<bool>)> = Vec::new();
    let mut rc = s.r_min;
    while rc <= s.r_max + 0.03 {
        let mut a = -s.half_angle;
        while a <= s.half_angle + 1e-9 {
            let xy = (rc * a.cos(), rc * a.sin());
            for pitch_deg in [-90.0f64, -75.0, -60.0] {
                let mut height = cfg.table_z + cfg.camera_height;
                while height > cfg.table_z + 0.08 {
                    if let Some(q) =
                        tip_for_camera(model, xy, height, pitch_deg.to_radians(), &home)
                    {
                        let camera = forward(model, &q).camera_optical(model);
                        // Only points in front of the camera project.
                        let inv = camera.inverse();
                        let front: Vec<usize> = (0..points.len())
                            .filter(|&i| (inv * points[i]).z > 0.01)
                            .collect();
                        let ahead: Vec<Point3<f64>> = front.iter().map(|&i| points[i]).collect();
                        let px = world_to_pixels(intr, &camera, &ahead)
                            .context("cannot project the probe area")?;
                        let mut seen = vec![false; points.len()];
                        for (&i, p) in front.iter().zip(&px) {
                            seen[i] = p.x >= margin
                                && p.x <= w - margin
                                && p.y >= margin
                                && p.y <= h - margin;
                        }
                        candidates.push((View { q, camera }, seen));
                        break;
                    }
                    height -= 0.01;
                }
            }
            a += 5f64.to_radians();
        }
        rc += 0.01;
    }
    let mut covered = vec![false; points.len()];
    let mut views = Vec::new();
    loop {
        let best = candidates
            .iter()
            .enumerate()
            .map(|(i, (_, seen))| {
                let gain = seen
                    .iter()
                    .zip(&covered)
                    .filter(|(s, c)| **s && !**c)
                    .count();
                (gain, i)
            })
            .max();
        match best {
            Some((gain, i)) if gain > 0 => {
                for (c, s) in covered.iter_mut().zip(&candidates[i].1) {
                    *c |= *s;
                }
                views.push(candidates[i].0);
            }
            _ => break,
        }
    }
    let unseen = covered.iter().filter(|c| !**c).count() as f64 / points.len().max(1) as f64;
    // Sweep across the area: by azimuth of the camera.
    views.sort_by(|a, b| {
        let az = |v: &View| {
            v.camera
                .translation
                .vector
                .y
                .atan2(v.camera.translation.vector.x)
        };
        az(a).total_cmp(&az(b))
    });
    Ok((views, unseen))
}

/// A red candy found in the images, located on the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Located {
    /// Where, base frame, m (at the candy centre's height).
    pub position: [f64; 3],
    /// Views it was seen in.
    pub seen_in: usize,
    /// The view whose measurement was kept (the one nearest the image centre).
    pub view: usize,
    /// Pixel in that view.
    pub pixel: [f64; 2],
}

/// One touch and its score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Touch {
    /// The located candy.
    pub target: [f64; 3],
    /// Stylus pitch used, rad.
    pub pitch: f64,
    /// Measured tip position at the touch, m.
    pub tip: [f64; 3],
    /// The ground-truth candy nearest the tip and its colour.
    pub nearest: Option<(usize, String)>,
    /// Horizontal distance from the tip to that candy's centre, mm.
    pub horizontal_error_mm: f64,
    /// Distance from the tip to that candy's top centre, mm.
    pub error_mm: f64,
    /// `true` when the tip is on a red candy.
    pub hit: bool,
    /// Why it was skipped, if it was (out of reach, ...).
    pub skipped: Option<String>,
}

impl Touch {
    /// The touch as table cells: x and y (mm, one decimal), pitch (deg, whole), the nearest
    /// candy's colour, the horizontal and 3-D errors (mm, two decimals).
    #[must_use]
    pub fn cells(&self) -> [String; 6] {
        [
            format!("{:.1}", self.target[0] * 1000.0),
            format!("{:.1}", self.target[1] * 1000.0),
            format!("{:.0}", self.pitch.to_degrees()),
            self.nearest
                .as_ref()
                .map_or("-", |(_, c)| c.as_str())
                .to_owned(),
            format!("{:.2}", self.horizontal_error_mm),
            format!("{:.2}", self.error_mm),
        ]
    }
}

/// Everything a probe run found and did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeReport {
    /// Seed of the scene.
    pub seed: u64,
    /// Candies in the scene, and how many red.
    pub candies: usize,
    /// Red candies in the scene.
    pub reds: usize,
    /// Views taken.
    pub views: usize,
    /// Share of the sector no view saw.
    pub unseen_fraction: f64,
    /// Detections per view.
    pub detections_per_view: Vec<usize>,
    /// Red candies located (after merging views).
    pub located: Vec<Located>,
    /// Touches.
    pub touches: Vec<Touch>,
    /// Ground-truth red candies not touched: index and position, m.
    pub missed: Vec<(usize, [f64; 3])>,
    /// Touches that landed on no red candy.
    pub wrong: usize,
    /// Largest and mean 3-D touch error over the hits, mm.
    pub max_error_mm: f64,
    /// Mean touch error over the hits, mm.
    pub mean_error_mm: f64,
    /// Trajectory (virtual or real) time of the run, s.
    pub run_time_s: f64,
    /// `true` for a rendered scene scored against its ground truth; `false` with a real
    /// camera, where the errors are from the tip to the located candies.
    pub ground_truth: bool,
}

/// A real camera (or image files) instead of the rendered scene.
pub struct CameraSource<'a> {
    /// Where the frames come from; one frame is taken at each view.
    pub capture: &'a mut arm_vision::capture::Capture,
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
}

/// Where the views' pictures come from and what they are scored against.
struct Eyes<'a, 'c> {
    task: &'a ProbeTask,
    truth: Vec<Candy>,
    intr: Intrinsics,
    camera: Option<CameraSource<'c>>,
    views: usize,
}

/// One red candy seen in one view: the view, where on the table, the pixel, and the
/// pixel's distance from the image centre.
type Detection = (usize, Point3<f64>, Point2<f64>, f64);

impl Eyes<'_, '_> {
    /// The picture of view `k` taken from `camera` (rendered, or the camera's next frame).
    fn picture(&mut self, k: usize, camera: &Pose) -> Result<Image> {
        match self.camera.as_mut() {
            Some(src) => src
                .capture
                .frame()
                .with_context(|| format!("cannot take the picture of view {}", k + 1))?
                .with_context(|| {
                    format!(
                        "the image source ran out of frames at view {} of {}",
                        k + 1,
                        self.views
                    )
                }),
            None => {
                let seed = self.task.seed.wrapping_mul(31).wrapping_add(k as u64);
                let mut sc = SceneConfig::new(seed, *camera);
                sc.intrinsics = self.intr;
                sc.table_z = self.task.table_z;
                sc.candies = Some(self.truth.clone());
                Ok(render_scene(&sc)
                    .with_context(|| format!("cannot render view {}", k + 1))?
                    .image)
            }
        }
    }

    /// `true` when a detection at `w` lies on a red candy of the ground truth (always, for
    /// a real camera).
    fn on_red(&self, w: &Point3<f64>) -> bool {
        self.truth.is_empty()
            || self.truth.iter().any(|c| {
                c.colour == CandyColour::Red
                    && (c.centre.x - w.x).hypot(c.centre.y - w.y) < HIT_RADIUS_M
            })
    }
}

/// What one view saw: the blobs kept (off the image border) and where they lie.
struct Seen<'b> {
    kept: Vec<&'b Blob>,
    world: Vec<Point3<f64>>,
}

/// The image's pixels as RGB bytes.
pub(crate) fn bgr_to_rgb(img: &Image) -> Vec<u8> {
    let mut out = Vec::with_capacity(img.width * img.height * 3);
    match img.format {
        PixelFormat::Bgr => {
            for px in img.data.chunks_exact(3) {
                out.extend_from_slice(&[px[2], px[1], px[0]]);
            }
        }
        _ => {
            for px in img.data.chunks_exact(3) {
                out.extend_from_slice(px);
            }
        }
    }
    out
}

/// RGB bytes as a JPEG file.
pub(crate) fn jpeg(rgb: &[u8], width: usize, height: usize) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 85);
    enc.encode(
        rgb,
        u32::try_from(width).context("image too wide")?,
        u32::try_from(height).context("image too tall")?,
        image::ColorType::Rgb8,
    )
    .context("cannot encode the camera image")?;
    Ok(out)
}

fn touching_border(b: &Blob, w: usize, h: usize) -> bool {
    let [x, y, bw, bh] = b.bbox;
    x <= 2 || y <= 2 || (x + bw) as usize >= w - 2 || (y + bh) as usize >= h - 2
}

const GREEN: Color = Color {
    r: 0.1,
    g: 0.9,
    b: 0.2,
    a: 1.0,
};

/// The view's image and its detections, as the recording's messages.
fn record_view(
    rec: &mut Recorder,
    stamp: u64,
    image: &Image,
    rgb: &[u8],
    seen: &Seen<'_>,
) -> Result<()> {
    rec.record_image(stamp, "jpeg", jpeg(rgb, image.width, image.height)?)?;
    let ts = Time::from_nanos(stamp);
    let ann = ImageAnnotations {
        circles: seen
            .kept
            .iter()
            .map(|b| CircleAnnotation {
                timestamp: ts,
                position: AnnPoint {
                    x: b.centroid_px.x,
                    y: b.centroid_px.y,
                },
                diameter: 2.0 * (b.area_px / PI).sqrt() + 8.0,
                thickness: 3.0,
                fill_color: Color::default(),
                outline_color: GREEN,
            })
            .collect(),
        points: Vec::new(),
        texts: seen
            .world
            .iter()
            .zip(&seen.kept)
            .map(|(w, b)| TextAnnotation {
                timestamp: ts,
                position: AnnPoint {
                    x: b.centroid_px.x + 30.0,
                    y: b.centroid_px.y - 30.0,
                },
                text: format!("({:.1}, {:.1}) mm", w.x * 1000.0, w.y * 1000.0),
                font_size: 24.0,
                text_color: GREEN,
                background_color: Color {
                    r: 0.0,
                    g: 0.0,
                    b: 0.0,
                    a: 0.5,
                },
            })
            .collect(),
    };
    rec.record_annotations(stamp, &ann)?;
    Ok(())
}

/// The view's image with its detections marked, as a figure.
fn plot_view(
    dir: &Path,
    k: usize,
    eyes: &Eyes<'_, '_>,
    image: &Image,
    rgb: &[u8],
    seen: &Seen<'_>,
) -> Result<()> {
    let markers: Vec<Marker> = seen
        .kept
        .iter()
        .zip(&seen.world)
        .map(|(b, w)| Marker {
            x: b.centroid_px.x,
            y: b.centroid_px.y,
            radius: (b.area_px / PI).sqrt() + 6.0,
            label: format!("({:.0}, {:.0}) mm", w.x * 1000.0, w.y * 1000.0),
            ok: eyes.on_red(w),
        })
        .collect();
    plots::save_image(
        dir,
        &format!("probe_view_{:02}", k + 1),
        &format!(
            "view {} of {}: {} red candies detected",
            k + 1,
            eyes.views,
            seen.kept.len()
        ),
        rgb,
        u32::try_from(image.width).context("image too wide")?,
        u32::try_from(image.height).context("image too tall")?,
        &markers,
    )?;
    Ok(())
}

/// Move to view `k`, take its picture where the arm measures itself to be, detect and
/// locate the red candies; record and plot the view. Returns the detections inside the
/// probe area.
fn look(
    model: &ArmModel,
    drive: &mut Driver<'_>,
    eyes: &mut Eyes<'_, '_>,
    (k, view): (usize, &View),
    plots_dir: Option<&Path>,
) -> Result<Vec<Detection>> {
    let task = eyes.task;
    let max_speed = max_speeds(drive);
    let mv = plan_joint_move(
        model,
        &drive.q,
        &view.q,
        move_duration(&drive.q, &view.q, &max_speed),
        task.table_z,
    )
    .with_context(|| format!("cannot move to view {}", k + 1))?;
    drive.run(&mv)?;
    let m = drive.hold(&view.q, task.hold)?;
    let camera = forward(model, &m.position).camera_optical(model);
    let image = eyes.picture(k, &camera)?;
    // The size prior from the camera: a candy's diameter at the table's distance.
    let params = DetectorParams {
        candy_area_px: candy_area_px(&eyes.intr, &camera, task.table_z, CANDY_DIAMETER_M)
            .with_context(|| format!("view {} does not see the table", k + 1))?,
        method: task.detector,
        ..DetectorParams::red()
    };
    let blobs = detect(&image.view()?, &params)
        .with_context(|| format!("detection failed in view {}", k + 1))?;
    let kept: Vec<&Blob> = blobs
        .iter()
        .filter(|b| !touching_border(b, image.width, image.height))
        .collect();
    let pixels: Vec<Point2<f64>> = kept.iter().map(|b| b.centroid_px).collect();
    let world = pixels_to_plane(
        &eyes.intr,
        &camera,
        &pixels,
        task.table_z + CANDY_CENTRE_HEIGHT_M,
    )
    .with_context(|| format!("cannot back-project the detections of view {}", k + 1))?;
    let centre = Point2::new(eyes.intr.cx, eyes.intr.cy);
    let found = world
        .iter()
        .zip(&pixels)
        .filter(|(p, _)| task.sector.contains(p.x, p.y, 0.015))
        .map(|(p, px)| (k, *p, *px, (px - centre).norm()))
        .collect();
    let seen = Seen { kept, world };
    let rgb = bgr_to_rgb(&image);
    let stamp = drive.start_ns + (drive.t * 1e9).round() as u64;
    if let Some(rec) = drive.recorder.as_deref_mut() {
        record_view(rec, stamp, &image, &rgb, &seen)?;
    }
    if let Some(dir) = plots_dir {
        plot_view(dir, k, eyes, &image, &rgb, &seen)?;
    }
    Ok(found)
}

/// One candy per cluster of detections, measured in the view nearest its centre, sorted
/// by azimuth.
fn merge(detections: &[Detection]) -> Vec<Located> {
    let mut located: Vec<Located> = Vec::new();
    let mut best_dist: Vec<f64> = Vec::new();
    for (k, p, px, d) in detections {
        match located
            .iter()
            .position(|l| (l.position[0] - p.x).hypot(l.position[1] - p.y) < 0.006)
        {
            Some(i) => {
                located[i].seen_in += 1;
                if *d < best_dist[i] {
                    best_dist[i] = *d;
                    located[i].position = [p.x, p.y, p.z];
                    located[i].view = *k;
                    located[i].pixel = [px.x, px.y];
                }
            }
            None => {
                located.push(Located {
                    position: [p.x, p.y, p.z],
                    seen_in: 1,
                    view: *k,
                    pixel: [px.x, px.y],
                });
                best_dist.push(*d);
            }
        }
    }
    located.sort_by(|a, b| {
        a.position[1]
            .atan2(a.position[0])
            .total_cmp(&b.position[1].atan2(b.position[0]))
    });
    located
}

/// The calibration's speed limits, rad/s.
fn max_speeds(drive: &Driver<'_>) -> [f64; 4] {
    core::array::from_fn(|j| drive.target.calibration().joints[j].max_speed)
}

/// Move the tip to `target`.
fn go(
    model: &ArmModel,
    drive: &mut Driver<'_>,
    target: &TipTarget,
    table_z: f64,
) -> Result<Joints> {
    let mv = plan_tip_move(model, &drive.q, target, table_z, &max_speeds(drive))?;
    drive.run(&mv)?;
    mv.end().context("empty move")
}

/// The steepest stylus pitch (from straight down to -45 deg) whose touch and approach
/// points are both reachable.
fn touch_plan(
    model: &ArmModel,
    task: &ProbeTask,
    from: &Joints,
    (x, y): (f64, f64),
) -> Option<(f64, TipTarget, TipTarget)> {
    let top_z = task.table_z + CANDY_HEIGHT_M;
    let az = y.atan2(x);
    [-90.0f64, -80.0, -70.0, -60.0, -50.0, -45.0]
        .into_iter()
        .find_map(|deg| {
            let pitch = deg.to_radians();
            let axis = Vector3::new(az.cos() * pitch.cos(), az.sin() * pitch.cos(), pitch.sin());
            let touch = TipTarget::new(x, y, top_z, pitch);
            let above = touch.position - axis * task.approach;
            let approach = TipTarget::new(above.x, above.y, above.z, pitch);
            let ok = |t: &TipTarget| {
                ik_closest(model, t, from)
                    .ok()
                    .and_then(|s| s.valid().ok())
                    .is_some()
            };
            (ok(&touch) && ok(&approach)).then_some((pitch, touch, approach))
        })
}

/// Approach, touch (the sag corrected), retract, and score the touch.
fn touch(
    model: &ArmModel,
    drive: &mut Driver<'_>,
    eyes: &Eyes<'_, '_>,
    l: &Located,
) -> Result<Touch> {
    let task = eyes.task;
    let (x, y) = (l.position[0], l.position[1]);
    let Some((pitch, touch, approach)) = touch_plan(model, task, &drive.q, (x, y)) else {
        return Ok(Touch {
            target: l.position,
            pitch: f64::NAN,
            tip: [f64::NAN; 3],
            nearest: None,
            horizontal_error_mm: f64::NAN,
            error_mm: f64::NAN,
            hit: false,
            skipped: Some("out of reach with a pitch between -90 and -45 deg".to_owned()),
        });
    };
    go(model, drive, &approach, task.table_z)?;
    let q_touch = go(model, drive, &touch, task.table_z)?;
    // The servos sag under the arm's weight: correct the goal twice by the encoders.
    let (_, m) = drive.settle(model, &q_touch, 2, task.hold)?;
    let tip = forward(model, &m.position).stylus(model).translation.vector;
    go(model, drive, &approach, task.table_z)?;
    let top_z = task.table_z + CANDY_HEIGHT_M;
    let nearest = eyes
        .truth
        .iter()
        .enumerate()
        .map(|(i, c)| (i, (c.centre.x - tip.x).hypot(c.centre.y - tip.y)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let (nearest, horiz, err, hit) = match nearest {
        // Without ground truth: how well the tip reached the located candy.
        None if eyes.camera.is_some() => {
            let top = Vector3::new(x, y, top_z);
            (
                None,
                (tip.x - x).hypot(tip.y - y) * 1000.0,
                (tip - top).norm() * 1000.0,
                false,
            )
        }
        Some((i, dh)) => {
            let c = &eyes.truth[i];
            let top = Vector3::new(c.centre.x, c.centre.y, top_z);
            (
                Some((i, c.colour.name().to_owned())),
                dh * 1000.0,
                (tip - top).norm() * 1000.0,
                dh < HIT_RADIUS_M && c.colour == CandyColour::Red,
            )
        }
        None => (None, f64::NAN, f64::NAN, false),
    };
    Ok(Touch {
        target: l.position,
        pitch,
        tip: [tip.x, tip.y, tip.z],
        nearest,
        horizontal_error_mm: horiz,
        error_mm: err,
        hit,
        skipped: None,
    })
}

/// The report's scores: the red candies missed, the wrong touches, the touch errors.
fn score(eyes: &Eyes<'_, '_>, touches: &[Touch]) -> (Vec<(usize, [f64; 3])>, usize, f64, f64) {
    let truth = &eyes.truth;
    let missed = truth
        .iter()
        .enumerate()
        .filter(|(i, c)| {
            c.colour == CandyColour::Red
                && !touches
                    .iter()
                    .any(|t| t.hit && t.nearest.as_ref().is_some_and(|(n, _)| n == i))
        })
        .map(|(i, c)| (i, [c.centre.x, c.centre.y, c.centre.z]))
        .collect();
    let hits: Vec<f64> = touches
        .iter()
        .filter(|t| t.hit)
        .map(|t| t.error_mm)
        .collect();
    let wrong = touches
        .iter()
        .filter(|t| t.skipped.is_none() && !t.hit)
        .count();
    let max = hits.iter().copied().fold(0.0, f64::max);
    let mean = if hits.is_empty() {
        0.0
    } else {
        hits.iter().sum::<f64>() / hits.len() as f64
    };
    (missed, wrong, max, mean)
}

/// Run the see-and-touch loop with `drive`. Plots (camera images with detections, a map)
/// go to `plots_dir` when given; a `camera` replaces the rendered scene (no ground truth).
///
/// # Errors
/// A view or touch that cannot be planned or run, a picture that cannot be taken, a
/// recording that cannot be written, Ctrl-C.
pub fn run_probe(
    model: &ArmModel,
    task: &ProbeTask,
    drive: &mut Driver<'_>,
    plots_dir: Option<&Path>,
    camera: Option<CameraSource<'_>>,
) -> Result<ProbeReport> {
    let task = task.validate()?;
    let task = &task;
    // A real camera sees a real table: there is no ground truth to score against.
    let truth = if camera.is_some() {
        Vec::new()
    } else {
        random_scene(task)?
    };
    let intr = camera
        .as_ref()
        .map_or_else(Intrinsics::c270, |c| c.intrinsics);
    let (views, unseen) = plan_views(model, task, &intr)?;
    let mut eyes = Eyes {
        task,
        truth,
        intr,
        camera,
        views: views.len(),
    };
    let mut detections = Vec::new();
    let mut per_view = Vec::new();
    for (k, view) in views.iter().enumerate() {
        let found = look(model, drive, &mut eyes, (k, view), plots_dir)?;
        per_view.push(found.len());
        detections.extend(found);
    }
    let located = merge(&detections);
    let mut touches = Vec::new();
    for l in &located {
        touches.push(touch(model, drive, &eyes, l)?);
    }
    let (missed, wrong, max_error_mm, mean_error_mm) = score(&eyes, &touches);
    if let Some(dir) = plots_dir {
        write_map(dir, &eyes.truth, &touches, task)?;
    }
    Ok(ProbeReport {
        seed: task.seed,
        candies: eyes.truth.len(),
        reds: eyes
            .truth
            .iter()
            .filter(|c| c.colour == CandyColour::Red)
            .count(),
        views: views.len(),
        unseen_fraction: unseen,
        detections_per_view: per_view,
        located,
        touches,
        missed,
        wrong,
        max_error_mm,
        mean_error_mm,
        run_time_s: drive.t,
        ground_truth: eyes.camera.is_none(),
    })
}

/// Open the arm `spec` names, record when `out` says, and run the probe task; the arm then
/// goes to its rest pose, torque off ([`crate::tasks::target::end_run`]).
///
/// # Errors
/// As [`run_probe`], and an arm or a recording that cannot be opened.
pub fn probe(
    model: &ArmModel,
    task: &ProbeTask,
    spec: &TargetSpec,
    out: &Outputs,
    camera: Option<CameraSource<'_>>,
) -> Result<ProbeReport> {
    let task = task.validate()?;
    if spec.port.is_some() && camera.is_none() {
        bail!(
            "a real arm needs a real camera: add --camera DEV (the rendered scene only fits the simulated arm)"
        );
    }
    if let Some(p) = &out.record {
        crate::record::check_run_path(p, out.force)?;
    }
    let mut target = open_target(model, spec)?;
    let start = now_ns();
    let mut rec = crate::live::recorder(
        out.record.as_deref(),
        out.force,
        out.live.as_deref(),
        model,
        &RunInfo {
            task: "probe".to_owned(),
            command_line: out.command_line.clone(),
            calibration: target.calibration_text(),
            target: target.name(),
            settings: task.to_toml(),
        },
        start,
    )?;
    let result = Driver::new(target.as_mut(), rec.as_mut(), start, !out.fast)
        .and_then(|mut drive| run_probe(model, &task, &mut drive, out.plots.as_deref(), camera));
    if let Some(r) = rec {
        r.finish()?;
    }
    let ended = crate::tasks::target::end_run(
        model,
        target.as_mut(),
        spec,
        crate::tasks::spec::AlarmAction::default(),
    );
    let report = result?;
    ended?;
    Ok(report)
}

fn write_map(dir: &Path, truth: &[Candy], touches: &[Touch], cfg: &ProbeTask) -> Result<()> {
    let mm = |v: f64| v * 1000.0;
    let s = &cfg.sector;
    let mut outline = Vec::new();
    for k in 0..=40 {
        let a = -s.half_angle + 2.0 * s.half_angle * f64::from(k) / 40.0;
        outline.push((mm(s.r_max * a.cos()), mm(s.r_max * a.sin())));
    }
    for k in (0..=40).rev() {
        let a = -s.half_angle + 2.0 * s.half_angle * f64::from(k) / 40.0;
        outline.push((mm(s.r_min * a.cos()), mm(s.r_min * a.sin())));
    }
    outline.push(outline[0]);
    let pts = |red: bool| -> Vec<(f64, f64)> {
        truth
            .iter()
            .filter(|c| (c.colour == CandyColour::Red) == red)
            .map(|c| (mm(c.centre.x), mm(c.centre.y)))
            .collect()
    };
    let mut fig = Figure::new(
        "probe_map",
        "Problem 11b: candies on the table and where the stylus touched",
        "x0, mm",
        "y0, mm",
    )
    .with(Series::line("red candies (truth)", pts(true)).with_mark(plots::Mark::Points))
    .with(Series::line("other candies (truth)", pts(false)).with_mark(plots::Mark::Crosses))
    .with(
        Series::line(
            "measured tip at each touch",
            touches
                .iter()
                .filter(|t| t.skipped.is_none())
                .map(|t| (mm(t.tip[0]), mm(t.tip[1])))
                .collect(),
        )
        .with_mark(plots::Mark::Crosses),
    )
    .with(Series::line("probe area", outline).with_mark(plots::Mark::Reference));
    fig.equal_aspect = true;
    plots::save(&fig, dir)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_fill_the_sector_without_overlaps() {
        let cfg = ProbeTask {
            seed: 3,
            candies: 30,
            ..ProbeTask::default()
        };
        let s = random_scene(&cfg).unwrap();
        assert_eq!(s.len(), 30);
        let reds = s.iter().filter(|c| c.colour == CandyColour::Red).count();
        // About the asked share of red.
        let want = 30.0 * cfg.red_fraction;
        assert!((reds as f64 - want).abs() <= 1.0, "{reds} red of 30");
        for (i, a) in s.iter().enumerate() {
            assert!(cfg.sector.contains(a.centre.x, a.centre.y, 0.0));
            assert!((a.centre.z - 0.002).abs() < 1e-12);
            for b in &s[i + 1..] {
                assert!((a.centre - b.centre).norm() >= CANDY_DIAMETER_M - 1e-12);
            }
        }
        // The same seed gives the same scene; another seed another one.
        assert_eq!(random_scene(&cfg).unwrap(), s);
        let other = random_scene(&ProbeTask { seed: 4, ..cfg }).unwrap();
        assert_ne!(other, s);
    }

    #[test]
    fn the_views_see_the_whole_area_within_the_limits() {
        let m = ArmModel::dtu();
        let intr = Intrinsics::c270();
        let (views, unseen) = plan_views(&m, &ProbeTask::default(), &intr).unwrap();
        assert!(unseen < 1e-9, "unseen {unseen}");
        assert!(views.len() >= 2, "one picture cannot hold the whole area");
        let s = Sector::course();
        for v in &views {
            m.check_limits(&v.q).unwrap();
            // Every view looks down at the table.
            let axis = v.camera.rotation * Vector3::z();
            assert!(axis.z < -0.4, "{axis:?}");
            // ... from above the table, over the probe area's neighbourhood.
            let c = v.camera.translation.vector;
            assert!(c.z > 0.05 && s.contains(c.x, c.y, 0.06), "{c:?}");
        }
    }

    #[test]
    fn probe_settings_are_checked_by_name() {
        let e = ProbeTask {
            candies: 0,
            ..ProbeTask::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("candies (--candies)"), "{e}");
        let e = crate::tasks::spec::toml_refusal::<ProbeTask>("seed = 3\ncandys = 4");
        assert!(e.contains("candys"), "{e}");
        let t: ProbeTask = toml::from_str(&ProbeTask::default().to_toml()).unwrap();
        assert_eq!(t, ProbeTask::default());
    }

    #[test]
    fn too_many_candies_are_refused() {
        let cfg = ProbeTask {
            candies: 500,
            ..ProbeTask::default()
        };
        let e = random_scene(&cfg).unwrap_err();
        assert!(format!("{e}").contains("fewer"), "{e}");
    }
}
