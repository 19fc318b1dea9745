//! Pinhole camera with OpenCV's distortion model, back-projection to the table plane and
//! multi-view triangulation.
//!
//! Frames: the camera pose is the **optical frame in the base frame** (metres), OpenCV's
//! convention: z along the optical axis, x to the image's right, y down the image. From the
//! arm: `arm_core::forward(&model, &q).camera_optical(&model)`.

use std::path::Path;

use nalgebra::{Matrix3, Point2, Point3, Unit, Vector3};
use opencv::core::{self as cvcore, Mat, Point2d, Point3d, Vector};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, finite, read_text};
use arm_core::Pose;

/// Height of a lying candy's centre above the table, m (a Smartie is about 4 mm high).
/// Back-project blob centroids onto `table_z + CANDY_CENTRE_HEIGHT_M`.
pub const CANDY_CENTRE_HEIGHT_M: f64 = 0.002;

/// Camera intrinsics: image size, focal lengths and principal point in pixels, and
/// OpenCV's distortion coefficients `(k1, k2, p1, p2, k3)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point column, px.
    pub cx: f64,
    /// Principal point row, px.
    pub cy: f64,
    /// OpenCV distortion `(k1, k2, p1, p2, k3)`; zeros for an ideal pinhole.
    #[serde(default, deserialize_with = "crate::error::exact")]
    pub distortion: [f64; 5],
}

impl Default for Intrinsics {
    fn default() -> Self {
        Self::c270()
    }
}

impl Intrinsics {
    /// The Logitech C270 of the DTU arm at 1280x960 as the report's group measured it
    /// (fx 1415, fy 1429, principal point (683, 522) px, no distortion given).
    #[must_use]
    pub fn c270() -> Self {
        Intrinsics {
            width: 1280,
            height: 960,
            fx: 1415.0,
            fy: 1429.0,
            cx: 683.0,
            cy: 522.0,
            distortion: [0.0; 5],
        }
    }

    /// Checks that every number is finite, the focal lengths positive and the size non-zero.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the bad field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &'static str, value: String, hint: &'static str| {
            Err(Error::InvalidParameter { what, value, hint })
        };
        if self.width == 0 || self.height == 0 || self.width > 1 << 15 || self.height > 1 << 15 {
            return bad(
                "image size",
                format!("{}x{}", self.width, self.height),
                "width and height must be 1..32768 px",
            );
        }
        for (what, v) in [("fx", self.fx), ("fy", self.fy)] {
            finite(what, v)?;
            if v <= 0.0 {
                return bad(what, format!("{v}"), "focal lengths must be > 0 px");
            }
        }
        finite("cx", self.cx)?;
        finite("cy", self.cy)?;
        for d in self.distortion {
            finite("distortion coefficient", d)?;
        }
        Ok(())
    }

    /// `true` when every distortion coefficient is zero.
    #[must_use]
    pub fn is_ideal(&self) -> bool {
        self.distortion.iter().all(|&d| d == 0.0)
    }

    /// The 3x3 camera matrix K.
    #[must_use]
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    pub(crate) fn k_mat(&self) -> Result<Mat> {
        Ok(Mat::from_slice_2d(&[
            [self.fx, 0.0, self.cx],
            [0.0, self.fy, self.cy],
            [0.0, 0.0, 1.0],
        ])?)
    }

    pub(crate) fn dist_mat(&self) -> Result<Mat> {
        Ok(Mat::from_slice(&self.distortion)?.try_clone()?)
    }

    /// Projects points given in the optical frame (m) to pixels, with distortion.
    ///
    /// # Errors
    /// [`Error::BehindCamera`] for a point with depth <= 0; [`Error::InvalidParameter`] for
    /// bad intrinsics or non-finite points.
    pub fn project(&self, points_cam: &[Point3<f64>]) -> Result<Vec<Point2<f64>>> {
        self.validate()?;
        if points_cam.is_empty() {
            return Ok(Vec::new());
        }
        let mut obj = Vector::<Point3d>::with_capacity(points_cam.len());
        for p in points_cam {
            for c in p.iter() {
                finite("point coordinate", *c)?;
            }
            if p.z <= 0.0 {
                return Err(Error::BehindCamera { depth_m: p.z });
            }
            obj.push(Point3d::new(p.x, p.y, p.z));
        }
        let zero = Mat::from_slice(&[0.0f64; 3])?.try_clone()?;
        let mut img = Vector::<Point2d>::new();
        let mut jac = Mat::default();
        opencv::calib3d::project_points(
            &obj,
            &zero,
            &zero,
            &self.k_mat()?,
            &self.dist_mat()?,
            &mut img,
            &mut jac,
            0.0,
        )?;
        Ok(img.iter().map(|p| Point2::new(p.x, p.y)).collect())
    }

    /// Removes distortion: pixels -> normalised image coordinates `(x/z, y/z)` in the
    /// optical frame.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for bad intrinsics or non-finite pixels.
    pub fn undistort(&self, pixels: &[Point2<f64>]) -> Result<Vec<Point2<f64>>> {
        self.validate()?;
        for p in pixels {
            finite("pixel coordinate", p.x)?;
            finite("pixel coordinate", p.y)?;
        }
        if pixels.is_empty() {
            return Ok(Vec::new());
        }
        if self.is_ideal() {
            return Ok(pixels
                .iter()
                .map(|p| Point2::new((p.x - self.cx) / self.fx, (p.y - self.cy) / self.fy))
                .collect());
        }
        let src: Vector<Point2d> = pixels.iter().map(|p| Point2d::new(p.x, p.y)).collect();
        let mut dst = Vector::<Point2d>::new();
        opencv::calib3d::undistort_points(
            &src,
            &mut dst,
            &self.k_mat()?,
            &self.dist_mat()?,
            &cvcore::no_array(),
            &cvcore::no_array(),
        )?;
        Ok(dst.iter().map(|p| Point2::new(p.x, p.y)).collect())
    }

    /// The unit viewing ray of a pixel in the optical frame.
    ///
    /// # Errors
    /// As [`Intrinsics::undistort`].
    pub fn pixel_ray(&self, pixel: Point2<f64>) -> Result<Unit<Vector3<f64>>> {
        let n = self.undistort(&[pixel])?;
        let n = n.first().copied().unwrap_or(Point2::origin());
        Ok(Unit::new_normalize(Vector3::new(n.x, n.y, 1.0)))
    }

    /// Reads intrinsics from a `.toml` or `.json` file (fields as in this struct; a TOML
    /// file may also put them under a `[camera]` table).
    ///
    /// # Errors
    /// [`Error::Io`], [`Error::Format`] (also for values [`Intrinsics::validate`] rejects).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = read_text(path)?;
        let fmt_err = |reason: String| Error::Format {
            what: "intrinsics",
            path: path.to_path_buf(),
            reason,
        };
        let intr: Intrinsics = if is_json(path) {
            serde_json::from_str(&text).map_err(|e| fmt_err(e.to_string()))?
        } else {
            #[derive(Deserialize)]
            struct Wrapped {
                camera: Intrinsics,
            }
            match toml::from_str::<Intrinsics>(&text) {
                Ok(i) => i,
                Err(e) => toml::from_str::<Wrapped>(&text)
                    .map(|w| w.camera)
                    .map_err(|_| fmt_err(e.to_string()))?,
            }
        };
        intr.validate().map_err(|e| fmt_err(e.to_string()))?;
        Ok(intr)
    }

    /// Writes intrinsics to a `.json` file, or TOML for any other extension.
    ///
    /// # Errors
    /// [`Error::Io`], or [`Error::InvalidParameter`] for intrinsics that do not validate.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        self.validate()?;
        let path = path.as_ref();
        let fmt_err = |reason: String| Error::Format {
            what: "intrinsics",
            path: path.to_path_buf(),
            reason,
        };
        let text = if is_json(path) {
            serde_json::to_string_pretty(self).map_err(|e| fmt_err(e.to_string()))?
        } else {
            let body = toml::to_string(self).map_err(|e| fmt_err(e.to_string()))?;
            format!(
                "# Camera intrinsics (px) and OpenCV distortion (k1, k2, p1, p2, k3), written by arm-vision\n{body}"
            )
        };
        std::fs::write(path, text).map_err(|source| Error::Io {
            action: "cannot write",
            path: path.to_path_buf(),
            source,
        })
    }
}

fn is_json(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// A half-line in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start (the camera centre), m.
    pub origin: Point3<f64>,
    /// Unit direction.
    pub direction: Unit<Vector3<f64>>,
}

fn check_pose(camera: &Pose) -> Result<()> {
    for v in camera
        .translation
        .vector
        .iter()
        .chain(camera.rotation.matrix().iter())
    {
        finite("camera pose", *v)?;
    }
    Ok(())
}

/// The viewing ray of `pixel` in the base frame, for a camera whose optical frame has the
/// pose `camera` (base frame, m).
///
/// # Errors
/// As [`Intrinsics::undistort`]; [`Error::InvalidParameter`] for a non-finite pose.
pub fn camera_ray(intr: &Intrinsics, camera: &Pose, pixel: Point2<f64>) -> Result<Ray> {
    check_pose(camera)?;
    let d = intr.pixel_ray(pixel)?;
    Ok(Ray {
        origin: Point3::from(camera.translation.vector),
        direction: Unit::new_normalize(camera.rotation * d.into_inner()),
    })
}

/// Where `ray` meets the horizontal plane `z = plane_z` (m). `pixel` only labels errors.
///
/// # Errors
/// [`Error::RayParallel`] when the ray is (nearly) horizontal, [`Error::RayAway`] when it
/// meets the plane behind its origin.
pub fn intersect_plane_z(ray: &Ray, plane_z: f64, pixel: Point2<f64>) -> Result<Point3<f64>> {
    finite("plane height", plane_z)?;
    let dz = ray.direction.z;
    let (u, v) = (pixel.x, pixel.y);
    if dz.abs() < 1e-9 {
        return Err(Error::RayParallel {
            u,
            v,
            plane_z_m: plane_z,
        });
    }
    let t = (plane_z - ray.origin.z) / dz;
    if t <= 0.0 {
        return Err(Error::RayAway {
            u,
            v,
            plane_z_m: plane_z,
        });
    }
    Ok(ray.origin + ray.direction.into_inner() * t)
}

/// Back-projects pixels to points on the plane `z = plane_z` of the base frame (m). For
/// candy centroids use `table_z + CANDY_CENTRE_HEIGHT_M`.
///
/// ```
/// use arm_vision::camera::{Intrinsics, look_at, pixels_to_plane};
/// use nalgebra::{Point2, Point3, Vector3};
/// let intr = Intrinsics::c270();
/// // 200 mm above (0.15, 0, 0), looking straight down.
/// let cam = look_at(Point3::new(0.15, 0.0, 0.2), Point3::new(0.15, 0.0, 0.0), Vector3::x()).unwrap();
/// let p = pixels_to_plane(&intr, &cam, &[Point2::new(intr.cx, intr.cy)], 0.0).unwrap();
/// assert!((p[0] - Point3::new(0.15, 0.0, 0.0)).norm() < 1e-9);
/// ```
///
/// # Errors
/// The first failure of [`camera_ray`] or [`intersect_plane_z`].
pub fn pixels_to_plane(
    intr: &Intrinsics,
    camera: &Pose,
    pixels: &[Point2<f64>],
    plane_z: f64,
) -> Result<Vec<Point3<f64>>> {
    check_pose(camera)?;
    let normalised = intr.undistort(pixels)?;
    let origin = Point3::from(camera.translation.vector);
    pixels
        .iter()
        .zip(normalised)
        .map(|(px, n)| {
            let d = camera.rotation * Vector3::new(n.x, n.y, 1.0);
            let ray = Ray {
                origin,
                direction: Unit::new_normalize(d),
            };
            intersect_plane_z(&ray, plane_z, *px)
        })
        .collect()
}

/// Projects base-frame points (m) into the image of a camera at pose `camera`.
///
/// # Errors
/// [`Error::BehindCamera`] for a point behind the camera, or bad intrinsics/pose.
pub fn world_to_pixels(
    intr: &Intrinsics,
    camera: &Pose,
    points: &[Point3<f64>],
) -> Result<Vec<Point2<f64>>> {
    check_pose(camera)?;
    let inv = camera.inverse();
    let cam: Vec<Point3<f64>> = points.iter().map(|p| inv * p).collect();
    intr.project(&cam)
}

/// A point found from several views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangulated {
    /// The point closest to all rays in the least-squares sense, base frame, m.
    pub point: Point3<f64>,
    /// Root-mean-square distance from the point to the rays, m.
    pub rms_residual_m: f64,
    /// Largest distance from the point to a ray, m.
    pub max_residual_m: f64,
}

/// Triangulates one point seen at `pixel` from each camera pose (`views`: pose of the
/// optical frame in the base frame, pixel), minimising the sum of squared distances to the
/// viewing rays. No table height is needed.
///
/// # Errors
/// [`Error::Triangulation`] for fewer than two views or rays too close to parallel (the
/// views must differ in position); errors of [`camera_ray`].
pub fn triangulate(intr: &Intrinsics, views: &[(Pose, Point2<f64>)]) -> Result<Triangulated> {
    if views.len() < 2 {
        return Err(Error::Triangulation {
            views: views.len(),
            reason: "need two or more views from different camera positions",
        });
    }
    let mut rays = Vec::with_capacity(views.len());
    for (pose, px) in views {
        rays.push(camera_ray(intr, pose, *px)?);
    }
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for r in &rays {
        let d = r.direction.into_inner();
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * r.origin.coords;
    }
    // The smallest eigenvalue of A measures how well the rays pin the point down: it is
    // ~0 when all rays are parallel (the same direction seen from anywhere).
    let eig = a.symmetric_eigen();
    let min_eig = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if min_eig.is_nan() || min_eig <= 1e-6 {
        return Err(Error::Triangulation {
            views: views.len(),
            reason: "the viewing rays are (nearly) parallel: move the camera between views",
        });
    }
    let Some(x) = a.lu().solve(&b) else {
        return Err(Error::Triangulation {
            views: views.len(),
            reason: "the viewing rays are (nearly) parallel: move the camera between views",
        });
    };
    let point = Point3::from(x);
    let dists: Vec<f64> = rays
        .iter()
        .map(|r| {
            let v = point - r.origin;
            (v - r.direction.into_inner() * v.dot(&r.direction)).norm()
        })
        .collect();
    let n = dists.len() as f64;
    let rms = (dists.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
    let max = dists.iter().copied().fold(0.0, f64::max);
    Ok(Triangulated {
        point,
        rms_residual_m: rms,
        max_residual_m: max,
    })
}

/// The pose of an optical frame at `eye` looking at `target` (base frame, m), with the
/// image's "up" (OpenCV's -y) as close as possible to `up`.
///
/// # Errors
/// [`Error::InvalidParameter`] when `eye == target` or `up` is parallel to the view.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Result<Pose> {
    let bad = |hint| {
        Err(Error::InvalidParameter {
            what: "look_at",
            value: format!("eye {eye:?} target {target:?} up {up:?}"),
            hint,
        })
    };
    let z = target - eye;
    if z.norm().is_nan() || z.norm() <= 1e-12 {
        return bad("eye and target must differ");
    }
    let z = z.normalize();
    let x = z.cross(&up);
    if x.norm().is_nan() || x.norm() <= 1e-9 {
        return bad("up must not be parallel to the viewing direction");
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let r = Matrix3::from_columns(&[x, y, z]);
    Ok(Pose::from_parts(
        nalgebra::Translation3::from(eye.coords),
        nalgebra::Rotation3::from_matrix_unchecked(r),
    ))
}
