//! Synthetic scenes: candies on the table, and checkerboards, as the camera sees them.
//!
//! Candies are lentils (oblate spheroids, 11 mm across, 4 mm high by default) lying on the
//! table plane at random non-overlapping positions, lit by a point light (Lambert shading,
//! optional specular highlight and cast shadows), with a brightness gradient across the
//! table, Gaussian sensor noise and optional blur. Every image is drawn through the same
//! [`Intrinsics`] (distortion included) from any camera pose, and comes with the ground
//! truth. Everything is seeded: the same config gives the same image, byte for byte.

use nalgebra::{Point2, Point3, Unit, Vector2, Vector3};
use opencv::core::{self as cvcore, Mat, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::camera::{Intrinsics, world_to_pixels};
use crate::error::{Error, Result, finite};
use crate::image::{Image, PixelFormat};
use arm_core::Pose;

/// The colours of a tube of Smarties.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CandyColour {
    /// The one to find.
    Red,
    /// The usual false positive on the low hue side.
    Orange,
    /// Yellow.
    Yellow,
    /// Green.
    Green,
    /// Blue.
    Blue,
    /// Dark, with a hue close to red's.
    Brown,
    /// The usual false positive near H = 180.
    Pink,
    /// Purple (Smarties' violet, Skittles' grape).
    Purple,
}

impl CandyColour {
    /// Every colour.
    pub const ALL: [CandyColour; 8] = [
        CandyColour::Red,
        CandyColour::Orange,
        CandyColour::Yellow,
        CandyColour::Green,
        CandyColour::Blue,
        CandyColour::Brown,
        CandyColour::Pink,
        CandyColour::Purple,
    ];

    /// Diffuse reflectance (R, G, B), 0..1.
    #[must_use]
    pub fn albedo_rgb(self) -> [f64; 3] {
        match self {
            CandyColour::Red => [0.78, 0.06, 0.05],
            CandyColour::Orange => [0.95, 0.38, 0.04],
            CandyColour::Yellow => [0.95, 0.78, 0.08],
            CandyColour::Green => [0.15, 0.55, 0.12],
            CandyColour::Blue => [0.08, 0.25, 0.70],
            CandyColour::Brown => [0.30, 0.22, 0.17],
            CandyColour::Pink => [0.95, 0.45, 0.65],
            CandyColour::Purple => [0.30, 0.10, 0.35],
        }
    }

    /// Lower-case name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            CandyColour::Red => "red",
            CandyColour::Orange => "orange",
            CandyColour::Yellow => "yellow",
            CandyColour::Green => "green",
            CandyColour::Blue => "blue",
            CandyColour::Brown => "brown",
            CandyColour::Pink => "pink",
            CandyColour::Purple => "purple",
        }
    }

    /// The colour of a lower-case name (`"red"`, `"purple"`, ...).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// One candy of the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candy {
    /// Colour.
    pub colour: CandyColour,
    /// Centre of the lentil in the base frame, m (its z is the table plus half its height).
    pub centre: Point3<f64>,
}

/// How to draw a scene. [`SceneConfig::new`] gives sensible defaults for a pose.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneConfig {
    /// Seed of every random choice (positions, colours, light, noise).
    pub seed: u64,
    /// The camera model the image is drawn through.
    pub intrinsics: Intrinsics,
    /// Pose of the optical frame in the base frame, m.
    pub camera: Pose,
    /// Height of the table plane, m.
    pub table_z: f64,
    /// Candy diameter, m.
    pub candy_diameter_m: f64,
    /// Candy height, m.
    pub candy_height_m: f64,
    /// How many candies to place at random (fewer when they do not fit in view).
    pub n_candies: usize,
    /// Colours that every scene holds at least once, placed first.
    pub required: Vec<CandyColour>,
    /// Pairs of touching red candies, placed first.
    pub touching_red_pairs: usize,
    /// Groups of touching candies of one colour (red every second group), placed after
    /// the pairs: pairs, rows of 3..5 and clusters of 3..10; about one in four is laid
    /// across the frame's border (only candies whose centre is in view are kept).
    pub touching_groups: usize,
    /// Smallest gap between candies that do not touch, m.
    pub min_gap_m: f64,
    /// Candy centres project at least this far inside the image border, px.
    pub margin_px: f64,
    /// Brightness change across 10 cm of table along a random direction, fraction
    /// (0 = even light; 0.5 = one side half as bright as the other).
    pub light_gradient: f64,
    /// Overall brightness (1 = a well-exposed table; 0.4 = a dim room; 1.3 = over-exposed,
    /// clipping the brightest channel).
    pub exposure: f64,
    /// Strength of the specular highlight (0 = matte).
    pub specular: f64,
    /// Whether candies cast shadows on the table.
    pub shadows: bool,
    /// Standard deviation of the sensor noise, grey levels (0..255).
    pub noise_sigma: f64,
    /// Standard deviation of a Gaussian blur, px (0 = sharp).
    pub blur_sigma_px: f64,
    /// Explicit candies to draw instead of random ones.
    pub candies: Option<Vec<Candy>>,
    /// Pen marks drawn on the table ([`crate::marks`]).
    pub marks: Vec<crate::marks::Mark>,
}

impl SceneConfig {
    /// Defaults: the C270 model, the table at z = 0, 18 Smarties with red, pink, orange
    /// and brown always present, uneven light (30 % gradient), highlights, shadows, noise
    /// sigma 3.
    #[must_use]
    pub fn new(seed: u64, camera: Pose) -> Self {
        SceneConfig {
            seed,
            intrinsics: Intrinsics::c270(),
            camera,
            table_z: 0.0,
            candy_diameter_m: 0.011,
            candy_height_m: 0.004,
            n_candies: 18,
            required: vec![
                CandyColour::Red,
                CandyColour::Red,
                CandyColour::Pink,
                CandyColour::Orange,
                CandyColour::Brown,
            ],
            touching_red_pairs: 0,
            touching_groups: 0,
            min_gap_m: 0.001,
            margin_px: 40.0,
            light_gradient: 0.3,
            exposure: 1.0,
            specular: 0.5,
            shadows: true,
            noise_sigma: 3.0,
            blur_sigma_px: 0.0,
            candies: None,
            marks: Vec::new(),
        }
    }

    fn validate(&self) -> Result<()> {
        self.intrinsics.validate()?;
        let positive = [
            ("candy_diameter_m", self.candy_diameter_m),
            ("candy_height_m", self.candy_height_m),
        ];
        let non_negative = [
            ("min_gap_m", self.min_gap_m),
            ("margin_px", self.margin_px),
            ("light_gradient", self.light_gradient),
            ("exposure", self.exposure),
            ("specular", self.specular),
            ("noise_sigma", self.noise_sigma),
            ("blur_sigma_px", self.blur_sigma_px),
        ];
        finite("table_z", self.table_z)?;
        for (what, v) in positive.into_iter().chain(non_negative) {
            finite(what, v)?;
        }
        for v in self
            .camera
            .translation
            .vector
            .iter()
            .chain(self.camera.rotation.matrix().iter())
        {
            finite("camera pose", *v)?;
        }
        let invalid = |what, v: f64, hint| {
            Err(Error::InvalidParameter {
                what,
                value: format!("{v}"),
                hint,
            })
        };
        for (what, v) in positive {
            if v <= 0.0 {
                return invalid(what, v, "must be > 0");
            }
        }
        for (what, v) in non_negative {
            if v < 0.0 {
                return invalid(what, v, "must be >= 0");
            }
        }
        check_render_size(&self.intrinsics)?;
        let n = self.candies.as_ref().map_or(self.n_candies, Vec::len);
        if n > 10_000
            || self.required.len() > 10_000
            || self.touching_red_pairs > 5_000
            || self.touching_groups > 1_000
        {
            return Err(Error::InvalidParameter {
                what: "candy count",
                value: format!("{n}"),
                hint: "draw at most 10000 candies",
            });
        }
        if self.camera.translation.vector.z <= self.table_z + self.candy_height_m {
            return Err(Error::InvalidParameter {
                what: "camera height",
                value: format!("{} m", self.camera.translation.vector.z),
                hint: "the camera must be above the table and the candies",
            });
        }
        Ok(())
    }
}

/// The renderer draws frames of at most 4096 x 4096 px (it holds a ray per pixel).
fn check_render_size(intr: &Intrinsics) -> Result<()> {
    if intr.width > 4096 || intr.height > 4096 {
        return Err(Error::InvalidParameter {
            what: "rendered image size",
            value: format!("{}x{}", intr.width, intr.height),
            hint: "the renderer draws at most 4096x4096 px",
        });
    }
    Ok(())
}

/// A rendered scene: the image (BGR) and what is in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The camera image, BGR, `intrinsics.width` x `intrinsics.height`.
    pub image: Image,
    /// Every candy drawn (all lie in view unless given explicitly).
    pub candies: Vec<Candy>,
}

/// Renders a scene: random candies (or `cfg.candies`) seen by `cfg.camera`.
///
/// # Errors
/// [`Error::InvalidParameter`] for bad settings, a camera below the table, or a view that
/// does not show the table at all.
pub fn render_scene(cfg: &SceneConfig) -> Result<Scene> {
    cfg.validate()?;
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let candies = match &cfg.candies {
        Some(c) => c.clone(),
        None => place_candies(cfg, &mut rng)?,
    };
    let image = draw(cfg, &candies, &mut rng)?;
    Ok(Scene { image, candies })
}

fn place_candies(cfg: &SceneConfig, rng: &mut StdRng) -> Result<Vec<Candy>> {
    let intr = &cfg.intrinsics;
    let zc = cfg.table_z + cfg.candy_height_m / 2.0;
    let (w, h) = (f64::from(intr.width), f64::from(intr.height));
    let m = cfg.margin_px.min(w / 2.0 - 1.0).min(h / 2.0 - 1.0).max(0.0);
    let diam = cfg.candy_diameter_m;
    let mut out: Vec<Candy> = Vec::new();
    // A random table point whose centre projects inside the margins.
    let sample = |rng: &mut StdRng| -> Option<Point3<f64>> {
        let px = Point2::new(rng.random_range(m..w - m), rng.random_range(m..h - m));
        crate::camera::pixels_to_plane(intr, &cfg.camera, &[px], zc)
            .ok()
            .and_then(|v| v.first().copied())
    };
    let in_view = |p: &Point3<f64>| -> bool {
        world_to_pixels(intr, &cfg.camera, &[*p])
            .ok()
            .and_then(|v| v.first().copied())
            .is_some_and(|q| q.x >= m && q.x <= w - m && q.y >= m && q.y <= h - m)
    };
    let free = |out: &[Candy], p: &Point3<f64>, gap: f64| {
        out.iter()
            .all(|c| (c.centre.xy() - p.xy()).norm() >= diam + gap)
    };
    let tries = 400;
    for _ in 0..cfg.touching_red_pairs {
        for _ in 0..tries {
            let Some(a) = sample(rng) else { continue };
            let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            // 0.1 mm apart: touching in any image.
            let b = a + Vector3::new(ang.cos(), ang.sin(), 0.0) * (diam + 0.0001);
            if in_view(&b) && free(&out, &a, cfg.min_gap_m) && free(&out, &b, cfg.min_gap_m) {
                out.push(Candy {
                    colour: CandyColour::Red,
                    centre: a,
                });
                out.push(Candy {
                    colour: CandyColour::Red,
                    centre: b,
                });
                break;
            }
        }
    }
    for g in 0..cfg.touching_groups {
        let colour = if g % 2 == 0 {
            CandyColour::Red
        } else {
            CandyColour::ALL[rng.random_range(1..CandyColour::ALL.len())]
        };
        for _ in 0..tries {
            let at_border = rng.random_bool(0.25);
            let anchor = if at_border {
                let px = Point2::new(rng.random_range(0.0..w), rng.random_range(0.0..h));
                crate::camera::pixels_to_plane(intr, &cfg.camera, &[px], zc)
                    .ok()
                    .and_then(|v| v.first().copied())
            } else {
                sample(rng)
            };
            let Some(a) = anchor else { continue };
            let group: Vec<Point3<f64>> = group_layout(rng, diam + 0.0001)
                .into_iter()
                .map(|d| a + Vector3::new(d.x, d.y, 0.0))
                .collect();
            let visible = |p: &Point3<f64>| {
                world_to_pixels(intr, &cfg.camera, &[*p])
                    .ok()
                    .and_then(|v| v.first().copied())
                    .is_some_and(|q| q.x >= 0.0 && q.x < w && q.y >= 0.0 && q.y < h)
            };
            let kept: Vec<Point3<f64>> = group
                .into_iter()
                .filter(|p| if at_border { visible(p) } else { in_view(p) })
                .collect();
            if kept.is_empty() || !kept.iter().all(|p| free(&out, p, cfg.min_gap_m)) {
                continue;
            }
            out.extend(kept.into_iter().map(|centre| Candy { colour, centre }));
            break;
        }
    }
    let mut colours: Vec<CandyColour> = cfg.required.clone();
    while colours.len() + out.len() < cfg.n_candies.max(cfg.required.len() + out.len()) {
        colours.push(CandyColour::ALL[rng.random_range(0..CandyColour::ALL.len())]);
    }
    for colour in colours {
        for _ in 0..tries {
            let Some(p) = sample(rng) else { continue };
            if free(&out, &p, cfg.min_gap_m) {
                out.push(Candy { colour, centre: p });
                break;
            }
        }
    }
    if out.is_empty() && (cfg.n_candies > 0 || !cfg.required.is_empty()) {
        return Err(Error::InvalidParameter {
            what: "camera pose",
            value: format!("{:?}", cfg.camera.translation.vector),
            hint: "the camera must see the table to place candies",
        });
    }
    Ok(out)
}

/// Offsets (table plane, m) of the candies of one touching group, `pitch` apart: a pair,
/// a row of 3..5, or a cluster of 3..10 on a hexagonal lattice, at a random angle.
fn group_layout(rng: &mut StdRng, pitch: f64) -> Vec<Vector2<f64>> {
    let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let (u, v) = (
        Vector2::new(ang.cos(), ang.sin()),
        Vector2::new(-ang.sin(), ang.cos()),
    );
    let pts: Vec<Vector2<f64>> = match rng.random_range(0..3) {
        0 => vec![Vector2::zeros(), Vector2::new(1.0, 0.0)],
        1 => (0..rng.random_range(3..=5))
            .map(|i| Vector2::new(f64::from(i), 0.0))
            .collect(),
        _ => {
            let k = rng.random_range(3..=10);
            let mut lattice: Vec<Vector2<f64>> = (-3..=3)
                .flat_map(|j| {
                    (-3..=3).map(move |i| {
                        Vector2::new(
                            f64::from(i) + 0.5 * f64::from(j),
                            f64::from(j) * 0.75f64.sqrt(),
                        )
                    })
                })
                .collect();
            lattice.sort_by(|a, b| a.norm().total_cmp(&b.norm()).then(a.x.total_cmp(&b.x)));
            lattice.truncate(k);
            lattice
        }
    };
    pts.into_iter()
        .map(|p| (u * p.x + v * p.y) * pitch)
        .collect()
}

/// Viewing directions (base frame, unnormalised: optical z = 1) of every pixel centre.
fn pixel_rays(intr: &Intrinsics, cam: &Pose) -> Result<Vec<Vector3<f64>>> {
    let (w, h) = (intr.width as usize, intr.height as usize);
    let r = cam.rotation;
    let mut rays = Vec::with_capacity(w * h);
    if intr.is_ideal() {
        for y in 0..h {
            for x in 0..w {
                #[allow(clippy::cast_precision_loss, reason = "pixel indices < 2^15")]
                let n = Vector3::new(
                    (x as f64 - intr.cx) / intr.fx,
                    (y as f64 - intr.cy) / intr.fy,
                    1.0,
                );
                rays.push(r * n);
            }
        }
    } else {
        let mut px = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                #[allow(clippy::cast_precision_loss, reason = "pixel indices < 2^15")]
                px.push(Point2::new(x as f64, y as f64));
            }
        }
        for n in intr.undistort(&px)? {
            rays.push(r * Vector3::new(n.x, n.y, 1.0));
        }
    }
    Ok(rays)
}

/// Ray parameter of the first hit of `o + t d` with the spheroid of semi-axes
/// `(a, a, b)` centred at `c`, if any in front.
fn hit_spheroid(o: &Point3<f64>, d: &Vector3<f64>, c: &Point3<f64>, a: f64, b: f64) -> Option<f64> {
    let oc = o - c;
    let op = Vector3::new(oc.x / a, oc.y / a, oc.z / b);
    let dp = Vector3::new(d.x / a, d.y / a, d.z / b);
    let qa = dp.dot(&dp);
    let qb = op.dot(&dp);
    let qc = op.dot(&op) - 1.0;
    let disc = qb * qb - qa * qc;
    if disc < 0.0 {
        return None;
    }
    let t = (-qb - disc.sqrt()) / qa;
    (t > 1e-9).then_some(t)
}

fn draw(cfg: &SceneConfig, candies: &[Candy], rng: &mut StdRng) -> Result<Image> {
    let intr = &cfg.intrinsics;
    let (w, h) = (intr.width as usize, intr.height as usize);
    let cam = &cfg.camera;
    let o = Point3::from(cam.translation.vector);
    let rays = pixel_rays(intr, cam)?;
    let a = cfg.candy_diameter_m / 2.0;
    let b = cfg.candy_height_m / 2.0;

    // Light: a point source 30-50 cm above the middle of the view, off to one side.
    let centre =
        crate::camera::pixels_to_plane(intr, cam, &[Point2::new(intr.cx, intr.cy)], cfg.table_z)
            .ok()
            .and_then(|v| v.first().copied())
            .unwrap_or(Point3::new(o.x, o.y, cfg.table_z));
    let light = centre
        + Vector3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            rng.random_range(0.3..0.5),
        );
    let gdir_ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let gdir = Vector2::new(gdir_ang.cos(), gdir_ang.sin());
    let gain = |p: &Point3<f64>| -> f64 {
        let s = (p.xy() - centre.xy()).dot(&gdir) / 0.1;
        (1.0 + cfg.light_gradient * s.clamp(-1.0, 1.0) * 0.5).max(0.05)
    };
    let table_rgb = [0.86, 0.85, 0.82];
    let ambient = 0.35;
    let diffuse = 0.65;
    let ink = crate::marks::Ink::new(&cfg.marks)?;

    // Nearest candy hit per pixel, searching only each candy's box in the image.
    let mut depth = vec![f64::INFINITY; w * h];
    let mut which = vec![u16::MAX; w * h];
    for (k, c) in candies.iter().enumerate() {
        let corners: Vec<Point3<f64>> = (0..8)
            .map(|i| {
                let sx = if i & 1 == 0 { -a } else { a };
                let sy = if i & 2 == 0 { -a } else { a };
                let sz = if i & 4 == 0 { -b } else { b };
                c.centre + Vector3::new(sx, sy, sz)
            })
            .collect();
        let (x0, x1, y0, y1) = match world_to_pixels(intr, cam, &corners) {
            Ok(px) => {
                let xs = px.iter().map(|p| p.x);
                let ys = px.iter().map(|p| p.y);
                let x0 = xs.clone().fold(f64::INFINITY, f64::min) - 3.0;
                let x1 = xs.fold(f64::NEG_INFINITY, f64::max) + 3.0;
                let y0 = ys.clone().fold(f64::INFINITY, f64::min) - 3.0;
                let y1 = ys.fold(f64::NEG_INFINITY, f64::max) + 3.0;
                (x0, x1, y0, y1)
            }
            // Partly behind the camera: search the whole image.
            Err(_) => (0.0, w as f64, 0.0, h as f64),
        };
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "clamped to the image"
        )]
        let clampi = |v: f64, hi: usize| -> usize { v.clamp(0.0, hi as f64) as usize };
        for y in clampi(y0, h)..clampi(y1, h) {
            for x in clampi(x0, w)..clampi(x1, w) {
                let i = y * w + x;
                if let Some(t) = hit_spheroid(&o, &rays[i], &c.centre, a, b) {
                    if t < depth[i] {
                        depth[i] = t;
                        #[allow(
                            clippy::cast_possible_truncation,
                            reason = "at most a few hundred candies"
                        )]
                        let kk = k as u16;
                        which[i] = kk;
                    }
                }
            }
        }
    }

    let mut buf = vec![0f32; w * h * 3];
    for i in 0..w * h {
        let d = rays[i];
        let (rgb, shade) = if which[i] != u16::MAX {
            let c = &candies[usize::from(which[i])];
            let p = o + d * depth[i];
            let q = p - c.centre;
            let n = Unit::new_normalize(Vector3::new(q.x / (a * a), q.y / (a * a), q.z / (b * b)));
            let l = Unit::new_normalize(light - p);
            let v = Unit::new_normalize(o - p);
            let lambert = n.dot(&l).max(0.0);
            let hv = Unit::new_normalize(l.into_inner() + v.into_inner());
            let spec = cfg.specular * n.dot(&hv).max(0.0).powi(60);
            let g = gain(&p);
            let base = c.colour.albedo_rgb();
            let s = (ambient + diffuse * lambert) * g;
            (
                [base[0] * s + spec, base[1] * s + spec, base[2] * s + spec],
                1.0,
            )
        } else if d.z < 0.0 {
            let t = (cfg.table_z - o.z) / d.z;
            let p = o + d * t;
            let l = Unit::new_normalize(light - p);
            let mut lit = l.z.max(0.0);
            if cfg.shadows {
                let dl = light - p;
                for c in candies {
                    if (c.centre.xy() - p.xy()).norm() < 0.03
                        && hit_spheroid(&p, &dl, &c.centre, a, b).is_some_and(|t| t < 1.0)
                    {
                        lit = 0.0;
                        break;
                    }
                }
            }
            let s = (ambient + diffuse * lit) * gain(&p);
            // A pixel's footprint on the table: its distance over the focal length.
            let footprint = t * d.norm() / intr.fx;
            (ink.table_rgb(&p, footprint, table_rgb), s)
        } else {
            // Above the horizon: a dim wall.
            ([0.2, 0.2, 0.2], 1.0)
        };
        // BGR, 0..255.
        for ch in 0..3 {
            #[allow(clippy::cast_possible_truncation, reason = "pixel values")]
            let v = (rgb[2 - ch] * shade * cfg.exposure * 255.0) as f32;
            buf[i * 3 + ch] = v;
        }
    }
    finish(buf, w, h, cfg.noise_sigma, cfg.blur_sigma_px, rng)
}

/// Blur, noise, and rounding to 8 bits of a float BGR buffer.
fn finish(
    buf: Vec<f32>,
    w: usize,
    h: usize,
    noise_sigma: f64,
    blur_sigma: f64,
    rng: &mut StdRng,
) -> Result<Image> {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_possible_wrap,
        reason = "validated sizes < 2^15"
    )]
    let (wi, hi) = (w as i32, h as i32);
    let flat = Mat::from_slice(&buf)?;
    let mut img = flat.reshape(3, hi)?.try_clone()?;
    if blur_sigma > 0.0 {
        let src = img.try_clone()?;
        imgproc::gaussian_blur(
            &src,
            &mut img,
            Size::new(0, 0),
            blur_sigma,
            blur_sigma,
            cvcore::BORDER_REFLECT,
        )?;
    }
    if noise_sigma > 0.0 {
        let mut noise =
            Mat::new_rows_cols_with_default(hi, wi, cvcore::CV_32FC3, Scalar::all(0.0))?;
        let mut cvrng = cvcore::RNG::new(rng.random::<u64>() | 1)?;
        cvrng.fill(
            &mut noise,
            cvcore::RNG_NORMAL,
            &Scalar::all(0.0),
            &Scalar::all(noise_sigma),
            false,
        )?;
        let src = img.try_clone()?;
        cvcore::add(&src, &noise, &mut img, &cvcore::no_array(), -1)?;
    }
    let mut out = Mat::default();
    img.convert_to(&mut out, cvcore::CV_8UC3, 1.0, 0.0)?;
    let mut image = Image::from_mat(&out)?;
    image.format = PixelFormat::Bgr;
    Ok(image)
}

/// A planar checkerboard: `cols` x `rows` inner corners, squares of `square_m` metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Checkerboard {
    /// Inner corners along a row (OpenCV's pattern width).
    pub cols: u32,
    /// Inner corners along a column (OpenCV's pattern height).
    pub rows: u32,
    /// Side of a square, m.
    pub square_m: f64,
}

impl Checkerboard {
    /// Inner corner positions in the board frame (row by row, z = 0), m: OpenCV's order.
    #[must_use]
    pub fn object_points(&self) -> Vec<Point3<f64>> {
        let mut v = Vec::with_capacity((self.cols * self.rows) as usize);
        for j in 0..self.rows {
            for i in 0..self.cols {
                v.push(Point3::new(
                    f64::from(i) * self.square_m,
                    f64::from(j) * self.square_m,
                    0.0,
                ));
            }
        }
        v
    }
}

/// Renders a checkerboard whose frame (origin at the first inner corner, x along a row,
/// z out of the board) has the pose `board_in_camera` in the optical frame. White margin
/// of one square around the squares, grey beyond; 4x4 supersampling; noise as in scenes.
///
/// # Errors
/// [`Error::InvalidParameter`] for a bad board or intrinsics.
pub fn render_checkerboard(
    intr: &Intrinsics,
    board: &Checkerboard,
    board_in_camera: &Pose,
    noise_sigma: f64,
    seed: u64,
) -> Result<Image> {
    intr.validate()?;
    check_render_size(intr)?;
    finite("square_m", board.square_m)?;
    finite("noise_sigma", noise_sigma)?;
    if board.cols < 2 || board.rows < 2 || board.square_m <= 0.0 || noise_sigma < 0.0 {
        return Err(Error::InvalidParameter {
            what: "checkerboard",
            value: format!("{board:?}, noise {noise_sigma}"),
            hint: "need >= 2x2 inner corners, square_m > 0 and noise >= 0",
        });
    }
    let (w, h) = (intr.width as usize, intr.height as usize);
    // Work in the board frame: camera centre and ray directions.
    let inv = board_in_camera.inverse();
    let o = inv * Point3::origin();
    let rays = pixel_rays(intr, &Pose::identity())?;
    let s = board.square_m;
    let (nx, ny) = (f64::from(board.cols), f64::from(board.rows));
    let sub = 4;
    let mut buf = vec![0f32; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut acc = 0.0;
            for sy in 0..sub {
                for sx in 0..sub {
                    let du = (f64::from(sx) + 0.5) / f64::from(sub) - 0.5;
                    let dv = (f64::from(sy) + 0.5) / f64::from(sub) - 0.5;
                    let dc = rays[i] + Vector3::new(du / intr.fx, dv / intr.fy, 0.0);
                    let d = inv.rotation * dc;
                    let val = if d.z.abs() < 1e-12 {
                        0.5
                    } else {
                        let t = -o.z / d.z;
                        if t <= 0.0 {
                            0.5
                        } else {
                            let p = o + d * t;
                            let (u, v) = (p.x / s, p.y / s);
                            if u < -1.0 || v < -1.0 || u > nx || v > ny {
                                if u < -2.0 || v < -2.0 || u > nx + 1.0 || v > ny + 1.0 {
                                    0.5
                                } else {
                                    0.92
                                }
                            } else {
                                #[allow(clippy::cast_possible_truncation, reason = "bounded")]
                                let parity = (u.floor() as i64 + v.floor() as i64).rem_euclid(2);
                                if parity == 0 { 0.08 } else { 0.92 }
                            }
                        }
                    };
                    acc += val;
                }
            }
            #[allow(clippy::cast_possible_truncation, reason = "pixel values")]
            let g = (acc / f64::from(sub * sub) * 255.0) as f32;
            buf[i * 3] = g;
            buf[i * 3 + 1] = g;
            buf[i * 3 + 2] = g;
        }
    }
    let mut rng = StdRng::seed_from_u64(seed);
    finish(buf, w, h, noise_sigma, 0.0, &mut rng)
}
