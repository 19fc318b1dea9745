//! The arm's camera: find candies and their colours, locate them on the table, calibrate
//! the camera.
//!
//! - [`detect`]: candies of every colour (light normalised against the paper, a colour
//!   model as data through a lookup table, touching candies split by a size prior), or
//!   the HSV-band detector of the report; centroids, areas, groups.
//! - [`colour`]: the colour model, its lookup table and the light normalisation.
//! - [`camera`]: pinhole model with OpenCV distortion, pixel -> ray -> table plane,
//!   multi-view triangulation, intrinsics files.
//! - [`calib`]: checkerboard calibration.
//! - [`capture`]: frames from a V4L2 camera (YUYV or MJPG, through the `v4l` crate) or
//!   image files.
//! - [`image`]: the plain image types; JPEG files (and MJPEG frames) through `zune-jpeg`,
//!   PNG through the `image` crate, with a pixel budget ([`image::MAX_IMAGE_PIXELS`])
//!   checked before decoding.
//! - [`scene`]: a seeded renderer of candies on the table (and of checkerboards) seen from
//!   any camera pose, with ground truth: the test bench of everything above.
//!
//! Of OpenCV only core, imgproc and calib3d are linked (about 24 shared libraries; its
//! imgcodecs and videoio would bring about 240 and a tenth of a second at every start of a
//! program that links this crate). OpenCV stays inside: the API takes [`image::ImageView`] (bytes, width, height, stride)
//! and returns [`image::Image`], poses are [`arm_core::Pose`] (nalgebra), metres.
//!
//! Entry points for the app and the Python bindings (plain types in and out):
//! - [`detect::detect`]`(&ImageView, &DetectorParams) -> Vec<Blob>` (and
//!   [`detect::detect_debug`] with an annotated image, [`detect::colour_mask`]);
//! - [`camera::pixels_to_plane`]`(&Intrinsics, &Pose, &[Point2], plane_z) -> Vec<Point3>`
//!   with the camera pose `arm_core::forward(&m, &q).camera_optical(&m)`, and
//!   [`camera::triangulate`] for several views;
//! - [`scene::render_scene`]`(&SceneConfig) -> Scene { image, candies }` and
//!   [`scene::render_checkerboard`];
//! - [`calib::calibrate`]`(&[ImageView], &Checkerboard) -> Calibration`, then
//!   [`Intrinsics::save`] / [`Intrinsics::load`] (TOML or JSON).
#![warn(missing_docs)]

pub mod calib;
pub mod camera;
mod candies;
pub mod capture;
pub mod colour;
pub mod detect;
pub mod error;
pub mod image;
pub mod learn;
pub mod marks;
pub mod scene;
pub mod surface;

pub use camera::{CANDY_CENTRE_HEIGHT_M, Intrinsics, Ray, Triangulated};
pub use colour::{CandyColour, ColourModel};
pub use detect::{Blob, DetectorParams, HsvRange};
pub use error::{Error, Result};
pub use image::{Image, ImageView, PixelFormat};

/// Sets how many threads OpenCV may use inside one call (1 = the calling thread only, as
/// for the benchmarks; 0 = OpenCV's default).
///
/// # Errors
/// [`Error::OpenCv`] if OpenCV refuses.
pub fn set_opencv_threads(n: u32) -> Result<()> {
    let n = i32::try_from(n).unwrap_or(i32::MAX);
    let n = if n == 0 { -1 } else { n };
    opencv::core::set_num_threads(n)?;
    Ok(())
}
