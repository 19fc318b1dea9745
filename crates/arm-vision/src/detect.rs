//! Candy detection. By default (no HSV `bands`): the light normalised against the paper,
//! every pixel classified by a colour model through a lookup table ([`crate::colour`]),
//! regions per colour, touching candies split by a size prior ([`crate::candies`]), one
//! centroid per candy. With HSV `bands` (the report's method, [`DetectorParams::report`]):
//! the union of the bands as the mask, morphology, contours, shape filters, splitting at
//! the cores of the distance transform.
//!
//! ```no_run
//! use arm_vision::detect::{detect, DetectorParams};
//! use arm_vision::image::load_image;
//! let img = load_image("table.png").unwrap();
//! for b in detect(&img.view().unwrap(), &DetectorParams::default()).unwrap() {
//!     println!("red candy at ({:.1}, {:.1}) px, {:.0} px^2", b.centroid_px.x, b.centroid_px.y, b.area_px);
//! }
//! ```

use nalgebra::Point2;
use opencv::core::{self as cvcore, Mat, Point, Rect, Scalar, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Intrinsics, pixels_to_plane};
pub use crate::candies::CandySize;
use crate::candies::Found;
use crate::colour::{CandyColour, ColourModel};
use crate::error::{Error, Result, finite};
use crate::image::{Image, ImageView, PixelFormat};
use arm_core::Pose;

/// An inclusive box in OpenCV's 8-bit HSV space: H 0..180 (degrees / 2), S and V 0..255.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsvRange {
    /// Lowest (H, S, V) kept.
    #[serde(deserialize_with = "crate::error::exact")]
    pub lower: [u8; 3],
    /// Highest (H, S, V) kept.
    #[serde(deserialize_with = "crate::error::exact")]
    pub upper: [u8; 3],
}

/// The widest brightness blur before the shadow cut, px ([`DetectorParams::shadow_blur_px`]):
/// a candy is about 30 px across in the course's photos; OpenCV's time grows with it.
pub const MAX_SHADOW_BLUR_PX: f64 = 25.0;
/// The candy diameter, px, of the development photos (`shared/photos/skittles`, 1024 x
/// 768): the median over the 100 photos of the first estimate of the diameter (from the
/// distance transform of the candy-coloured regions, see `candies::diameter_from_labels`;
/// quartiles 62.7 and 65.9). The model path's lengths in px (`light_window_px` 136, `open_px` 5,
/// `min_area_px` 300, `shadow_blur_px` 1.5) were chosen on those photos, so they hold at
/// this diameter and are scaled from it (a measurement, not a choice).
pub const REFERENCE_DIAMETER_PX: f64 = 64.3;

/// Everything the detector can be tuned with. Serialisable, so users keep their own
/// lighting's thresholds in a file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorParams {
    /// HSV colour bands whose union is the mask (red needs two: it wraps around H = 180).
    /// Empty (the default): the colour model classifies instead.
    pub bands: Vec<HsvRange>,
    /// The colour model (prototype colours per class) used when `bands` is empty.
    pub model: ColourModel,
    /// Colours to report (with the model); empty = every class of the model.
    pub colours: Vec<CandyColour>,
    /// Divide by the paper's illumination before classifying (with the model).
    pub normalise_light: bool,
    /// Width of the window of the paper-illumination estimate, px at
    /// `reference_diameter_px`: wider than any group of candies, narrower than the light's
    /// changes.
    pub light_window_px: u32,
    /// Expected area of one candy, px^2 (from a camera pose: [`candy_area_px`]); 0 = from
    /// the image (the typical single candy over all colours).
    pub candy_area_px: f64,
    /// With the model: the candy diameter, px, at which the lengths in px of these
    /// settings (`light_window_px`, `open_px`, `min_area_px`, `shadow_blur_px`) hold.
    /// Each is used as that multiple of the image's own candy diameter (from
    /// `candy_area_px`, or estimated from the image), so the same scene at any
    /// resolution or camera distance is measured alike. 0 = lengths in px as given.
    pub reference_diameter_px: f64,
    /// Smallest distance between the centres of two touching candies, in candy radii
    /// (with the model; 2 = just touching).
    pub peak_separation: f64,
    /// Standard deviation of the blur of the brightness before the shadow cut, px.
    pub shadow_blur_px: f64,
    /// With the model: a part of a region (its pixels nearest to one peak) of at least
    /// this many typical candies (the image's median single candy, or `candy_area_px`)
    /// that is also elongated is split in two (0 = never).
    pub split_area: f64,
    /// The elongation (ratio of the standard deviations along the major and minor axis;
    /// 1 for a disc, 2.2 for two touching discs) from which such a part is split.
    pub split_elongation: f64,
    /// With the model: a peak whose part is less than this fraction of its region's
    /// colour (paper and shadow in the gap between touching candies) is dropped while its
    /// region keeps two or more (0 = never).
    pub min_part_colour: f64,
    /// Side of the elliptic kernel of the morphological opening that removes specks, px
    /// (0 = none).
    pub open_px: u32,
    /// Side of the kernel of the closing that fills cracks (highlights, noise), px (0 = none).
    pub close_px: u32,
    /// Smallest blob kept, px^2.
    pub min_area_px: f64,
    /// Largest blob kept (after splitting), px^2.
    pub max_area_px: f64,
    /// Smallest circularity 4 pi A / P^2 kept (1 for a disc, less for ragged outlines).
    pub min_circularity: f64,
    /// Smallest convexity (area / convex hull area) of a kept blob after splitting.
    pub min_convexity: f64,
    /// Split blobs whose convexity is below this into candies (distance transform);
    /// 0 disables splitting.
    pub split_below_convexity: f64,
    /// Cores of a blob are where the distance to its edge exceeds this fraction of the
    /// largest distance; each core becomes one candy.
    pub split_core_fraction: f64,
    /// Compute the exact mask only around places a 4x subsampled frame flags (same
    /// result, several times faster on a sparse table; needs `open_px >= 5`).
    pub coarse_to_fine: bool,
    /// Which colour-model detector runs (when `bands` is empty): `paper` (white paper,
    /// the lengths of these settings) or `any-surface` (the table's colour and light
    /// estimated from the photo, every length a multiple of the candy diameter;
    /// [`crate::surface`]).
    pub method: Method,
    /// The colours present (with the model; empty = every class): the model keeps only
    /// these classes and every candy is given the nearest of them (pink to red, lime to
    /// green; [`ColourModel::restricted`]).
    pub palette: Vec<CandyColour>,
}

/// The colour-model detector of [`DetectorParams::method`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Candies on white paper, lengths in px at `reference_diameter_px`.
    #[default]
    Paper,
    /// Candies on any surface, in any light, at any scale.
    AnySurface,
}

impl Method {
    /// The method of a name (`paper`, `any-surface`).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Method> {
        match name {
            "paper" => Some(Method::Paper),
            "any-surface" => Some(Method::AnySurface),
            _ => None,
        }
    }
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self::red()
    }
}

impl DetectorParams {
    /// Default red detector: the lab colour model ([`ColourModel::lab`]) reporting red
    /// candies, light normalised, size prior from the image; opening 5 px; candies of
    /// 300..40000 px^2.
    #[must_use]
    pub fn red() -> Self {
        DetectorParams {
            colours: vec![CandyColour::Red],
            ..Self::all_colours()
        }
    }

    /// As [`DetectorParams::red`], reporting every colour of the model.
    #[must_use]
    pub fn all_colours() -> Self {
        DetectorParams {
            bands: Vec::new(),
            model: ColourModel::lab(),
            colours: Vec::new(),
            normalise_light: true,
            light_window_px: 136,
            candy_area_px: 0.0,
            // Scaling is opt-in until the crash on random frames (issue 21) is found.
            reference_diameter_px: 0.0,
            peak_separation: 1.5,
            shadow_blur_px: 1.5,
            split_area: 1.5,
            split_elongation: 1.4,
            min_part_colour: 0.65,
            ..Self::hsv_red()
        }
    }

    /// The HSV red detector of earlier versions: H 0..4 and the wrap-around band
    /// 170..180, S >= 150, V >= 25; opening 5 px, closing 7 px; blobs of 300..40000 px^2.
    ///
    /// The report's band (H 0..10, S and V >= 145; [`DetectorParams::report`]) also takes
    /// orange (H 6..9 on real Skittles under room light) and misses dark reds (V 25..90
    /// there); pink sits at H 160..170 with S < 150, brown at H 8..12.
    #[must_use]
    pub fn hsv_red() -> Self {
        DetectorParams {
            model: ColourModel::lab(),
            colours: vec![CandyColour::Red],
            normalise_light: true,
            light_window_px: 136,
            candy_area_px: 0.0,
            reference_diameter_px: 0.0,
            peak_separation: 1.5,
            shadow_blur_px: 1.5,
            split_area: 1.5,
            split_elongation: 1.4,
            min_part_colour: 0.65,
            bands: vec![
                HsvRange {
                    lower: [0, 150, 25],
                    upper: [4, 255, 255],
                },
                HsvRange {
                    lower: [170, 150, 25],
                    upper: [180, 255, 255],
                },
            ],
            open_px: 5,
            close_px: 7,
            min_area_px: 300.0,
            max_area_px: 40_000.0,
            min_circularity: 0.2,
            min_convexity: 0.75,
            split_below_convexity: 0.93,
            split_core_fraction: 0.5,
            coarse_to_fine: true,
            method: Method::Paper,
            palette: Vec::new(),
        }
    }

    /// The report's thresholds, lower (0, 145, 145), upper (10, 255, 255), plus the band
    /// near H = 180 it missed, with the default filters.
    #[must_use]
    pub fn report() -> Self {
        DetectorParams {
            bands: vec![
                HsvRange {
                    lower: [0, 145, 145],
                    upper: [10, 255, 255],
                },
                HsvRange {
                    lower: [170, 145, 145],
                    upper: [180, 255, 255],
                },
            ],
            ..Self::hsv_red()
        }
    }

    /// Checks ranges and finiteness.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value: String, hint| Err(Error::InvalidParameter { what, value, hint });
        if self.bands.is_empty() {
            self.model.validate()?;
        }
        if let Some(c) = self
            .palette
            .iter()
            .find(|c| self.bands.is_empty() && self.model.index_of(**c).is_none())
        {
            return bad(
                "palette",
                c.name().to_string(),
                "a colour of the palette must be a class of the colour model",
            );
        }
        if let Some(c) = self
            .colours
            .iter()
            .find(|c| !self.palette.is_empty() && !self.palette.contains(c))
        {
            return bad(
                "colours",
                c.name().to_string(),
                "a colour to report must be in the palette: add it there or report another",
            );
        }
        if self.light_window_px < 16 || self.light_window_px > 4096 {
            return bad(
                "light_window_px",
                format!("{}", self.light_window_px),
                "16..=4096 px, wider than a group of candies",
            );
        }
        for b in &self.bands {
            if b.lower[0] > 180 || b.upper[0] > 180 || (0..3).any(|i| b.lower[i] > b.upper[i]) {
                return bad(
                    "HSV band",
                    format!("{:?}..{:?}", b.lower, b.upper),
                    "need lower <= upper per channel and H <= 180 (OpenCV scale)",
                );
            }
        }
        for (what, v) in [
            ("min_area_px", self.min_area_px),
            ("max_area_px", self.max_area_px),
            ("min_circularity", self.min_circularity),
            ("min_convexity", self.min_convexity),
            ("split_below_convexity", self.split_below_convexity),
            ("split_core_fraction", self.split_core_fraction),
            ("candy_area_px", self.candy_area_px),
            ("reference_diameter_px", self.reference_diameter_px),
            ("peak_separation", self.peak_separation),
            ("shadow_blur_px", self.shadow_blur_px),
            ("split_area", self.split_area),
            ("split_elongation", self.split_elongation),
            ("min_part_colour", self.min_part_colour),
        ] {
            finite(what, v)?;
            if v < 0.0 {
                return bad(what, format!("{v}"), "must be >= 0");
            }
        }
        if self.shadow_blur_px > MAX_SHADOW_BLUR_PX {
            return bad(
                "shadow_blur_px",
                format!("{}", self.shadow_blur_px),
                "0..=25 px (a blur wider than a candy erases the shadow lines it looks for; 0 = none)",
            );
        }
        if self.min_area_px > self.max_area_px {
            return bad(
                "min_area_px",
                format!("{} > max {}", self.min_area_px, self.max_area_px),
                "min_area_px must not exceed max_area_px",
            );
        }
        if self.min_part_colour > 1.0 {
            return bad(
                "min_part_colour",
                format!("{}", self.min_part_colour),
                "a fraction in 0..=1 (0 = keep every peak), e.g. 0.65",
            );
        }
        if self.split_core_fraction <= 0.0 || self.split_core_fraction >= 1.0 {
            return bad(
                "split_core_fraction",
                format!("{}", self.split_core_fraction),
                "must be in (0, 1), e.g. 0.5",
            );
        }
        if self.open_px > 101 || self.close_px > 101 {
            return bad(
                "open_px/close_px",
                format!("{}/{}", self.open_px, self.close_px),
                "kernels are 0..=101 px",
            );
        }
        Ok(())
    }
}

/// One detected candy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// Centroid from the outline's moments, px (x right, y down, origin at the top-left
    /// pixel's centre).
    pub centroid_px: Point2<f64>,
    /// Area inside the outline, px^2.
    pub area_px: f64,
    /// 4 pi A / P^2: 1 for a disc.
    pub circularity: f64,
    /// Area / convex-hull area: 1 for a convex outline.
    pub convexity: f64,
    /// Mean colour inside the outline, (B, G, R) 0..255.
    pub mean_bgr: [f64; 3],
    /// Bounding box `(x, y, width, height)`, px.
    pub bbox: [i32; 4],
    /// Number of candies its connected region was split into (1 when it stood alone).
    pub split_from: u32,
    /// Its colour class (`None` with HSV bands).
    pub colour: Option<CandyColour>,
    /// Index of the connected region (touching group) it came from, unique in one call.
    pub group: u32,
}

/// Detects candies in a BGR, RGB image (3 channels). Returns them sorted by row then
/// column; an image with no such candy gives an empty list.
///
/// # Errors
/// [`Error::BadChannels`] for a grey image, [`Error::InvalidParameter`] for bad params.
pub fn detect(image: &ImageView<'_>, params: &DetectorParams) -> Result<Vec<Blob>> {
    image.with_mat(|m| run(m, image.format(), params, false).map(|(b, _, _)| b))
}

/// As [`detect`], also returning the candy size the detector used (from the pose's
/// `candy_area_px`, or estimated from the image) and, with `debug`, the annotated image
/// of [`detect_debug`].
///
/// # Errors
/// As [`detect`].
pub fn detect_sized(
    image: &ImageView<'_>,
    params: &DetectorParams,
    debug: bool,
) -> Result<(Vec<Blob>, CandySize, Option<Image>)> {
    image.with_mat(|m| {
        let (b, dbg, size) = run(m, image.format(), params, debug)?;
        let dbg = match dbg {
            Some(d) => Some(Image::from_mat(&d)?),
            None => None,
        };
        Ok((b, size, dbg))
    })
}

/// As [`detect`], also returning an annotated BGR copy of the image: the mask's outlines
/// in yellow (rejected) and green (kept), each candy's centroid and index in white.
///
/// # Errors
/// As [`detect`].
pub fn detect_debug(image: &ImageView<'_>, params: &DetectorParams) -> Result<(Vec<Blob>, Image)> {
    image.with_mat(|m| {
        let (b, dbg, _) = run(m, image.format(), params, true)?;
        let dbg = dbg.ok_or(Error::InvalidParameter {
            what: "debug image",
            value: String::new(),
            hint: "internal: debug image missing",
        })?;
        Ok((b, Image::from_mat(&dbg)?))
    })
}

/// As [`detect`] on an OpenCV matrix (8-bit, 3 channels, BGR).
///
/// # Errors
/// As [`detect`]; [`Error::EmptyImage`] for an empty matrix.
pub fn detect_mat(bgr: &Mat, params: &DetectorParams) -> Result<Vec<Blob>> {
    run(bgr, PixelFormat::Bgr, params, false).map(|(b, _, _)| b)
}

/// The binary colour mask after morphology (255 = candidate pixel), as a grey image.
///
/// # Errors
/// As [`detect`].
pub fn colour_mask(image: &ImageView<'_>, params: &DetectorParams) -> Result<Image> {
    image.with_mat(|m| {
        check_input(m, image.format())?;
        params.validate()?;
        if params.bands.is_empty() {
            return Image::from_mat(&crate::candies::mask(
                m,
                image.format() == PixelFormat::Rgb,
                params,
            )?);
        }
        Image::from_mat(&mask(m, image.format(), params)?)
    })
}

/// The expected area of one candy in the image, px^2, from the camera model and pose:
/// a disc of `diameter_m` on the table plane `table_z` seen at the distance of the
/// table point under the image centre.
///
/// # Errors
/// [`Error::RayParallel`] / [`Error::RayAway`] when the centre ray misses the table,
/// [`Error::InvalidParameter`] for a non-positive diameter.
pub fn candy_area_px(
    intrinsics: &Intrinsics,
    camera: &Pose,
    table_z: f64,
    diameter_m: f64,
) -> Result<f64> {
    if finite("diameter_m", diameter_m)? <= 0.0 {
        return Err(Error::InvalidParameter {
            what: "diameter_m",
            value: format!("{diameter_m}"),
            hint: "must be > 0, e.g. 0.011",
        });
    }
    let c = Point2::new(intrinsics.cx, intrinsics.cy);
    let p = pixels_to_plane(intrinsics, camera, &[c], table_z)?;
    let o = camera.translation.vector;
    let axis = camera.rotation * nalgebra::Vector3::z();
    let depth = p.first().map_or(0.0, |p| (p.coords - o).dot(&axis));
    let d_px = 0.5 * (intrinsics.fx + intrinsics.fy) * diameter_m / depth.max(1e-6);
    Ok(std::f64::consts::PI / 4.0 * d_px * d_px)
}

pub(crate) fn check_input(m: &Mat, format: PixelFormat) -> Result<()> {
    if m.empty() || m.rows() <= 0 || m.cols() <= 0 {
        return Err(Error::EmptyImage {
            width: usize::try_from(m.cols()).unwrap_or(0),
            height: usize::try_from(m.rows()).unwrap_or(0),
        });
    }
    if m.typ() != cvcore::CV_8UC3 || format == PixelFormat::Gray {
        return Err(Error::BadChannels {
            expected: 3,
            got: m.channels(),
            cv_type: m.typ(),
        });
    }
    Ok(())
}

pub(crate) fn kernel(side: u32) -> Result<Mat> {
    // A side of 0 means no morphology: a 1 px kernel leaves the mask as it is (OpenCV
    // asserts on an empty one).
    #[allow(clippy::cast_possible_wrap, reason = "validated <= 101")]
    let s = side.max(1) as i32;
    Ok(imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(s, s),
        Point::new(-1, -1),
    )?)
}

/// The colour mask after morphology as one frame-sized matrix.
fn mask(m: &Mat, format: PixelFormat, params: &DetectorParams) -> Result<Mat> {
    let parts = masks(m, format, params)?;
    let mut full =
        Mat::new_rows_cols_with_default(m.rows(), m.cols(), cvcore::CV_8UC1, Scalar::all(0.0))?;
    for (off, part) in parts {
        let r = Rect::new(off.x, off.y, part.cols(), part.rows());
        let mut dst = Mat::roi_mut(&mut full, r)?;
        part.copy_to(&mut dst)?;
    }
    Ok(full)
}

/// The colour mask after morphology, as disjoint windows `(top-left corner, mask)`: the
/// whole frame, or (coarse-to-fine) only where a 4x subsampled frame shows the colour.
///
/// A region that survives an opening of >= 5 px contains a 5x5 block, hence a sample of
/// the subsampled frame, so the windows hold every region of the whole-frame mask; each
/// window's border band, where morphology sees the window's edge, is cleared (its
/// margin is wide enough that no region reaches it).
fn masks(m: &Mat, format: PixelFormat, params: &DetectorParams) -> Result<Vec<(Point, Mat)>> {
    const STEP: i32 = 4;
    let (w, h) = (m.cols(), m.rows());
    if !params.coarse_to_fine || params.open_px < 5 || w < 16 * STEP || h < 16 * STEP {
        return Ok(vec![(Point::new(0, 0), mask_full(m, format, params)?)]);
    }
    let mut small = Mat::default();
    imgproc::resize(
        m,
        &mut small,
        Size::new(w / STEP, h / STEP),
        0.0,
        0.0,
        imgproc::INTER_NEAREST,
    )?;
    let coarse = mask_raw(&small, format, params)?;
    let mut labels = Mat::default();
    let mut stats = Mat::default();
    let mut cents = Mat::default();
    let n = imgproc::connected_components_with_stats(
        &coarse,
        &mut labels,
        &mut stats,
        &mut cents,
        8,
        cvcore::CV_32S,
    )?;
    // Speckled frames (colour noise everywhere): the whole frame is cheaper.
    if n > 300 {
        return Ok(vec![(Point::new(0, 0), mask_full(m, format, params)?)]);
    }
    // How far morphology reaches (erosion + dilation of each kernel), and so the band
    // along a window's edge whose mask is not exact; a region reaches at most a sample
    // step plus half a closing beyond its samples, so windows extend past that.
    #[allow(clippy::cast_possible_wrap, reason = "validated <= 101")]
    let (open_r, close_r) = ((params.open_px / 2) as i32, (params.close_px / 2) as i32);
    let reach = 2 * (open_r + close_r);
    let outer = reach + STEP + close_r + 4;
    let (sx, sy) = (
        f64::from(w) / f64::from(small.cols()),
        f64::from(h) / f64::from(small.rows()),
    );
    let frame = Rect::new(0, 0, w, h);
    let mut wins: Vec<Rect> = Vec::with_capacity(usize::try_from(n).unwrap_or(0));
    for i in 1..n {
        let l = f64::from(*stats.at_2d::<i32>(i, imgproc::CC_STAT_LEFT)?);
        let t = f64::from(*stats.at_2d::<i32>(i, imgproc::CC_STAT_TOP)?);
        let bw = f64::from(*stats.at_2d::<i32>(i, imgproc::CC_STAT_WIDTH)?);
        let bh = f64::from(*stats.at_2d::<i32>(i, imgproc::CC_STAT_HEIGHT)?);
        #[allow(clippy::cast_possible_truncation, reason = "pixel coordinates")]
        let (x0, y0, x1, y1) = (
            (l * sx).floor() as i32 - outer,
            (t * sy).floor() as i32 - outer,
            ((l + bw) * sx).ceil() as i32 + outer,
            ((t + bh) * sy).ceil() as i32 + outer,
        );
        wins.push(Rect::new(x0, y0, x1 - x0, y1 - y0) & frame);
    }
    // Merge overlapping windows so that every region lies in exactly one.
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for i in 0..wins.len() {
            for j in i + 1..wins.len() {
                if (wins[i] & wins[j]).area() > 0 {
                    wins[i] = wins[i] | wins[j];
                    wins.swap_remove(j);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    let band = reach;
    let mut out = Vec::with_capacity(wins.len());
    for win in wins {
        let sub = Mat::roi(m, win)?;
        let mut part = mask_full(&sub, format, params)?;
        let (ww, wh) = (win.width, win.height);
        let mut clear = Vec::new();
        if win.x > 0 {
            clear.push(Rect::new(0, 0, band.min(ww), wh));
        }
        if win.y > 0 {
            clear.push(Rect::new(0, 0, ww, band.min(wh)));
        }
        if win.x + ww < w {
            clear.push(Rect::new((ww - band).max(0), 0, band.min(ww), wh));
        }
        if win.y + wh < h {
            clear.push(Rect::new(0, (wh - band).max(0), ww, band.min(wh)));
        }
        for r in clear {
            Mat::roi_mut(&mut part, r)?.set_to(&Scalar::all(0.0), &cvcore::no_array())?;
        }
        out.push((Point::new(win.x, win.y), part));
    }
    Ok(out)
}

/// The colour mask after morphology, computed on every pixel of `m`.
fn mask_full(
    m: &impl cvcore::ToInputArray,
    format: PixelFormat,
    params: &DetectorParams,
) -> Result<Mat> {
    let mut acc = mask_raw(m, format, params)?;
    for (op, side) in [
        (imgproc::MORPH_OPEN, params.open_px),
        (imgproc::MORPH_CLOSE, params.close_px),
    ] {
        if side > 1 {
            let src = std::mem::take(&mut acc);
            imgproc::morphology_ex(
                &src,
                &mut acc,
                op,
                &kernel(side)?,
                Point::new(-1, -1),
                1,
                cvcore::BORDER_CONSTANT,
                imgproc::morphology_default_border_value()?,
            )?;
        }
    }
    Ok(acc)
}

/// The union of the colour bands, no morphology.
fn mask_raw(
    m: &impl cvcore::ToInputArray,
    format: PixelFormat,
    params: &DetectorParams,
) -> Result<Mat> {
    let code = if format == PixelFormat::Rgb {
        imgproc::COLOR_RGB2HSV
    } else {
        imgproc::COLOR_BGR2HSV
    };
    let mut hsv = Mat::default();
    imgproc::cvt_color(m, &mut hsv, code, 0)?;
    let mut acc = Mat::default();
    let mut band = Mat::default();
    for (i, b) in params.bands.iter().enumerate() {
        let lo = Scalar::new(
            f64::from(b.lower[0]),
            f64::from(b.lower[1]),
            f64::from(b.lower[2]),
            0.0,
        );
        let hi = Scalar::new(
            f64::from(b.upper[0]),
            f64::from(b.upper[1]),
            f64::from(b.upper[2]),
            0.0,
        );
        if i == 0 {
            cvcore::in_range(&hsv, &lo, &hi, &mut acc)?;
        } else {
            cvcore::in_range(&hsv, &lo, &hi, &mut band)?;
            let mut out = Mat::default();
            cvcore::bitwise_or(&acc, &band, &mut out, &cvcore::no_array())?;
            acc = out;
        }
    }
    Ok(acc)
}

/// Shape of one outline.
pub(crate) struct Shape {
    pub contour: Vector<Point>,
    pub area: f64,
    pub circularity: f64,
    pub convexity: f64,
    pub centroid: Point2<f64>,
    pub bbox: Rect,
}

pub(crate) fn shape(contour: Vector<Point>) -> Result<Shape> {
    let mo = imgproc::moments(&contour, false)?;
    let area = mo.m00.abs();
    let perimeter = imgproc::arc_length(&contour, true)?;
    let mut hull = Vector::<Point>::new();
    imgproc::convex_hull(&contour, &mut hull, false, true)?;
    let hull_area = imgproc::contour_area(&hull, false)?;
    let circularity = if perimeter > 0.0 {
        4.0 * std::f64::consts::PI * area / (perimeter * perimeter)
    } else {
        0.0
    };
    let convexity = if hull_area > 0.0 {
        (area / hull_area).min(1.0)
    } else {
        0.0
    };
    let centroid = if area > 0.0 {
        Point2::new(mo.m10 / mo.m00, mo.m01 / mo.m00)
    } else {
        let p = contour.get(0).unwrap_or_default();
        Point2::new(f64::from(p.x), f64::from(p.y))
    };
    let bbox = imgproc::bounding_rect(&contour)?;
    Ok(Shape {
        contour,
        area,
        circularity,
        convexity,
        centroid,
        bbox,
    })
}

pub(crate) fn contours_of(mask: &Mat, offset: Point) -> Result<Vector<Vector<Point>>> {
    let mut cs = Vector::<Vector<Point>>::new();
    imgproc::find_contours(
        mask,
        &mut cs,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_SIMPLE,
        offset,
    )?;
    Ok(cs)
}

/// The region of a shape filled in a mask of its bounding box plus `pad` pixels each side.
fn region_mask(s: &Shape, pad: i32) -> Result<Mat> {
    fill_mask(s, s.bbox, pad)
}

/// A mask covering `rect` (plus `pad` pixels each side) with the shape's contour filled.
pub(crate) fn fill_mask(s: &Shape, rect: Rect, pad: i32) -> Result<Mat> {
    let (w, h) = (rect.width + 2 * pad, rect.height + 2 * pad);
    let mut roi = Mat::new_rows_cols_with_default(h, w, cvcore::CV_8UC1, Scalar::all(0.0))?;
    let mut one = Vector::<Vector<Point>>::new();
    one.push(s.contour.clone());
    imgproc::draw_contours(
        &mut roi,
        &one,
        0,
        Scalar::all(255.0),
        imgproc::FILLED,
        imgproc::LINE_8,
        &cvcore::no_array(),
        i32::MAX,
        Point::new(pad - rect.x, pad - rect.y),
    )?;
    Ok(roi)
}

/// Splits a region into candies at the cores of its distance transform; `None` when it
/// has a single core.
fn split(s: &Shape, frac: f64) -> Result<Option<Vec<Shape>>> {
    let pad = 2;
    let r = s.bbox;
    let (w, h) = (r.width + 2 * pad, r.height + 2 * pad);
    let roi = region_mask(s, pad)?;
    let mut dist = Mat::default();
    imgproc::distance_transform(&roi, &mut dist, imgproc::DIST_L2, 3, cvcore::CV_32F)?;
    let mut max = 0.0;
    cvcore::min_max_loc(&dist, None, Some(&mut max), None, None, &cvcore::no_array())?;
    // Raise the core threshold until the region falls apart: candies that overlap in an
    // oblique view have a wide neck and separate only at higher fractions. A single
    // (elliptic) candy keeps one core at every fraction.
    let mut found: Option<(Mat, Vec<i32>)> = None;
    let mut f = frac;
    while f < 0.86 {
        let mut core = Mat::default();
        imgproc::threshold(&dist, &mut core, f * max, 255.0, imgproc::THRESH_BINARY)?;
        let mut core8 = Mat::default();
        core.convert_to(&mut core8, cvcore::CV_8U, 1.0, 0.0)?;
        let mut labels = Mat::default();
        let mut stats = Mat::default();
        let mut cents = Mat::default();
        let n = imgproc::connected_components_with_stats(
            &core8,
            &mut labels,
            &mut stats,
            &mut cents,
            8,
            cvcore::CV_32S,
        )?;
        // Ignore crumbs of core (a few pixels on a ragged edge): a real core of a candy
        // that touches another one is a disc of radius ~ (1 - f) * max.
        let keep = if f > frac { 0.3 } else { 0.1 };
        let min_core = (std::f64::consts::PI * ((1.0 - f) * max).powi(2) * keep).max(4.0);
        let mut ids = Vec::new();
        for i in 1..n {
            let area = f64::from(*stats.at_2d::<i32>(i, imgproc::CC_STAT_AREA)?);
            if area >= min_core {
                ids.push(i);
            }
        }
        if ids.len() >= 2 {
            found = Some((labels, ids));
            break;
        }
        f += 0.1;
    }
    let Some((labels, ids)) = found else {
        return Ok(None);
    };
    // Each pixel of the region goes to the nearest core (distance to the core's pixels,
    // so the cut runs along the neck between candies).
    let mut to_core: Vec<Mat> = Vec::with_capacity(ids.len());
    for &id in &ids {
        let mut not_core = Mat::default();
        cvcore::compare(
            &labels,
            &Scalar::all(f64::from(id)),
            &mut not_core,
            cvcore::CMP_NE,
        )?;
        let mut d = Mat::default();
        imgproc::distance_transform(&not_core, &mut d, imgproc::DIST_L2, 3, cvcore::CV_32F)?;
        to_core.push(d);
    }
    let mut parts = blank_masks(ids.len(), h, w)?;
    for y in 0..h {
        let row = roi.at_row::<u8>(y)?;
        for (x, &v) in row.iter().enumerate() {
            if v == 0 {
                continue;
            }
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_possible_wrap,
                reason = "x < w <= i32::MAX"
            )]
            let xi = x as i32;
            let mut best = 0;
            let mut best_d = f32::INFINITY;
            for (k, d) in to_core.iter().enumerate() {
                let dk = *d.at_2d::<f32>(y, xi)?;
                if dk < best_d {
                    best_d = dk;
                    best = k;
                }
            }
            *parts[best].at_2d_mut::<u8>(y, xi)? = 255;
        }
    }
    largest_outlines(&parts, Point::new(r.x - pad, r.y - pad)).map(Some)
}

/// `k` black single-channel masks of `h` x `w` pixels.
fn blank_masks(k: usize, h: i32, w: i32) -> Result<Vec<Mat>> {
    let mut parts = Vec::with_capacity(k);
    for _ in 0..k {
        parts.push(Mat::new_rows_cols_with_default(
            h,
            w,
            cvcore::CV_8UC1,
            Scalar::all(0.0),
        )?);
    }
    Ok(parts)
}

/// The largest outline of each part mask (the candy), offset by `origin`; parts without
/// one are left out.
fn largest_outlines(parts: &[Mat], origin: Point) -> Result<Vec<Shape>> {
    let mut out = Vec::with_capacity(parts.len());
    for p in parts {
        out.extend(largest_outline(p, origin)?);
    }
    Ok(out)
}

/// The largest outline in `mask`, offset by `origin`, if it has any.
pub(crate) fn largest_outline(mask: &Mat, origin: Point) -> Result<Option<Shape>> {
    let mut best: Option<Shape> = None;
    for c in contours_of(mask, origin)? {
        let sh = shape(c)?;
        if best.as_ref().is_none_or(|b| sh.area > b.area) {
            best = Some(sh);
        }
    }
    Ok(best)
}

/// The mask (255) of the pixels of `labels` equal to `label`.
pub(crate) fn label_mask(labels: &Mat, label: usize) -> Result<Mat> {
    let mut mask = Mat::default();
    #[allow(clippy::cast_precision_loss, reason = "labels are small counts")]
    cvcore::compare(
        labels,
        &Scalar::all(label as f64),
        &mut mask,
        cvcore::CMP_EQ,
    )?;
    Ok(mask)
}

/// `src` dilated once by `kernel`, `border` outside the image.
pub(crate) fn dilate(src: &Mat, kernel: &Mat, border: i32) -> Result<Mat> {
    let mut out = Mat::default();
    imgproc::dilate(
        src,
        &mut out,
        kernel,
        Point::new(-1, -1),
        1,
        border,
        imgproc::morphology_default_border_value()?,
    )?;
    Ok(out)
}

/// Draws `contours` on `d` in `colour` (BGR), `thickness` px.
fn draw_outlines(
    d: &mut Mat,
    contours: &Vector<Vector<Point>>,
    colour: Scalar,
    thickness: i32,
) -> Result<()> {
    imgproc::draw_contours(
        d,
        contours,
        -1,
        colour,
        thickness,
        imgproc::LINE_8,
        &cvcore::no_array(),
        i32::MAX,
        Point::new(0, 0),
    )?;
    Ok(())
}

/// Splits a region that is still not convex after [`split`] into `round(area /
/// single_area)` strips of equal area across its long axis (candies in a row whose cores
/// do not separate, e.g. when a logo or highlight bites into one of them).
fn split_by_area(s: &Shape, single_area: f64) -> Result<Option<Vec<Shape>>> {
    let ratio = s.area / single_area;
    if !(1.6..=8.0).contains(&ratio) {
        return Ok(None);
    }
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "2..=8"
    )]
    let k = ratio.round() as usize;
    let pad = 2;
    let r = s.bbox;
    let (w, h) = (r.width + 2 * pad, r.height + 2 * pad);
    let roi = region_mask(s, pad)?;
    let mo = imgproc::moments(&roi, true)?;
    if mo.m00 <= 0.0 {
        return Ok(None);
    }
    let (cx, cy) = (mo.m10 / mo.m00, mo.m01 / mo.m00);
    let theta = 0.5 * (2.0 * mo.mu11).atan2(mo.mu20 - mo.mu02);
    let (ax, ay) = (theta.cos(), theta.sin());
    let mut proj: Vec<(f64, i32, i32)> = Vec::new();
    for y in 0..h {
        let row = roi.at_row::<u8>(y)?;
        for (x, &v) in row.iter().enumerate() {
            if v != 0 {
                #[allow(
                    clippy::cast_possible_truncation,
                    clippy::cast_possible_wrap,
                    reason = "x < w"
                )]
                let xi = x as i32;
                let t = (f64::from(xi) - cx) * ax + (f64::from(y) - cy) * ay;
                proj.push((t, xi, y));
            }
        }
    }
    proj.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = proj.len();
    let mut parts = blank_masks(k, h, w)?;
    for (i, (_, x, y)) in proj.iter().enumerate() {
        let part = (i * k / n).min(k - 1);
        *parts[part].at_2d_mut::<u8>(*y, *x)? = 255;
    }
    largest_outlines(&parts, Point::new(r.x - pad, r.y - pad)).map(Some)
}

fn mean_colour(bgr: &Mat, s: &Shape, format: PixelFormat) -> Result<[f64; 3]> {
    let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
    let r = s.bbox & full;
    if r.width <= 0 || r.height <= 0 {
        return Ok([0.0; 3]);
    }
    let m = fill_mask(s, r, 0)?;
    let sub = Mat::roi(bgr, r)?;
    let c = cvcore::mean(&sub, &m)?;
    Ok(if format == PixelFormat::Rgb {
        [c[2], c[1], c[0]]
    } else {
        [c[0], c[1], c[2]]
    })
}

fn run(
    m: &Mat,
    format: PixelFormat,
    params: &DetectorParams,
    want_debug: bool,
) -> Result<(Vec<Blob>, Option<Mat>, CandySize)> {
    check_input(m, format)?;
    params.validate()?;
    let restricted;
    let params = if params.palette.is_empty() || !params.bands.is_empty() {
        params
    } else {
        // The paper detector merges the other classes into the palette's (its background
        // decision rests on them); the any-surface one decides candy or table first, so
        // only the palette's classes compete.
        let model = if params.method == Method::AnySurface {
            let mut m = params.model.clone();
            m.classes.retain(|c| params.palette.contains(&c.colour));
            m
        } else {
            params.model.restricted(&params.palette)?
        };
        restricted = DetectorParams {
            model,
            palette: Vec::new(),
            ..params.clone()
        };
        &restricted
    };
    let (kept, rejected, size) = if params.bands.is_empty() && params.method == Method::AnySurface {
        crate::surface::find(m, format == PixelFormat::Rgb, params)?
    } else if params.bands.is_empty() {
        crate::candies::find(m, format == PixelFormat::Rgb, params)?
    } else {
        let (k, r) = run_hsv(m, format, params, want_debug)?;
        let size = CandySize {
            diameter_px: (params.candy_area_px > 0.0)
                .then(|| (4.0 * params.candy_area_px / std::f64::consts::PI).sqrt()),
            from_pose: params.candy_area_px > 0.0,
        };
        (k, r, size)
    };
    let mut blobs = Vec::with_capacity(kept.len());
    for f in &kept {
        let s = &f.shape;
        blobs.push(Blob {
            centroid_px: s.centroid,
            area_px: s.area,
            circularity: s.circularity,
            convexity: s.convexity,
            mean_bgr: mean_colour(m, s, format)?,
            bbox: [s.bbox.x, s.bbox.y, s.bbox.width, s.bbox.height],
            split_from: f.split_from,
            colour: f.colour,
            group: f.group,
        });
    }
    blobs.sort_by(|a, b| {
        (a.centroid_px.y, a.centroid_px.x)
            .partial_cmp(&(b.centroid_px.y, b.centroid_px.x))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // Groups numbered in the order their first candy appears (row by row).
    let mut seen: Vec<u32> = Vec::new();
    for b in &mut blobs {
        let g = match seen.iter().position(|&g| g == b.group) {
            Some(i) => i,
            None => {
                seen.push(b.group);
                seen.len() - 1
            }
        };
        b.group = u32::try_from(g).unwrap_or(u32::MAX);
    }
    let debug = if want_debug {
        Some(draw_debug(m, format, &kept, rejected, &blobs, size)?)
    } else {
        None
    };
    Ok((blobs, debug, size))
}

/// The HSV-band path: candies and rejected outlines.
fn run_hsv(
    m: &Mat,
    format: PixelFormat,
    params: &DetectorParams,
    want_debug: bool,
) -> Result<(Vec<Found>, Vec<Vector<Point>>)> {
    let mut contours = Vector::<Vector<Point>>::new();
    for (off, part) in masks(m, format, params)? {
        for c in contours_of(&part, off)? {
            contours.push(c);
        }
    }
    let mut kept: Vec<(Shape, u32, usize)> = Vec::new();
    let mut rejected: Vec<Vector<Point>> = Vec::new();
    let mut shapes = Vec::with_capacity(contours.len());
    for c in contours {
        let s = shape(c)?;
        if s.area < params.min_area_px {
            if want_debug {
                rejected.push(s.contour);
            }
        } else {
            shapes.push(s);
        }
    }
    // The typical area of one candy in this image: the median of the convex blobs.
    let mut single: Vec<f64> = shapes
        .iter()
        .filter(|s| s.convexity >= params.split_below_convexity)
        .map(|s| s.area)
        .collect();
    single.sort_by(f64::total_cmp);
    let single_area = single.get(single.len() / 2).copied();
    for (region, s) in shapes.into_iter().enumerate() {
        // Split, then split the parts that are still not convex (a pair left inside a
        // cluster), three rounds at most.
        let mut group: Vec<Shape> = vec![s];
        if params.split_below_convexity > 0.0 {
            for _ in 0..3 {
                let mut next = Vec::with_capacity(group.len());
                let mut changed = false;
                for p in group {
                    if p.convexity < params.split_below_convexity {
                        if let Some(parts) = split(&p, params.split_core_fraction)? {
                            next.extend(parts);
                            changed = true;
                            continue;
                        }
                    }
                    next.push(p);
                }
                group = next;
                if !changed {
                    break;
                }
            }
            if let Some(single) = single_area {
                let mut next = Vec::with_capacity(group.len());
                for p in group {
                    if p.convexity < params.split_below_convexity {
                        if let Some(parts) = split_by_area(&p, single)? {
                            next.extend(parts);
                            continue;
                        }
                    }
                    next.push(p);
                }
                group = next;
            }
        }
        #[allow(clippy::cast_possible_truncation, reason = "a handful of parts")]
        let n = group.len() as u32;
        for p in group {
            let ok = p.area >= params.min_area_px
                && p.area <= params.max_area_px
                && p.circularity >= params.min_circularity
                && p.convexity >= params.min_convexity;
            if ok {
                kept.push((p, n, region));
            } else if want_debug {
                rejected.push(p.contour);
            }
        }
    }
    let found = kept
        .into_iter()
        .map(|(shape, n, region)| Found {
            shape,
            colour: None,
            group: u32::try_from(region).unwrap_or(u32::MAX),
            split_from: n,
            table_bgr: None,
        })
        .collect();
    Ok((found, rejected))
}

/// The annotated copy of the image: rejected outlines yellow, candies green, centroids
/// and indices white.
fn draw_debug(
    m: &Mat,
    format: PixelFormat,
    kept: &[Found],
    rejected: Vec<Vector<Point>>,
    blobs: &[Blob],
    size: CandySize,
) -> Result<Mat> {
    let mut d = Mat::default();
    if format == PixelFormat::Rgb {
        imgproc::cvt_color(m, &mut d, imgproc::COLOR_RGB2BGR, 0)?;
    } else {
        m.copy_to(&mut d)?;
    }
    let rej: Vector<Vector<Point>> = rejected.into_iter().collect();
    draw_outlines(&mut d, &rej, Scalar::new(0.0, 255.0, 255.0, 0.0), 1)?;
    let acc: Vector<Vector<Point>> = kept.iter().map(|f| f.shape.contour.clone()).collect();
    draw_outlines(&mut d, &acc, Scalar::new(0.0, 255.0, 0.0, 0.0), 2)?;
    for (i, b) in blobs.iter().enumerate() {
        #[allow(clippy::cast_possible_truncation, reason = "pixel coordinates")]
        let c = Point::new(
            b.centroid_px.x.round() as i32,
            b.centroid_px.y.round() as i32,
        );
        imgproc::circle(&mut d, c, 3, Scalar::all(255.0), -1, imgproc::LINE_8, 0)?;
        imgproc::put_text(
            &mut d,
            &format!("{i}"),
            c + Point::new(6, -6),
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.6,
            Scalar::all(255.0),
            2,
            imgproc::LINE_8,
            false,
        )?;
    }
    // The candy size, top left, with a circle of that diameter.
    if let Some(dia) = size.diameter_px {
        let from = if size.from_pose { "pose" } else { "image" };
        imgproc::put_text(
            &mut d,
            &format!("candy diameter {dia:.1} px ({from})"),
            Point::new(8, 24),
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.7,
            Scalar::new(255.0, 0.0, 255.0, 0.0),
            2,
            imgproc::LINE_8,
            false,
        )?;
        #[allow(clippy::cast_possible_truncation, reason = "a candy's size in px")]
        let r = (0.5 * dia).round().clamp(1.0, 10_000.0) as i32;
        imgproc::circle(
            &mut d,
            Point::new(8 + r, 36 + r),
            r,
            Scalar::new(255.0, 0.0, 255.0, 0.0),
            2,
            imgproc::LINE_8,
            0,
        )?;
    }
    Ok(d)
}
