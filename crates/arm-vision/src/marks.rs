//! Pen marks on the table: lines and rings drawn by the renderer ([`crate::scene`]) and
//! found again in a camera image with the camera pose known.
//!
//! Every length here is a multiple of the pen's width, in metres on the table or in pixels
//! through the camera geometry ([`width_px`]); nothing is a pixel constant fitted to images.

use nalgebra::{Point2, Point3, Vector2};
use opencv::core::{self as cvcore, Mat, Point, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

use crate::camera::{Intrinsics, pixels_to_plane};
use crate::error::{Error, Result, finite};
use crate::image::{Image, PixelFormat};
use arm_core::Pose;

/// Diffuse reflectance (R, G, B) of the ink: a dark blue felt-tip pen.
pub const INK_RGB: [f64; 3] = [0.10, 0.12, 0.28];
/// Least darkening of the table that counts as ink, a share of the table's brightness: a
/// pen on paper takes away well over half the light (this renderer's ink: 85 %), a
/// shadow or a light gradient far less than a quarter over a few pen widths.
pub const MIN_INK_CONTRAST: f64 = 0.25;
/// Most points of one drawn line.
pub const MAX_LINE_POINTS: usize = 10_000;

/// A pen mark on the table plane (base frame x y, m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Mark {
    /// A polyline of `points_m`, `width_m` wide, with round ends.
    Line {
        /// The centreline's vertices, m.
        points_m: Vec<[f64; 2]>,
        /// Pen width, m.
        width_m: f64,
    },
    /// A circle of `radius_m` about `centre_m`, its stroke `width_m` wide.
    Ring {
        /// Centre, m.
        centre_m: [f64; 2],
        /// Radius of the stroke's middle, m.
        radius_m: f64,
        /// Pen width, m.
        width_m: f64,
    },
}

fn invalid(what: &'static str, value: String, hint: &'static str) -> Error {
    Error::InvalidParameter { what, value, hint }
}

impl Mark {
    /// Checks every number: finite, widths and radii positive, a line of 2 to
    /// [`MAX_LINE_POINTS`] points, a ring wider than its stroke.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<()> {
        match self {
            Mark::Line { points_m, width_m } => {
                if !(2..=MAX_LINE_POINTS).contains(&points_m.len()) {
                    return Err(invalid(
                        "line points_m",
                        format!("{} points", points_m.len()),
                        "a line takes 2 to 10000 points",
                    ));
                }
                for p in points_m {
                    finite("line points_m", p[0])?;
                    finite("line points_m", p[1])?;
                }
                check_width(*width_m)
            }
            Mark::Ring {
                centre_m,
                radius_m,
                width_m,
            } => {
                finite("ring centre_m", centre_m[0])?;
                finite("ring centre_m", centre_m[1])?;
                check_width(*width_m)?;
                finite("ring radius_m", *radius_m)?;
                if *radius_m <= *width_m {
                    return Err(invalid(
                        "ring radius_m",
                        format!("{radius_m} m"),
                        "must be larger than the ring's width_m",
                    ));
                }
                Ok(())
            }
        }
    }
}

fn check_width(w: f64) -> Result<()> {
    finite("width_m", w)?;
    if !(w > 0.0 && w < 0.1) {
        return Err(invalid(
            "width_m",
            format!("{w} m"),
            "a pen is between 0 and 0.1 m wide",
        ));
    }
    Ok(())
}

/// Distance from `p` to the segment `a b`.
fn segment_distance(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// Distance from `p` to the polyline `points` (m; `inf` for no points).
#[must_use]
pub fn polyline_distance(points: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let p = Vector2::from(p);
    if points.len() == 1 {
        return (p - Vector2::from(points[0])).norm();
    }
    points
        .windows(2)
        .map(|w| segment_distance(p, Vector2::from(w[0]), Vector2::from(w[1])))
        .fold(f64::INFINITY, f64::min)
}

/// The marks of a scene, indexed for the renderer: which segments lie near each cell of
/// the table.
pub struct Ink {
    segments: Vec<(Vector2<f64>, Vector2<f64>, f64)>,
    rings: Vec<(Vector2<f64>, f64, f64)>,
    cell: f64,
    grid: HashMap<(i64, i64), Vec<usize>>,
}

impl Ink {
    /// Index `marks` (checked).
    ///
    /// # Errors
    /// As [`Mark::validate`].
    pub fn new(marks: &[Mark]) -> Result<Ink> {
        let mut segments = Vec::new();
        let mut rings = Vec::new();
        let mut widest: f64 = 0.0;
        for m in marks {
            m.validate()?;
            match m {
                Mark::Line { points_m, width_m } => {
                    widest = widest.max(*width_m);
                    for w in points_m.windows(2) {
                        segments.push((Vector2::from(w[0]), Vector2::from(w[1]), *width_m));
                    }
                }
                Mark::Ring {
                    centre_m,
                    radius_m,
                    width_m,
                } => rings.push((Vector2::from(*centre_m), *radius_m, *width_m)),
            }
        }
        // Cells a few pen widths across hold few segments each.
        let cell = (4.0 * widest).max(1e-3);
        let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (k, (a, b, w)) in segments.iter().enumerate() {
            // Each segment goes into every cell its box, grown by its width, touches.
            let (lo, hi) = (a.inf(b).add_scalar(-w), a.sup(b).add_scalar(*w));
            let (i0, j0) = cell_of(lo, cell);
            let (i1, j1) = cell_of(hi, cell);
            if (i1 - i0 + 1) * (j1 - j0 + 1) > 1_000_000 {
                return Err(invalid(
                    "line points_m",
                    format!("a segment {:.3} m long", (b - a).norm()),
                    "a line's segments are at most a few hundred pen widths long",
                ));
            }
            for i in i0..=i1 {
                for j in j0..=j1 {
                    grid.entry((i, j)).or_default().push(k);
                }
            }
        }
        Ok(Ink {
            segments,
            rings,
            cell,
            grid,
        })
    }

    /// Share of a pixel covered by ink, 0..1, at the table point `p` (m), the pixel
    /// `footprint_m` across on the table (edges antialiased over one pixel).
    #[must_use]
    pub fn coverage(&self, p: &Point3<f64>, footprint_m: f64) -> f64 {
        let q = p.xy().coords;
        let f = footprint_m.max(1e-9);
        let cover = |d: f64, w: f64| ((w / 2.0 - d) / f + 0.5).clamp(0.0, 1.0);
        let mut c: f64 = 0.0;
        for (centre, r, w) in &self.rings {
            c = c.max(cover(((q - centre).norm() - r).abs(), *w));
        }
        if let Some(ks) = self.grid.get(&cell_of(q, self.cell)) {
            for &k in ks {
                let (a, b, w) = self.segments[k];
                c = c.max(cover(segment_distance(q, a, b), w));
            }
        }
        c
    }

    /// The table's reflectance `table_rgb` at `p` with the ink over it.
    #[must_use]
    pub fn table_rgb(&self, p: &Point3<f64>, footprint_m: f64, table_rgb: [f64; 3]) -> [f64; 3] {
        let c = self.coverage(p, footprint_m);
        core::array::from_fn(|i| table_rgb[i] * (1.0 - c) + INK_RGB[i] * c)
    }
}

#[allow(
    clippy::cast_possible_truncation,
    reason = "table coordinates over cells of >= 1 mm"
)]
fn cell_of(p: Vector2<f64>, cell: f64) -> (i64, i64) {
    ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
}

/// Length `length_m` on the table plane `table_z` seen at the principal point, px: the
/// scale every image length of the mark finders derives from.
///
/// # Errors
/// A camera that does not see the table at its principal point.
pub fn width_px(intr: &Intrinsics, camera: &Pose, table_z: f64, length_m: f64) -> Result<f64> {
    let c = pixels_to_plane(intr, camera, &[Point2::new(intr.cx, intr.cy)], table_z)?;
    let o = Point3::from(camera.translation.vector);
    let d = c.first().map_or(f64::NAN, |c| (c - o).norm());
    let px = length_m * intr.fx / d;
    if !(px.is_finite() && px > 0.0) {
        return Err(invalid(
            "camera pose",
            format!("{:?}", camera.translation.vector),
            "the camera must see the table",
        ));
    }
    Ok(px)
}

/// Ink of every pixel, 0 (table) .. 1 (black), against the table's own brightness
/// nearby (a grey-level closing wider than the pen erases the ink, light gradients stay),
/// and the pixels Otsu's threshold calls ink.
fn darkness(image: &Image, pen_px: f64) -> Result<(Mat, Mat)> {
    if image.format != PixelFormat::Bgr && image.format != PixelFormat::Gray {
        return Err(invalid(
            "image format",
            format!("{:?}", image.format),
            "pass a BGR or grey image",
        ));
    }
    let view = image.view()?;
    let (w, h, ch, stride) = (
        view.width(),
        view.height(),
        view.format().channels(),
        view.stride(),
    );
    let data = view.data();
    let mut gray = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let i = y * stride + x * ch;
            // ITU-R BT.601 luma of B G R.
            gray.push(if ch == 3 {
                0.114 * f32::from(data[i])
                    + 0.587 * f32::from(data[i + 1])
                    + 0.299 * f32::from(data[i + 2])
            } else {
                f32::from(data[i])
            });
        }
    }
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_possible_wrap,
        reason = "image sizes < 2^31"
    )]
    let g = Mat::from_slice(&gray)?.reshape(1, h as i32)?.try_clone()?;
    // Three pen widths: a closing must be wider than the stroke to erase it.
    #[allow(clippy::cast_possible_truncation, reason = "a few hundred px at most")]
    let k = ((3.0 * pen_px).ceil() as i32).clamp(3, 301) | 1;
    let kernel = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(k, k),
        Point::new(-1, -1),
    )?;
    let mut bg = Mat::default();
    imgproc::dilate(
        &g,
        &mut bg,
        &kernel,
        Point::new(-1, -1),
        1,
        cvcore::BORDER_REPLICATE,
        imgproc::morphology_default_border_value()?,
    )?;
    let mut bgs = Mat::default();
    imgproc::blur(
        &bg,
        &mut bgs,
        Size::new(k, k),
        Point::new(-1, -1),
        cvcore::BORDER_REPLICATE,
    )?;
    let mut ratio = Mat::default();
    cvcore::divide2(&g, &bgs, &mut ratio, 1.0, -1)?;
    let mut dark = Mat::default();
    // 1 - ratio, clipped to 0..1.
    ratio.convert_to(&mut dark, cvcore::CV_32F, -1.0, 1.0)?;
    let mut clipped = Mat::default();
    imgproc::threshold(&dark, &mut clipped, 0.0, 0.0, imgproc::THRESH_TOZERO)?;
    let mut d8 = Mat::default();
    clipped.convert_to(&mut d8, cvcore::CV_8U, 255.0, 0.0)?;
    let mut mask = Mat::default();
    let t = imgproc::threshold(
        &d8,
        &mut mask,
        0.0,
        255.0,
        imgproc::THRESH_BINARY | imgproc::THRESH_OTSU,
    )?;
    if t < 255.0 * MIN_INK_CONTRAST / 2.0 {
        // Otsu split the table's noise: no ink in the image.
        mask = Mat::zeros(d8.rows(), d8.cols(), cvcore::CV_8U)?.to_mat()?;
    }
    Ok((clipped, mask))
}

/// Ink pixels back-projected to the table, with their darkness as weight.
fn ink_points(
    image: &Image,
    intr: &Intrinsics,
    camera: &Pose,
    table_z: f64,
    pen_px: f64,
) -> Result<Vec<(Point2<f64>, f64)>> {
    let (dark, mask) = darkness(image, pen_px)?;
    let mut px = Vec::new();
    let mut wt = Vec::new();
    for y in 0..mask.rows() {
        for x in 0..mask.cols() {
            if *mask.at_2d::<u8>(y, x)? > 0 {
                px.push(Point2::new(f64::from(x), f64::from(y)));
                wt.push(f64::from(*dark.at_2d::<f32>(y, x)?));
            }
        }
    }
    let pts = pixels_to_plane(intr, camera, &px, table_z)?;
    Ok(pts.into_iter().map(|p| p.xy()).zip(wt).collect())
}

/// The centreline of the one line drawn on the table (`pen_m` wide), in order from one
/// end to the other, base frame x y (m) on the plane `table_z`, from a camera at `camera`.
/// Ink pixels are mapped to the table, seeded a pen width apart, each seed moved to the
/// ink's weighted centroid within a pen width, and the seeds ordered along the longest
/// path of their minimum spanning tree (small spurs of noise drop out).
///
/// # Errors
/// An image without ink, a camera that does not see the table.
pub fn find_line(
    image: &Image,
    intr: &Intrinsics,
    camera: &Pose,
    table_z: f64,
    pen_m: f64,
) -> Result<Vec<Point2<f64>>> {
    check_width(pen_m)?;
    let pen_px = width_px(intr, camera, table_z, pen_m)?;
    let ink = ink_points(image, intr, camera, table_z, pen_px)?;
    let grid = PointGrid::new(&ink, pen_m);
    // Seeds a pen width apart.
    let mut seeds: Vec<Point2<f64>> = Vec::new();
    let mut seed_grid = PointGrid::new(&[], pen_m);
    for (p, _) in &ink {
        if seed_grid.near(&seeds, *p, pen_m).next().is_none() {
            seed_grid.insert(seeds.len(), *p);
            seeds.push(*p);
        }
    }
    // Centroid within one pen width: a disc wider than the stroke is cut symmetrically.
    for _ in 0..3 {
        for s in &mut seeds {
            let (mut sum, mut wsum) = (Vector2::zeros(), 0.0);
            for k in grid.near_idx(&ink, *s, pen_m) {
                let (p, w) = ink[k];
                sum += p.coords * w;
                wsum += w;
            }
            if wsum > 0.0 {
                *s = Point2::from(sum / wsum);
            }
        }
    }
    if seeds.len() < 2 {
        return Err(invalid(
            "image",
            format!("{} ink seeds", seeds.len()),
            "no drawn line found in the image",
        ));
    }
    let path = longest_tree_path(&seeds);
    Ok(path.into_iter().map(|k| seeds[k]).collect())
}

/// Points in cells of one size, for neighbourhood queries.
struct PointGrid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl PointGrid {
    fn new(points: &[(Point2<f64>, f64)], cell: f64) -> Self {
        let mut g = PointGrid {
            cell,
            cells: HashMap::new(),
        };
        for (k, (p, _)) in points.iter().enumerate() {
            g.insert(k, *p);
        }
        g
    }

    fn insert(&mut self, k: usize, p: Point2<f64>) {
        self.cells
            .entry(cell_of(p.coords, self.cell))
            .or_default()
            .push(k);
    }

    fn candidates(&self, p: Point2<f64>) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = cell_of(p.coords, self.cell);
        (-1..=1)
            .flat_map(move |di| (-1..=1).map(move |dj| (i + di, j + dj)))
            .filter_map(|c| self.cells.get(&c))
            .flatten()
            .copied()
    }

    /// Indices of `points` within `r` (<= the cell size) of `p`.
    fn near<'a>(
        &'a self,
        points: &'a [Point2<f64>],
        p: Point2<f64>,
        r: f64,
    ) -> impl Iterator<Item = usize> + 'a {
        self.candidates(p)
            .filter(move |&k| (points[k] - p).norm() < r)
    }

    fn near_idx<'a>(
        &'a self,
        points: &'a [(Point2<f64>, f64)],
        p: Point2<f64>,
        r: f64,
    ) -> impl Iterator<Item = usize> + 'a {
        self.candidates(p)
            .filter(move |&k| (points[k].0 - p).norm() < r)
    }
}

/// The longest path (by length) in the Euclidean minimum spanning tree of `pts`.
fn longest_tree_path(pts: &[Point2<f64>]) -> Vec<usize> {
    let n = pts.len();
    // Prim, O(n^2): a line has a few hundred seeds.
    let mut parent = vec![usize::MAX; n];
    let mut best = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    best[0] = 0.0;
    for _ in 0..n {
        let Some(u) = (0..n)
            .filter(|&i| !done[i])
            .min_by(|&a, &b| best[a].total_cmp(&best[b]))
        else {
            break;
        };
        done[u] = true;
        if parent[u] != usize::MAX {
            let d = (pts[u] - pts[parent[u]]).norm();
            adj[u].push((parent[u], d));
            adj[parent[u]].push((u, d));
        }
        for v in 0..n {
            let d = (pts[u] - pts[v]).norm();
            if !done[v] && d < best[v] {
                best[v] = d;
                parent[v] = u;
            }
        }
    }
    let farthest = |from: usize| -> (usize, Vec<usize>) {
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        dist[from] = 0.0;
        let mut stack = vec![from];
        while let Some(u) = stack.pop() {
            for &(v, d) in &adj[u] {
                if dist[v].is_infinite() {
                    dist[v] = dist[u] + d;
                    prev[v] = u;
                    stack.push(v);
                }
            }
        }
        let end = (0..n)
            .filter(|&i| dist[i].is_finite())
            .max_by(|&a, &b| dist[a].total_cmp(&dist[b]))
            .unwrap_or(from);
        (end, prev)
    };
    let (a, _) = farthest(0);
    let (b, prev) = farthest(a);
    let mut path = vec![b];
    let mut k = b;
    while prev[k] != usize::MAX {
        k = prev[k];
        path.push(k);
    }
    path
}

/// A ring found in an image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FoundRing {
    /// Centre on the table plane, base frame x y, m.
    pub centre_m: [f64; 2],
    /// Radius of the stroke's middle, m.
    pub radius_m: f64,
    /// The ellipse OpenCV fits to the ring's outer edge in the image: centre x y, full
    /// axes, angle (px, px, px, px, deg).
    pub ellipse_px: [f64; 5],
    /// RMS distance of the edge points (on the table) from the fitted circles, m.
    pub residual_m: f64,
}

/// Least-squares circle through `pts` (Kasa's algebraic fit, then Gauss-Newton on the
/// geometric distances): centre, radius, rms residual.
fn fit_circle(pts: &[Point2<f64>]) -> Option<(Point2<f64>, f64, f64)> {
    if pts.len() < 5 {
        return None;
    }
    let n = pts.len() as f64;
    let mean = pts.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / n;
    let mut a = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for p in pts {
        let q = p.coords - mean;
        let row = nalgebra::Vector3::new(q.x, q.y, 1.0);
        a += row * row.transpose();
        b += row * q.norm_squared();
    }
    let s = a.lu().solve(&b)?;
    let mut c = Vector2::new(s.x / 2.0, s.y / 2.0);
    let mut r = (s.z + c.norm_squared()).max(0.0).sqrt();
    for _ in 0..5 {
        let mut jtj = nalgebra::Matrix3::<f64>::zeros();
        let mut jtr = nalgebra::Vector3::<f64>::zeros();
        for p in pts {
            let d = p.coords - mean - c;
            let l = d.norm().max(1e-12);
            let j = nalgebra::Vector3::new(-d.x / l, -d.y / l, -1.0);
            let res = l - r;
            jtj += j * j.transpose();
            jtr += j * res;
        }
        let step = jtj.lu().solve(&(-jtr))?;
        c += Vector2::new(step.x, step.y);
        r += step.z;
    }
    let rms = (pts
        .iter()
        .map(|p| ((p.coords - mean - c).norm() - r).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Some((Point2::from(c + mean), r, rms))
}

/// The rings drawn on the table (`pen_m` wide) seen from a camera at `camera`: each inked
/// region with a hole, its outer and inner edges fitted by ellipses in the image (OpenCV)
/// and, mapped to the table plane `table_z`, by circles, whose mean is the ring. A region
/// touching the image border, or whose edges are no circles (rms over a quarter pen
/// width), is left out.
///
/// # Errors
/// A camera that does not see the table, a failed OpenCV call.
pub fn find_rings(
    image: &Image,
    intr: &Intrinsics,
    camera: &Pose,
    table_z: f64,
    pen_m: f64,
) -> Result<Vec<FoundRing>> {
    check_width(pen_m)?;
    let pen_px = width_px(intr, camera, table_z, pen_m)?;
    let (_, mask) = darkness(image, pen_px)?;
    let mut contours: Vector<Vector<Point>> = Vector::new();
    let mut hierarchy: Vector<cvcore::Vec4i> = Vector::new();
    imgproc::find_contours_with_hierarchy(
        &mask,
        &mut contours,
        &mut hierarchy,
        imgproc::RETR_CCOMP,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(0, 0),
    )?;
    let (w, h) = (mask.cols(), mask.rows());
    let mut out = Vec::new();
    for i in 0..contours.len() {
        let hi = hierarchy.get(i)?;
        // Outer contours (no parent) with a hole.
        if hi[3] >= 0 || hi[2] < 0 {
            continue;
        }
        let outer = contours.get(i)?;
        if outer
            .iter()
            .any(|p| p.x <= 0 || p.y <= 0 || p.x >= w - 1 || p.y >= h - 1)
        {
            continue;
        }
        // The largest hole is the ring's inside.
        let mut child = hi[2];
        let mut inner: Option<Vector<Point>> = None;
        while child >= 0 {
            #[allow(clippy::cast_sign_loss, reason = "checked >= 0")]
            let c = contours.get(child as usize)?;
            if inner.as_ref().is_none_or(|b| c.len() > b.len()) {
                inner = Some(c);
            }
            #[allow(clippy::cast_sign_loss, reason = "checked >= 0")]
            let next = hierarchy.get(child as usize)?[0];
            child = next;
        }
        let Some(inner) = inner else { continue };
        // A ring's edge is at least a few pen widths round.
        if (outer.len() as f64) < 2.0 * std::f64::consts::PI * pen_px || inner.len() < 5 {
            continue;
        }
        let e = imgproc::fit_ellipse(&outer)?;
        let to_table = |c: &Vector<Point>| -> Result<Vec<Point2<f64>>> {
            let px: Vec<Point2<f64>> = c
                .iter()
                .map(|p| Point2::new(f64::from(p.x), f64::from(p.y)))
                .collect();
            Ok(pixels_to_plane(intr, camera, &px, table_z)?
                .into_iter()
                .map(|p| p.xy())
                .collect())
        };
        let (Some((co, ro, eo)), Some((ci, ri, ei))) = (
            fit_circle(&to_table(&outer)?),
            fit_circle(&to_table(&inner)?),
        ) else {
            continue;
        };
        let residual = eo.hypot(ei) / std::f64::consts::SQRT_2;
        // Concentric edges a pen width apart, both round to a quarter pen width.
        if residual > pen_m / 4.0 || (co - ci).norm() > pen_m / 2.0 || ro <= ri {
            continue;
        }
        let c = Point2::from((co.coords + ci.coords) / 2.0);
        out.push(FoundRing {
            centre_m: [c.x, c.y],
            radius_m: (ro + ri) / 2.0,
            ellipse_px: [
                f64::from(e.center.x),
                f64::from(e.center.y),
                f64::from(e.size.width),
                f64::from(e.size.height),
                f64::from(e.angle),
            ],
            residual_m: residual,
        });
    }
    Ok(out)
}
