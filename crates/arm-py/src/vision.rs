//! Vision on numpy images (H, W, 3) uint8: candy detection, back-projection to the table,
//! projection, synthetic scenes and checkerboards, intrinsics calibration.

use arm_core::Pose;
use arm_vision::calib::calibrate as core_calibrate;
use arm_vision::camera::{pixels_to_plane, world_to_pixels};
use arm_vision::scene::{
    Checkerboard, SceneConfig, render_checkerboard as core_board, render_scene as core_scene,
};
use arm_vision::{DetectorParams, Image, ImageView, Intrinsics, PixelFormat};
use nalgebra::{Matrix3, Point2, Point3};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{new_array, out_shape, rows};
use crate::errors::{ArmError, bad_arg};
use crate::model::{pose_of, transform_parts};

create_exception!(
    armcore,
    VisionError,
    ArmError,
    "A vision step failed (OpenCV, calibration without a visible board)."
);

pub(crate) fn vis_err(e: arm_vision::Error, image_arg: &str) -> PyErr {
    use arm_vision::Error as E;
    let msg = e.to_string();
    match e {
        E::EmptyImage { .. }
        | E::BadImageSize { .. }
        | E::BadChannels { .. }
        | E::SizeMismatch { .. } => bad_arg(image_arg, msg),
        E::InvalidParameter { .. } => pyo3::exceptions::PyValueError::new_err(msg),
        _ => VisionError::new_err(msg),
    }
}

fn format_of(f: &str) -> PyResult<PixelFormat> {
    match f {
        "bgr" => Ok(PixelFormat::Bgr),
        "rgb" => Ok(PixelFormat::Rgb),
        _ => Err(bad_arg(
            "format",
            format!("{f:?}: use \"bgr\" (OpenCV) or \"rgb\""),
        )),
    }
}

/// A borrowed (H, W, 3) uint8 image.
pub(crate) struct ImgArg<'py> {
    ro: numpy::PyReadonlyArray3<'py, u8>,
    h: usize,
    w: usize,
}

pub(crate) fn image_arg<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<ImgArg<'py>> {
    let arr = obj
        .cast::<PyArray3<u8>>()
        .map_err(|_| bad_arg(name, "expected a numpy uint8 array of shape (H, W, 3)"))?;
    let ro = arr.readonly();
    let s = ro.shape();
    if s[2] != 3 || s[0] == 0 || s[1] == 0 {
        return Err(bad_arg(
            name,
            format!("expected shape (H, W, 3) with H, W > 0, got {s:?}"),
        ));
    }
    if !ro.is_c_contiguous() {
        return Err(bad_arg(
            name,
            "expected a C-contiguous array; pass numpy.ascontiguousarray(image)",
        ));
    }
    let (h, w) = (s[0], s[1]);
    Ok(ImgArg { ro, h, w })
}

impl ImgArg<'_> {
    pub(crate) fn view(&self, format: PixelFormat, name: &str) -> PyResult<ImageView<'_>> {
        let data = self
            .ro
            .as_slice()
            .map_err(|_| bad_arg(name, "expected a C-contiguous array"))?;
        ImageView::new(data, self.w, self.h, self.w * 3, format).map_err(|e| vis_err(e, name))
    }
}

/// The detector settings: a preset name, or a dict of `DetectorParams` fields (the JSON
/// that `arm-cli detect --params` reads; missing fields keep the "red" defaults).
fn params_of(params: &Bound<'_, PyAny>) -> PyResult<DetectorParams> {
    if let Ok(name) = params.extract::<String>() {
        return match name.as_str() {
            "red" => Ok(DetectorParams::red()),
            "all" => Ok(DetectorParams::all_colours()),
            "hsv" => Ok(DetectorParams::hsv_red()),
            "report" => Ok(DetectorParams::report()),
            _ => Err(bad_arg(
                "params",
                format!(
                    "{name:?}: use \"red\" (red candies, colour model), \"all\" (every colour), \"hsv\" (the HSV red bands), \"report\" (the report's thresholds) or a dict of detector fields"
                ),
            )),
        };
    }
    if !params.is_instance_of::<PyDict>() {
        return Err(bad_arg(
            "params",
            "must be a preset name or a dict of detector fields (bands, open_px, min_area_px, ...)",
        ));
    }
    let json = params
        .py()
        .import("json")?
        .call_method1("dumps", (params,))
        .and_then(|j| j.extract::<String>())
        .map_err(|e| bad_arg("params", format!("cannot be written as JSON: {e}")))?;
    let p: DetectorParams = serde_json::from_str(&json).map_err(|e| {
        // The fields as the settings type names them (so the hint cannot fall behind it).
        let fields = serde_json::to_value(DetectorParams::default())
            .ok()
            .and_then(|v| v.as_object().map(|o| o.keys().cloned().collect::<Vec<_>>()))
            .unwrap_or_default()
            .join(", ");
        bad_arg("params", format!("{e} (fields: {fields})"))
    })?;
    p.validate().map_err(|e| bad_arg("params", e.to_string()))?;
    Ok(p)
}

pub(crate) fn intrinsics_of(d: Option<&Bound<'_, PyDict>>) -> PyResult<Intrinsics> {
    let mut k = Intrinsics::c270();
    if let Some(d) = d {
        for (key, v) in d.iter() {
            let key: String = key.extract()?;
            match key.as_str() {
                "width" => k.width = v.extract()?,
                "height" => k.height = v.extract()?,
                "fx" => k.fx = v.extract()?,
                "fy" => k.fy = v.extract()?,
                "cx" => k.cx = v.extract()?,
                "cy" => k.cy = v.extract()?,
                "distortion" => k.distortion = v.extract()?,
                _ => {
                    return Err(bad_arg(
                        "intrinsics",
                        format!(
                            "unknown key {key:?}; use width, height, fx, fy, cx, cy, distortion"
                        ),
                    ));
                }
            }
        }
    }
    k.validate().map_err(|e| bad_arg("intrinsics", e))?;
    Ok(k)
}

fn intrinsics_dict<'py>(py: Python<'py>, k: &Intrinsics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    set_fields!(d, k; width, height, fx, fy, cx, cy);
    d.set_item("distortion", k.distortion.to_vec())?;
    Ok(d)
}

pub(crate) fn pose_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Pose> {
    let (r, d) = transform_parts(obj, name)?;
    if (r.transpose() * r - Matrix3::identity()).abs().max() > 1e-6 {
        return Err(bad_arg(name, "the rotation block is not orthonormal"));
    }
    Ok(pose_of(r, &d))
}

/// Run the detector step `step` without the GIL on `image` ((H, W, 3) uint8 in `format`)
/// with the detector `params` (default "red"), as `detect` and `colour_mask` take them.
fn with_detector<'py, T: Send>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    params: Option<&Bound<'py, PyAny>>,
    format: &str,
    step: impl FnOnce(&ImageView<'_>, &DetectorParams) -> Result<T, arm_vision::Error> + Send,
) -> PyResult<T> {
    let p = params.map_or_else(|| Ok(DetectorParams::red()), params_of)?;
    let fmt = format_of(format)?;
    let img = image_arg(image, "image")?;
    let view = img.view(fmt, "image")?;
    py.detach(|| step(&view, &p))
        .map_err(|e| vis_err(e, "image"))
}

/// An output array that does not take its shape: an internal error.
fn shape_err(e: numpy::ndarray::ShapeError) -> PyErr {
    VisionError::new_err(e.to_string())
}

/// The intrinsics of the course's Logitech C270 (1280x960): a dict of width, height, fx,
/// fy, cx, cy (px) and distortion (k1, k2, p1, p2, k3).
#[pyfunction]
pub fn c270_intrinsics(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    intrinsics_dict(py, &Intrinsics::c270())
}

/// One row `f(blob)` per blob: (K,) for W = 1, else (K, W).
fn blob_column<'py, const W: usize>(
    py: Python<'py>,
    blobs: &[arm_vision::Blob],
    f: impl Fn(&arm_vision::Blob) -> [f64; W],
) -> PyResult<Bound<'py, PyAny>> {
    let inner: &[usize] = if W == 1 { &[] } else { &[W] };
    new_array(
        py,
        &out_shape(blobs.len(), true, inner),
        blobs.iter().flat_map(f).collect(),
    )
}

/// Defines `#[pyfunction] name(image, *, params=None, format="bgr")`, which runs the
/// detector step `step` on the image ([`with_detector`]) and returns `output(py, result)`.
macro_rules! detector_fn {
    ($(#[$doc:meta])* $name:ident, $step:path, $output:ident -> $ret:ty) => {
        $(#[$doc])*
        #[pyfunction]
        #[pyo3(signature = (image, *, params=None, format="bgr"))]
        pub fn $name<'py>(
            py: Python<'py>,
            image: &Bound<'py, PyAny>,
            params: Option<&Bound<'py, PyAny>>,
            format: &str,
        ) -> PyResult<Bound<'py, $ret>> {
            $output(py, with_detector(py, image, params, format, $step)?)
        }
    };
}

detector_fn! {
    /// Detect candies in `image` ((H, W, 3) uint8, `format` "bgr" or "rgb") with the
    /// detector `params` ("red", the default: red candies by the colour model; "all": every
    /// colour; "hsv": the HSV red bands; "report": the report's thresholds; or a dict of
    /// detector fields, e.g. `{"colours": ["red", "pink"], "min_area_px": 200}` or
    /// `{"bands": [{"lower": [0, 120, 40], "upper": [6, 255, 255]}]}`, the rest as "red").
    /// Returns a dict of arrays, one row per candy sorted by row then column: centroid (K, 2)
    /// px (x right, y down), area (K,) px^2, circularity (K,), convexity (K,), mean_bgr (K, 3),
    /// bbox (K, 4) int (x, y, w, h), colour (list of K names, "" with HSV bands), group (K,)
    /// int (the touching group), split_from (K,) int (candies in that group).
    detect, arm_vision::detect::detect, blobs_dict -> PyDict
}

/// The dict of arrays that `detect` returns.
fn blobs_dict(py: Python<'_>, blobs: Vec<arm_vision::Blob>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let k = blobs.len();
    d.set_item(
        "centroid",
        blob_column(py, &blobs, |b| [b.centroid_px.x, b.centroid_px.y])?,
    )?;
    d.set_item("area", blob_column(py, &blobs, |b| [b.area_px])?)?;
    d.set_item("circularity", blob_column(py, &blobs, |b| [b.circularity])?)?;
    d.set_item("convexity", blob_column(py, &blobs, |b| [b.convexity])?)?;
    d.set_item("mean_bgr", blob_column(py, &blobs, |b| b.mean_bgr)?)?;
    let bbox: Vec<i64> = blobs.iter().flat_map(|b| b.bbox.map(i64::from)).collect();
    let bbox = Array2::from_shape_vec((k, 4), bbox).map_err(shape_err)?;
    d.set_item("bbox", bbox.into_pyarray(py))?;
    let colours: Vec<&str> = blobs
        .iter()
        .map(|b| b.colour.map_or("", arm_vision::CandyColour::name))
        .collect();
    d.set_item("colour", colours)?;
    let ints = |f: fn(&arm_vision::Blob) -> u32| -> Vec<i64> {
        blobs.iter().map(|b| i64::from(f(b))).collect()
    };
    d.set_item(
        "group",
        numpy::ndarray::Array1::from(ints(|b| b.group)).into_pyarray(py),
    )?;
    d.set_item(
        "split_from",
        numpy::ndarray::Array1::from(ints(|b| b.split_from)).into_pyarray(py),
    )?;
    Ok(d)
}

detector_fn! {
    /// The binary colour mask of the detector (before the blob filters): (H, W) uint8, 255
    /// where the colour matches.
    colour_mask, arm_vision::detect::colour_mask, mask_array -> PyAny
}

/// The (H, W) uint8 array of a mask.
fn mask_array(py: Python<'_>, mask: Image) -> PyResult<Bound<'_, PyAny>> {
    let a = Array2::from_shape_vec((mask.height, mask.width), mask.data).map_err(shape_err)?;
    Ok(a.into_pyarray(py).into_any())
}

/// Back-project `pixels` ((K, 2) px) seen by a camera whose optical frame has pose
/// `camera` ((4, 4), base frame, e.g. `camera_optical_pose(q)`) onto the plane z = `plane_z`
/// (m): (K, 3) m. `intrinsics` default: the C270.
#[pyfunction]
#[pyo3(signature = (pixels, camera, *, plane_z=0.0, intrinsics=None))]
pub fn back_project<'py>(
    py: Python<'py>,
    pixels: &Bound<'py, PyAny>,
    camera: &Bound<'py, PyAny>,
    plane_z: f64,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let k = intrinsics_of(intrinsics)?;
    let cam = pose_arg(camera, "camera")?;
    let r = rows::<2>(pixels, "pixels")?;
    let px: Vec<Point2<f64>> = (0..r.n).map(|i| Point2::from(r.row::<2>(i))).collect();
    if !plane_z.is_finite() {
        return Err(bad_arg("plane_z", "is not finite"));
    }
    let pts = pixels_to_plane(&k, &cam, &px, plane_z).map_err(|e| vis_err(e, "pixels"))?;
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    new_array(py, &out_shape(r.n, r.batched, &[3]), flat)
}

/// Triangulate one point seen at `pixels[i]` ((V, 2) px) by cameras whose optical frames
/// have poses `cameras[i]` ((V, 4, 4) or a list of (4, 4), base frame), V >= 2, from
/// different positions: the point closest to all viewing rays (no table height needed).
/// A dict: point (3,) m, rms_residual_m, max_residual_m (distances from the point to the
/// rays: large ones mean the pixels are not the same object).
#[pyfunction]
#[pyo3(signature = (pixels, cameras, *, intrinsics=None))]
pub fn triangulate<'py>(
    py: Python<'py>,
    pixels: &Bound<'py, PyAny>,
    cameras: &Bound<'py, PyAny>,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let k = intrinsics_of(intrinsics)?;
    let r = rows::<2>(pixels, "pixels")?;
    let poses: Vec<Pose> = cameras
        .try_iter()
        .map_err(|_| bad_arg("cameras", "expected a sequence of (4, 4) poses"))?
        .map(|c| c.and_then(|c| pose_arg(&c, "cameras")))
        .collect::<PyResult<_>>()?;
    if poses.len() != r.n {
        return Err(bad_arg(
            "cameras",
            format!(
                "{} poses for {} pixels: give one pose per view",
                poses.len(),
                r.n
            ),
        ));
    }
    let views: Vec<(Pose, Point2<f64>)> = poses
        .into_iter()
        .enumerate()
        .map(|(i, p)| (p, Point2::from(r.row::<2>(i))))
        .collect();
    let t = arm_vision::camera::triangulate(&k, &views).map_err(|e| vis_err(e, "pixels"))?;
    let d = PyDict::new(py);
    d.set_item(
        "point",
        new_array(py, &[3], vec![t.point.x, t.point.y, t.point.z])?,
    )?;
    d.set_item("rms_residual_m", t.rms_residual_m)?;
    d.set_item("max_residual_m", t.max_residual_m)?;
    Ok(d)
}

/// Project base-frame `points` ((K, 3) m) into the image of a camera whose optical frame
/// has pose `camera` ((4, 4)): (K, 2) px.
#[pyfunction]
#[pyo3(signature = (points, camera, *, intrinsics=None))]
pub fn project<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    camera: &Bound<'py, PyAny>,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let k = intrinsics_of(intrinsics)?;
    let cam = pose_arg(camera, "camera")?;
    let r = rows::<3>(points, "points")?;
    let pts: Vec<Point3<f64>> = (0..r.n).map(|i| Point3::from(r.row::<3>(i))).collect();
    let px = world_to_pixels(&k, &cam, &pts).map_err(|e| vis_err(e, "points"))?;
    let flat: Vec<f64> = px.iter().flat_map(|p| [p.x, p.y]).collect();
    new_array(py, &out_shape(r.n, r.batched, &[2]), flat)
}

pub(crate) fn image_to_numpy<'py>(py: Python<'py>, img: Image) -> PyResult<Bound<'py, PyAny>> {
    let ch = img.format.channels();
    let a = Array3::from_shape_vec((img.height, img.width, ch), img.data).map_err(shape_err)?;
    Ok(a.into_pyarray(py).into_any())
}

/// Render a synthetic table scene with `n_candies` Smarties (red, pink, orange and brown
/// always among them) seen by a camera whose optical frame has pose `camera` ((4, 4)),
/// with sensor noise `noise_sigma` (grey levels) and a `seed`. Returns `(image, candies)`:
/// a (H, W, 3) uint8 BGR image and a list of (colour name, centre (3,) m) pairs.
#[pyfunction]
#[pyo3(signature = (camera, *, seed=0, n_candies=18, noise_sigma=3.0, table_z=0.0, intrinsics=None))]
pub fn render_scene<'py>(
    py: Python<'py>,
    camera: &Bound<'py, PyAny>,
    seed: u64,
    n_candies: usize,
    noise_sigma: f64,
    table_z: f64,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyList>)> {
    let mut cfg = SceneConfig::new(seed, pose_arg(camera, "camera")?);
    cfg.intrinsics = intrinsics_of(intrinsics)?;
    cfg.n_candies = n_candies;
    cfg.noise_sigma = noise_sigma;
    cfg.table_z = table_z;
    let scene = py
        .detach(|| core_scene(&cfg))
        .map_err(|e| vis_err(e, "camera"))?;
    let candies = PyList::empty(py);
    for c in &scene.candies {
        let centre = crate::convert::small_array(py, &[3], &[c.centre.x, c.centre.y, c.centre.z])?;
        candies.append((c.colour.name(), centre))?;
    }
    Ok((image_to_numpy(py, scene.image)?, candies))
}

/// Render a checkerboard of `cols` x `rows` inner corners, squares `square_m` m, whose
/// frame has pose `board_in_camera` ((4, 4)) in the camera's optical frame: (H, W, 3) uint8.
#[pyfunction]
#[pyo3(signature = (board_in_camera, *, cols=9, rows=6, square_m=0.025, noise_sigma=2.0, seed=0, intrinsics=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "one keyword per board setting, as Python users expect"
)]
pub fn render_checkerboard<'py>(
    py: Python<'py>,
    board_in_camera: &Bound<'py, PyAny>,
    cols: u32,
    rows: u32,
    square_m: f64,
    noise_sigma: f64,
    seed: u64,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let k = intrinsics_of(intrinsics)?;
    let pose = pose_arg(board_in_camera, "board_in_camera")?;
    let board = Checkerboard {
        cols,
        rows,
        square_m,
    };
    let img = py
        .detach(|| core_board(&k, &board, &pose, noise_sigma, seed))
        .map_err(|e| vis_err(e, "board_in_camera"))?;
    image_to_numpy(py, img)
}

/// Calibrate the intrinsics from checkerboard `images` (a list of (H, W, 3) uint8 BGR) of
/// `cols` x `rows` inner corners with squares of `square_m` m: a dict of the intrinsics
/// (as `c270_intrinsics`), rms_reprojection_px and used (indices of the images used).
#[pyfunction]
#[pyo3(signature = (images, *, cols=9, rows=6, square_m=0.025))]
pub fn calibrate<'py>(
    py: Python<'py>,
    images: Vec<Bound<'py, PyAny>>,
    cols: u32,
    rows: u32,
    square_m: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let args: Vec<ImgArg<'py>> = images
        .iter()
        .map(|i| image_arg(i, "images"))
        .collect::<PyResult<_>>()?;
    let views: Vec<ImageView<'_>> = args
        .iter()
        .map(|a| a.view(PixelFormat::Bgr, "images"))
        .collect::<PyResult<_>>()?;
    let board = Checkerboard {
        cols,
        rows,
        square_m,
    };
    let cal = py
        .detach(|| core_calibrate(&views, &board))
        .map_err(|e| vis_err(e, "images"))?;
    let d = intrinsics_dict(py, &cal.intrinsics)?;
    d.set_item("rms_reprojection_px", cal.rms_reprojection_px)?;
    d.set_item("used", cal.used)?;
    Ok(d)
}

/// Register the functions and the exception.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_types!(m, VisionError);
    add_functions!(
        m,
        c270_intrinsics,
        detect,
        colour_mask,
        back_project,
        project,
        triangulate,
        render_scene,
        render_checkerboard,
        calibrate
    );
    Ok(())
}
