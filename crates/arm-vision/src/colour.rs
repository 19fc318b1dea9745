//! Colour classification of candy pixels: the light normalised against the white paper,
//! then a lookup table from quantised (B, G, R) to a colour class.
//!
//! **Light.** The paper's illumination is estimated on an 8x subsampled frame: a maximum
//! filter wider than a group of candies (so the candies vanish and only the paper stays),
//! smoothed by a box filter of the same width; where that is below [`LIGHT_FLOOR`] of the
//! same estimate over a window 3.5 times wider (a cluster wider than the window), the
//! latter stands in. Every pixel is divided by the estimate of
//! its 8x8 block and scaled so that paper reads [`PAPER_LEVEL`] in every channel: one set
//! of colours then holds from the bright centre to the corners at half the light, and from
//! photo to photo.
//!
//! **Colours.** A [`ColourModel`] is data: for each class a few prototype colours in
//! normalised (B, G, R), plus prototypes of the background (paper, its shadows, the grey
//! rims of candies). A pixel takes the class of its nearest prototype (Euclidean in
//! normalised B, G, R). The model is turned once into a table of 2^18 entries indexed by
//! the top 6 bits of each channel ([`Lut`]), so the hot loop is a multiply, a shift and a
//! load per channel and one load per pixel: no HSV conversion, no band tests.
//!
//! **Where the prototypes come from** ([`ColourModel::lab`]): the Skittles colours (red,
//! orange, yellow, green, purple) are k-means centres (k = 8 and 10) of the non-paper
//! pixels of every second photo of `shared/photos/skittles` after this normalisation,
//! named by hand (the grey clusters at candy rims and highlights became background). The
//! Smarties colours (and a second prototype of red, orange, yellow and green) are the
//! albedos of [`crate::scene`]'s renderer relative to its table, chosen by hand for the
//! lab's candies. Users fit their own and load them from a file ([`ColourModel::load`]).

use std::path::Path;
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, read_text};
pub use crate::scene::CandyColour;

/// The level (0..255) that white paper reads after normalisation, in every channel.
pub const PAPER_LEVEL: f64 = 220.0;

/// The most prototype colours of a model, background and classes together (building the
/// lookup table takes a time proportional to their number).
pub const MAX_PROTOTYPES: usize = 1024;

/// One colour class: its name and prototype colours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourClass {
    /// The candy colour.
    pub colour: CandyColour,
    /// Prototype colours, normalised (B, G, R) 0..255 (paper = [`PAPER_LEVEL`]).
    #[serde(deserialize_with = "crate::error::exact_each")]
    pub prototypes_bgr: Vec<[u8; 3]>,
    /// Pixels of a region darker (max channel) than this fraction of the region's median
    /// are the shadow lines between touching candies and are cut before splitting
    /// (0 = no cut, for dark candies whose shadows look like themselves).
    #[serde(default = "default_shadow_cut")]
    pub shadow_cut: f64,
}

fn default_shadow_cut() -> f64 {
    0.75
}

/// A colour model: classes and background prototypes. Serialisable (JSON or TOML).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ColourModel {
    /// Prototype colours of the background (paper, shadows, rims), normalised (B, G, R).
    #[serde(deserialize_with = "crate::error::exact_each")]
    pub background_bgr: Vec<[u8; 3]>,
    /// The candy classes (at most 254).
    pub classes: Vec<ColourClass>,
}

impl Default for ColourModel {
    fn default() -> Self {
        Self::lab()
    }
}

fn class(colour: CandyColour, prototypes_bgr: &[[u8; 3]], shadow_cut: f64) -> ColourClass {
    ColourClass {
        colour,
        prototypes_bgr: prototypes_bgr.to_vec(),
        shadow_cut,
    }
}

impl ColourModel {
    /// The lab's model: the five Skittles colours fitted on the shared photos and the
    /// eight Smarties colours of the renderer (see the module doc for the method).
    #[must_use]
    pub fn lab() -> Self {
        use CandyColour as C;
        ColourModel {
            background_bgr: vec![
                [220, 220, 220],
                [180, 180, 180],
                [140, 140, 140],
                [100, 100, 100],
                [75, 75, 75],
                [94, 121, 115],
            ],
            classes: vec![
                class(
                    C::Red,
                    &[
                        [12, 11, 104],
                        [7, 5, 77],
                        [12, 11, 125],
                        [12, 14, 182],
                        [40, 45, 240],
                    ],
                    0.75,
                ),
                class(C::Orange, &[[7, 59, 180], [10, 98, 246]], 0.75),
                class(C::Yellow, &[[13, 150, 181], [21, 202, 246]], 0.75),
                class(C::Green, &[[9, 102, 13], [31, 142, 39]], 0.75),
                class(C::Purple, &[[9, 7, 19], [48, 54, 59], [90, 26, 78]], 0.5),
                class(C::Blue, &[[181, 65, 21]], 0.75),
                class(C::Pink, &[[168, 116, 246]], 0.75),
                class(C::Brown, &[[40, 60, 75]], 0.5),
            ],
        }
    }

    /// The class index (0-based) of a colour, if the model has it.
    #[must_use]
    pub fn index_of(&self, colour: CandyColour) -> Option<usize> {
        self.classes.iter().position(|c| c.colour == colour)
    }

    /// The model restricted to the colours of `palette` (the colours a user knows are
    /// there). Each class not listed is merged into the listed class nearest to it (the
    /// smallest distance between their prototypes): what is a candy and what is
    /// background stays as the whole model says, and every candy is given the nearest of
    /// the listed colours (pink to red, lime to green).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an empty palette or a colour the model lacks.
    pub fn restricted(&self, palette: &[CandyColour]) -> Result<Self> {
        if palette.is_empty() {
            return Err(Error::InvalidParameter {
                what: "palette",
                value: "[]".into(),
                hint: "list at least one colour, e.g. red,yellow,green,purple",
            });
        }
        let mut classes: Vec<ColourClass> = Vec::with_capacity(palette.len());
        for &c in palette {
            let Some(i) = self.index_of(c) else {
                return Err(Error::InvalidParameter {
                    what: "palette",
                    value: c.name().into(),
                    hint: "a colour of the colour model (see its classes)",
                });
            };
            if !classes.iter().any(|k| k.colour == c) {
                classes.push(self.classes[i].clone());
            }
        }
        let d2 = |a: &[u8; 3], b: &[u8; 3]| -> i32 {
            (0..3)
                .map(|k| (i32::from(a[k]) - i32::from(b[k])).pow(2))
                .sum()
        };
        let gap = |a: &ColourClass, b: &ColourClass| -> i32 {
            a.prototypes_bgr
                .iter()
                .flat_map(|p| b.prototypes_bgr.iter().map(move |q| d2(p, q)))
                .min()
                .unwrap_or(i32::MAX)
        };
        let kept = classes.len();
        for other in self.classes.iter().filter(|c| !palette.contains(&c.colour)) {
            let nearest = (0..kept).min_by_key(|&k| gap(&classes[k], other));
            if let Some(k) = nearest {
                let protos = other.prototypes_bgr.clone();
                classes[k].prototypes_bgr.extend(protos);
            }
        }
        Ok(ColourModel {
            background_bgr: self.background_bgr.clone(),
            classes,
        })
    }

    /// Checks that there is at least one class, every class and the background have
    /// prototypes, no colour appears twice and cuts lie in 0..1.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        let bad = |what, value: String, hint| Err(Error::InvalidParameter { what, value, hint });
        if self.classes.is_empty() || self.classes.len() > 254 {
            return bad(
                "colour model classes",
                format!("{}", self.classes.len()),
                "give 1..=254 classes",
            );
        }
        let prototypes = self.background_bgr.len()
            + self
                .classes
                .iter()
                .map(|c| c.prototypes_bgr.len())
                .sum::<usize>();
        if prototypes > MAX_PROTOTYPES {
            return bad(
                "colour model prototypes",
                format!("{prototypes}"),
                "at most 1024 in all (background and classes); the table is built from each",
            );
        }
        if self.background_bgr.is_empty() {
            return bad(
                "colour model background",
                "[]".into(),
                "give at least one background prototype, e.g. [220, 220, 220]",
            );
        }
        for (i, c) in self.classes.iter().enumerate() {
            if c.prototypes_bgr.is_empty() {
                return bad(
                    "colour class",
                    c.colour.name().into(),
                    "every class needs at least one prototype colour",
                );
            }
            if self.classes[..i].iter().any(|d| d.colour == c.colour) {
                return bad(
                    "colour class",
                    c.colour.name().into(),
                    "each colour appears once (give it several prototypes instead)",
                );
            }
            if !(0.0..1.0).contains(&c.shadow_cut) {
                return bad(
                    "shadow_cut",
                    format!("{}", c.shadow_cut),
                    "must be in 0..1 (0 = no cut)",
                );
            }
        }
        Ok(())
    }

    /// Reads a model from a JSON or TOML file (by extension; JSON otherwise).
    ///
    /// # Errors
    /// [`Error::Io`] when unreadable, [`Error::Format`] when not a model,
    /// [`Error::InvalidParameter`] when invalid.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = read_text(path)?;
        let toml = path.extension().is_some_and(|e| e == "toml");
        let m: ColourModel = if toml {
            toml::from_str(&text).map_err(|e| e.to_string())
        } else {
            serde_json::from_str(&text).map_err(|e| e.to_string())
        }
        .map_err(|reason| Error::Format {
            what: "colour-model",
            path: path.to_path_buf(),
            reason: format!("not a colour model ({reason}); see ColourModel::lab() for the fields"),
        })?;
        m.validate()?;
        Ok(m)
    }
}

/// Bits kept per channel in the table index.
pub const LUT_BITS: u32 = 6;

/// A lookup table from quantised normalised (B, G, R) to a class: 0 = background,
/// `i + 1` = `model.classes[i]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lut {
    table: Vec<u8>,
}

impl Lut {
    /// Builds the table of a model (nearest prototype of each cell's centre).
    ///
    /// # Errors
    /// As [`ColourModel::validate`].
    pub fn new(model: &ColourModel) -> Result<Self> {
        model.validate()?;
        let mut protos: Vec<([i32; 3], u8)> = model
            .background_bgr
            .iter()
            .map(|p| (widen(*p), 0))
            .collect();
        for (i, c) in model.classes.iter().enumerate() {
            #[allow(clippy::cast_possible_truncation, reason = "validated <= 254 classes")]
            let id = (i + 1) as u8;
            protos.extend(c.prototypes_bgr.iter().map(|p| (widen(*p), id)));
        }
        let n = 1usize << LUT_BITS;
        let step = 256 / n as i32;
        let mut table = vec![0u8; n * n * n];
        for (idx, cell) in table.iter_mut().enumerate() {
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_possible_wrap,
                reason = "< 64"
            )]
            let q = |shift: u32| ((idx >> shift) & (n - 1)) as i32 * step + step / 2;
            let v = [q(2 * LUT_BITS), q(LUT_BITS), q(0)];
            let mut best = i32::MAX;
            for (p, id) in &protos {
                let d = (0..3).map(|k| (v[k] - p[k]).pow(2)).sum::<i32>();
                if d < best {
                    best = d;
                    *cell = *id;
                }
            }
        }
        Ok(Lut { table })
    }

    /// The class of a normalised (B, G, R) pixel.
    #[must_use]
    #[inline]
    pub fn class_of(&self, b: u8, g: u8, r: u8) -> u8 {
        let s = 8 - LUT_BITS;
        let i = (usize::from(b >> s) << (2 * LUT_BITS))
            | (usize::from(g >> s) << LUT_BITS)
            | usize::from(r >> s);
        self.table[i]
    }
}

fn widen(p: [u8; 3]) -> [i32; 3] {
    [i32::from(p[0]), i32::from(p[1]), i32::from(p[2])]
}

/// The table of `model`, built once per distinct model (the last few are kept).
pub(crate) fn lut_for(model: &ColourModel) -> Result<Arc<Lut>> {
    static CACHE: Mutex<Vec<(ColourModel, Arc<Lut>)>> = Mutex::new(Vec::new());
    if let Ok(cache) = CACHE.lock() {
        if let Some((_, l)) = cache.iter().find(|(m, _)| m == model) {
            return Ok(Arc::clone(l));
        }
    }
    let lut = Arc::new(Lut::new(model)?);
    if let Ok(mut cache) = CACHE.lock() {
        if cache.len() >= 4 {
            cache.remove(0);
        }
        cache.push((model.clone(), Arc::clone(&lut)));
    }
    Ok(lut)
}

/// Where the paper estimate of the narrow window falls below this fraction of the wide
/// window's (3.5 times wider), the latter's share is used: inside a group of candies wider
/// than the narrow window.
pub const LIGHT_FLOOR: f64 = 0.75;

/// Block size of the illumination estimate, px.
pub const LIGHT_BLOCK: usize = 8;

/// Per-block gains that bring the paper to [`PAPER_LEVEL`]: `(gains, blocks_x, blocks_y)`,
/// gains as 8.8 fixed point per channel in the image's channel order.
///
/// `window_px` is the width of the maximum filter, px of the full frame (wider than any
/// group of candies).
pub(crate) fn light_gains(
    bgr: &opencv::core::Mat,
    window_px: u32,
) -> Result<(Vec<[u16; 3]>, usize, usize)> {
    use opencv::core::{self as cvcore, Mat, Point, Size};
    use opencv::imgproc;
    use opencv::prelude::*;
    let (w, h) = (bgr.cols(), bgr.rows());
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_possible_wrap,
        reason = "8"
    )]
    let b = LIGHT_BLOCK as i32;
    let (bw, bh) = ((w + b - 1) / b, (h + b - 1) / b);
    let mut small = Mat::default();
    imgproc::resize(
        bgr,
        &mut small,
        Size::new(bw, bh),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )?;
    let paper = |window_px: u32| -> Result<Mat> {
        #[allow(clippy::cast_possible_wrap, reason = "validated <= 4096")]
        let k = ((window_px as i32 / b) | 1).max(3);
        let ker = imgproc::get_structuring_element(
            imgproc::MORPH_ELLIPSE,
            Size::new(k, k),
            Point::new(-1, -1),
        )?;
        let max = crate::detect::dilate(&small, &ker, cvcore::BORDER_REPLICATE)?;
        let mut bg = Mat::default();
        imgproc::blur(
            &max,
            &mut bg,
            Size::new(k, k),
            Point::new(-1, -1),
            cvcore::BORDER_REPLICATE,
        )?;
        Ok(bg)
    };
    // The narrow window follows the light closely; the wide one (times `floor`) stands in
    // where a group of candies is wider than the narrow window.
    let near = paper(window_px)?;
    let far = paper(window_px.saturating_mul(7) / 2)?;
    let mut far_scaled = Mat::default();
    far.convert_to(&mut far_scaled, -1, LIGHT_FLOOR, 0.0)?;
    let mut bg = Mat::default();
    cvcore::max(&near, &far_scaled, &mut bg)?;
    let (bwu, bhu) = (
        usize::try_from(bw).unwrap_or(0),
        usize::try_from(bh).unwrap_or(0),
    );
    let mut gains = Vec::with_capacity(bwu * bhu);
    for y in 0..bh {
        let row = bg.at_row::<cvcore::Vec3b>(y)?;
        for px in row {
            let g = |v: u8| -> u16 {
                // A dark block (no paper seen, e.g. a black frame) is left as it is.
                let v = f64::from(v).max(PAPER_LEVEL / 8.0);
                #[allow(
                    clippy::cast_possible_truncation,
                    clippy::cast_sign_loss,
                    reason = "<= 2048"
                )]
                let q = (PAPER_LEVEL * 256.0 / v).round() as u16;
                q
            };
            gains.push([g(px[0]), g(px[1]), g(px[2])]);
        }
    }
    Ok((gains, bwu, bhu))
}

/// Normalises and classifies every pixel: the class image (0 = background, `i + 1` =
/// class `i`) and the normalised brightness (max channel), both row-major `w * h`.
/// `rgb` says the bytes are (R, G, B).
pub(crate) fn classify(
    bgr: &opencv::core::Mat,
    lut: &Lut,
    window_px: u32,
    normalise: bool,
    rgb: bool,
) -> Result<(Vec<u8>, Vec<u8>)> {
    use opencv::prelude::*;
    let (w, h) = (
        usize::try_from(bgr.cols()).unwrap_or(0),
        usize::try_from(bgr.rows()).unwrap_or(0),
    );
    let (gains, bw, _) = if normalise {
        light_gains(bgr, window_px)?
    } else {
        (vec![[256, 256, 256]], 1, 1)
    };
    let mut labels = vec![0u8; w * h];
    let mut bright = vec![0u8; w * h];
    let scale = |v: u8, g: u16| -> u8 {
        let x = (u32::from(v) * u32::from(g)) >> 8;
        #[allow(clippy::cast_possible_truncation, reason = "clamped to 255")]
        let y = x.min(255) as u8;
        y
    };
    for y in 0..h {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_possible_wrap,
            reason = "< 2^31"
        )]
        let row = bgr.at_row::<opencv::core::Vec3b>(y as i32)?;
        let grow = if normalise {
            &gains[(y / LIGHT_BLOCK) * bw..(y / LIGHT_BLOCK + 1) * bw]
        } else {
            &gains[..1]
        };
        let out = &mut labels[y * w..(y + 1) * w];
        let br = &mut bright[y * w..(y + 1) * w];
        for (x, px) in row.iter().enumerate() {
            let g = if normalise {
                grow[x / LIGHT_BLOCK]
            } else {
                grow[0]
            };
            let (c0, c1, c2) = (scale(px[0], g[0]), scale(px[1], g[1]), scale(px[2], g[2]));
            let (b, gg, r) = if rgb { (c2, c1, c0) } else { (c0, c1, c2) };
            out[x] = lut.class_of(b, gg, r);
            br[x] = b.max(gg).max(r);
        }
    }
    Ok((labels, bright))
}
