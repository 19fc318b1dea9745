//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in arm-vision. Each message says what to do about it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The image has no pixels.
    #[error("the image is empty ({width}x{height}): pass a frame with pixels")]
    EmptyImage {
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
    },
    /// Width, height, stride and buffer length do not agree.
    #[error(
        "image buffer of {len} bytes does not hold {width}x{height} pixels of {channels} channels \
         with a row stride of {stride} bytes: pass height*stride bytes, stride >= width*{channels}"
    )]
    BadImageSize {
        /// Width, px.
        width: usize,
        /// Height, px.
        height: usize,
        /// Bytes per row.
        stride: usize,
        /// Channels per pixel the format needs.
        channels: usize,
        /// Bytes actually given.
        len: usize,
    },
    /// An OpenCV image with a channel count or depth the function cannot take.
    #[error(
        "expected an 8-bit image with {expected} channels, got {got} channels (OpenCV type {cv_type}): convert it to 8-bit BGR first"
    )]
    BadChannels {
        /// Channels expected.
        expected: i32,
        /// Channels found.
        got: i32,
        /// OpenCV type code found.
        cv_type: i32,
    },
    /// The image does not have the size the camera model says.
    #[error(
        "image is {width}x{height} px but the camera model is {expected_width}x{expected_height} px: use the intrinsics of this camera and resolution"
    )]
    SizeMismatch {
        /// Image width, px.
        width: usize,
        /// Image height, px.
        height: usize,
        /// Model width, px.
        expected_width: u32,
        /// Model height, px.
        expected_height: u32,
    },
    /// A parameter (intrinsic, threshold, pose, scene setting) is out of range or not finite.
    #[error("invalid {what}: {value} ({hint})")]
    InvalidParameter {
        /// Which parameter.
        what: &'static str,
        /// Its value, printed.
        value: String,
        /// What a valid value looks like.
        hint: &'static str,
    },
    /// The viewing ray runs parallel to the table plane and never meets it.
    #[error(
        "the viewing ray of pixel ({u:.1}, {v:.1}) runs parallel to the table plane z = {plane_z_m} m: tilt the camera towards the table"
    )]
    RayParallel {
        /// Pixel column.
        u: f64,
        /// Pixel row.
        v: f64,
        /// Plane height, m.
        plane_z_m: f64,
    },
    /// The viewing ray points away from the table plane (it meets it behind the camera).
    #[error(
        "the viewing ray of pixel ({u:.1}, {v:.1}) points away from the table plane z = {plane_z_m} m: the camera must look at the table"
    )]
    RayAway {
        /// Pixel column.
        u: f64,
        /// Pixel row.
        v: f64,
        /// Plane height, m.
        plane_z_m: f64,
    },
    /// A point lies behind the camera and cannot be projected.
    #[error(
        "point at depth {depth_m} m is behind or on the camera plane: only points in front of the camera project"
    )]
    BehindCamera {
        /// Depth along the optical axis, m.
        depth_m: f64,
    },
    /// Triangulation needs at least two views whose rays are not parallel.
    #[error("cannot triangulate from {views} view(s): {reason}")]
    Triangulation {
        /// Views given.
        views: usize,
        /// Why it failed.
        reason: &'static str,
    },
    /// Calibration could not run or found too few boards.
    #[error("calibration failed: {reason}")]
    Calibration {
        /// Why.
        reason: String,
    },
    /// No camera could be opened.
    #[error(
        "no camera at {device}: check that it is plugged in (ls /dev/video*), that you may read it (group video), or pass image files instead"
    )]
    NoCamera {
        /// The device asked for.
        device: String,
    },
    /// The camera opened but returned no frame.
    #[error("camera {device} returned no frame: it may be in use by another program")]
    NoFrame {
        /// The device.
        device: String,
    },
    /// An image file could not be read or decoded.
    #[error("cannot read image {path}: {reason}")]
    ImageRead {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// An image file could not be written.
    #[error("cannot write image {path}: {reason}: use a .png or .jpg name in a writable folder")]
    ImageWrite {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{action} {path}: {source}")]
    Io {
        /// "cannot read" / "cannot write".
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A settings file (intrinsics, a colour model) could not be parsed or written.
    #[error("{what} file {path}: {reason}")]
    Format {
        /// What the file holds ("intrinsics", "colour-model").
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        reason: String,
    },
    /// OpenCV itself reported an error.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// Results of this crate.
pub type Result<T> = std::result::Result<T, Error>;

/// `Ok(x)` when `x` is finite, else [`Error::InvalidParameter`].
pub(crate) fn finite(what: &'static str, x: f64) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::InvalidParameter {
            what,
            value: format!("{x}"),
            hint: "must be a finite number",
        })
    }
}

/// The largest settings file read (colour model, intrinsics), bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// The text of the file at `path`, at most [`MAX_FILE_BYTES`] (an endless file such as
/// `/dev/zero` is refused after them), or [`Error::Io`].
pub(crate) fn read_text(path: &std::path::Path) -> Result<String> {
    use std::io::Read as _;
    let io = |source| Error::Io {
        action: "cannot read",
        path: path.to_path_buf(),
        source,
    };
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_string(&mut text))
        .map_err(io)?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("longer than {MAX_FILE_BYTES} bytes; is it the right file?"),
        )));
    }
    Ok(text)
}

/// A fixed-length array read strictly: serde refuses a shorter one, but under the toml
/// crate a longer one is cut to its first `N` values without a word.
pub(crate) fn exact<'de, D, T, const N: usize>(d: D) -> core::result::Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    let v: Vec<T> = serde::Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| serde::de::Error::custom(format!("{n} values; it takes exactly {N}")))
}

/// A list of fixed-length arrays, each read as [`exact`].
pub(crate) fn exact_each<'de, D, T, const N: usize>(
    d: D,
) -> core::result::Result<Vec<[T; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::Deserialize<'de>,
{
    let v: Vec<Vec<T>> = serde::Deserialize::deserialize(d)?;
    v.into_iter()
        .enumerate()
        .map(|(i, row)| {
            let n = row.len();
            row.try_into().map_err(|_| {
                serde::de::Error::custom(format!("item {i}: {n} values; it takes exactly {N}"))
            })
        })
        .collect()
}
