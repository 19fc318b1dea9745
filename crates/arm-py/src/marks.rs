//! Pen marks on the table from Python: find a drawn line or drawn rings in a camera image
//! with the camera pose known ([`arm_vision::marks`]), and the camera's view from above.

use arm_core::Pose;
use arm_vision::marks::{find_line as core_find_line, find_rings as core_find_rings};
use arm_vision::{Intrinsics, PixelFormat};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{new_array, small_array};
use crate::errors::{ArmError, bad_arg};
use crate::model::{PyArmModel, model_or_dtu, pose_into};
use crate::tasks::to_py;
use crate::vision::{image_arg, intrinsics_of, pose_arg, vis_err};

fn finite(name: &str, v: f64) -> PyResult<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad_arg(name, "must be a finite number"))
    }
}

/// The arguments `find_line` and `find_rings` share, checked: the image (BGR, copied so
/// that the search runs without the GIL), the intrinsics and the camera pose.
fn mark_args(
    image: &Bound<'_, PyAny>,
    camera: &Bound<'_, PyAny>,
    pen_m: f64,
    table_z: f64,
    intrinsics: Option<&Bound<'_, PyDict>>,
) -> PyResult<(arm_vision::Image, Intrinsics, Pose)> {
    finite("pen_m", pen_m)?;
    finite("table_z", table_z)?;
    let k = intrinsics_of(intrinsics)?;
    let cam = pose_arg(camera, "camera")?;
    let img = image_arg(image, "image")?;
    let view = img.view(PixelFormat::Bgr, "image")?;
    let owned = arm_vision::Image {
        data: view.data().to_vec(),
        width: view.width(),
        height: view.height(),
        format: PixelFormat::Bgr,
    };
    Ok((owned, k, cam))
}

/// The centreline of the one line drawn on the table in `image` ((H, W, 3) uint8 BGR)
/// seen by a camera whose optical frame has pose `camera` ((4, 4), base frame), the pen
/// `pen_m` wide, the table at `table_z` (m): (N, 2) table x y, m, in order from one end
/// to the other. `intrinsics` default: the C270.
#[pyfunction]
#[pyo3(signature = (image, camera, pen_m, *, table_z=0.0, intrinsics=None))]
pub fn find_line<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: &Bound<'py, PyAny>,
    pen_m: f64,
    table_z: f64,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let (owned, k, cam) = mark_args(image, camera, pen_m, table_z, intrinsics)?;
    let pts = py
        .detach(|| core_find_line(&owned, &k, &cam, table_z, pen_m))
        .map_err(|e| vis_err(e, "image"))?;
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y]).collect();
    new_array(py, &[pts.len(), 2], flat)
}

/// The rings drawn on the table in `image` (as [`find_line`] takes it): a list of dicts,
/// centre_m (x, y), radius_m, ellipse_px (the image ellipse of the outer edge: centre x y,
/// full axes, angle deg), residual_m (how round the edges are).
#[pyfunction]
#[pyo3(signature = (image, camera, pen_m, *, table_z=0.0, intrinsics=None))]
pub fn find_rings<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    camera: &Bound<'py, PyAny>,
    pen_m: f64,
    table_z: f64,
    intrinsics: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let (owned, k, cam) = mark_args(image, camera, pen_m, table_z, intrinsics)?;
    let rings = py
        .detach(|| core_find_rings(&owned, &k, &cam, table_z, pen_m))
        .map_err(|e| vis_err(e, "image"))?;
    to_py(py, &rings)
}

/// A configuration that puts the camera `height` m above the table point `xy` (2,) m
/// looking straight down (lower when out of reach): a tuple of q (4,) rad and the
/// camera's pose (4, 4).
#[pyfunction]
#[pyo3(signature = (xy, height=0.15, *, table_z=0.0, model=None))]
pub fn camera_view<'py>(
    py: Python<'py>,
    xy: [f64; 2],
    height: f64,
    table_z: f64,
    model: Option<&Bound<'py, PyArmModel>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    finite("xy", xy[0])?;
    finite("xy", xy[1])?;
    finite("height", height)?;
    finite("table_z", table_z)?;
    let m = model_or_dtu(model);
    let (q, pose) = arm::session::camera_view(&m, xy, height, table_z)
        .map_err(|e| ArmError::new_err(format!("{e:#}")))?;
    let mut out = [0.0; 16];
    pose_into(&pose, &mut out);
    Ok((
        small_array(py, &[4], q.as_slice())?,
        small_array(py, &[4, 4], &out)?,
    ))
}

/// Register the functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_functions!(m, find_line, find_rings, camera_view);
    Ok(())
}
