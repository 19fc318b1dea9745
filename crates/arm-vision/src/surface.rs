//! The any-surface detector (`DetectorParams::method = "any-surface"`, issue 21): candies
//! on a table of any colour, in any light, at any scale, with no length in pixels.
//!
//! **Table and light.** On a copy of at most [`LIGHT_SIDE`] px on its long side, the
//! table's chromaticity is the per-channel median of the log-chromaticity (log of each
//! channel minus their mean) of every pixel: the table is most of any photo of candies on
//! it. Pixels within 4 median absolute deviations of it are table (lit or in shadow).
//! The light is the table's colour per channel where it is seen (a maximum filter over a
//! 16th of the frame, so shadows take the light around them), spread into the rest by a
//! normalised Gaussian of the same width. Every pixel is divided by it: the table reads
//! [`TABLE_LEVEL`] in every channel, a shadow is grey, a candy keeps its own chromaticity
//! (a white balance against the table, not against white paper).
//!
//! **Candy pixels** are those whose log-chromaticity lies farther from grey than
//! [`MIN_CHROMA`] or than 4 times the table's own spread there (measured per photo, the
//! noise), or that are darker than [`DARK_LEVEL`] of the table (too dark for a shadow:
//! dark purple and brown read nearly black).
//!
//! **Size.** The candy diameter is twice the area-weighted median height of the distance
//! transform's local maxima of those pixels (holes inside filled); from the camera pose
//! when one is given. The image is then resampled so that a candy is
//! [`WORK_DIAMETER_PX`] across, and every length below is a multiple of the diameter: the
//! same photo at 0.5x and 2x is the same problem.
//!
//! **Candies.** The mask is opened (0.15 d), holes under a tenth of a candy filled
//! (letters, highlights). Inside each connected group the pixels darker (brightness
//! blurred by [`BRIGHTNESS_BLUR`]) than [`SHADOW_CUT`] of the group's median brightness
//! ([`DARK_SHADOW_CUT`] in a dark group; the shadow lines between touching candies) are
//! cut, and the peaks of the distance transform of what is left (above 0.45
//! of a radius, at least 0.6 d apart) are the candies. A dark group (median below
//! [`DARK_LEVEL`]: its shadow lines look like itself) has at least as many candies as its
//! closed and filled area holds typical candies (the median area of the one-peak groups).
//! Pixels go to the nearest peak (2-means style refinement when the area asks for more);
//! a group under [`MIN_FRACTION`] of a typical candy is dropped.
//!
//! **Colour.** Each candy's mean normalised colour (over its core, farther than 0.3 r from
//! the edge) goes to the nearest prototype of the colour model in chromaticity (each
//! channel over their sum) plus a small weight of log brightness ([`BRIGHTNESS_WEIGHT`]),
//! so that a darker exposure keeps the class. With a palette, only its classes compete.

use opencv::core::{self as cvcore, Mat, Point, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::candies::{CandySize, Found};
use crate::detect::{DetectorParams, dilate, kernel, largest_outline};
use crate::error::Result;

/// Long side of the copy the table colour and the light are estimated on, px: a choice of
/// speed (the light varies over a frame, not over a candy).
pub const LIGHT_SIDE: f64 = 256.0;

/// Long side of the copy the candy size is first estimated on, px: a choice of speed (a
/// candy stays tens of px across at this size in any photo of a table-top of candies).
pub const SIZE_SIDE: f64 = 1024.0;

/// The level the table reads after normalisation, every channel (the colour model's
/// prototypes are in this unit: `crate::colour::PAPER_LEVEL`).
pub const TABLE_LEVEL: f32 = crate::colour::PAPER_LEVEL as f32;

/// The candy diameter the image is resampled to, px: a choice (the morphology has a few
/// px to work with, and a 4080 px photo costs what a 1024 px one does).
pub const WORK_DIAMETER_PX: f64 = 48.0;

/// The least log-chromaticity distance from grey of a candy pixel: a choice, between the
/// table's spread in JPEG photos (0.03 to 0.15 measured as 4 deviations) and the palest
/// candy (pink, 0.4).
pub const MIN_CHROMA: f32 = 0.25;

/// Normalised brightness (fraction of the table's) below which a pixel is too dark for a
/// shadow of a candy in room light: a choice (soft shadows stay above half the light).
pub const DARK_LEVEL: f32 = 0.35;

/// Fraction of a group's median brightness below which its pixels are shadow lines
/// between touching candies: a choice (the cut of the paper detector, 0.75, was for
/// brightness before normalisation).
pub const SHADOW_CUT: f32 = 0.6;

/// The shadow cut of a dark group (median below [`DARK_LEVEL`]): a choice measured on
/// `shared/photos/skittles` (0.6, 0.45, 0.3, 0.15 tried: every colour within one on 39,
/// 55, 61, 64 of 100, red exact 95 each); its shadow lines are darker still but its
/// body is near black too.
pub const DARK_SHADOW_CUT: f32 = 0.3;

/// Standard deviation of the blur of the brightness before the shadow cut, in candy
/// diameters: a choice (0.03 and 0.06 tried, alike).
pub const BRIGHTNESS_BLUR: f64 = 0.03;

/// The smallest group kept, in typical candies: a choice (fragments and specks are below,
/// a candy partly hidden at the frame's edge above).
pub const MIN_FRACTION: f64 = 0.35;

/// Weight of log brightness beside chromaticity in the colour distance: a choice (small:
/// classes differ in chromaticity; it only parts colours of one hue, e.g. brown and
/// orange).
pub const BRIGHTNESS_WEIGHT: f64 = 0.05;

/// Offset of the logarithms (levels 0..255): the noise floor of dark pixels.
const LOG_EPS: f32 = 4.0;

type Px3 = [f32; 3];

fn cv_err(what: &'static str) -> crate::error::Error {
    crate::error::Error::InvalidParameter {
        what,
        value: String::new(),
        hint: "internal: an image buffer had an unexpected shape",
    }
}

/// The image's pixels as (B, G, R) floats, row-major.
fn pixels(m: &Mat, rgb: bool) -> Result<Vec<Px3>> {
    let mut out = Vec::with_capacity(m.total());
    for y in 0..m.rows() {
        for p in m.at_row::<cvcore::Vec3b>(y)? {
            let (a, b, c) = (f32::from(p[0]), f32::from(p[1]), f32::from(p[2]));
            out.push(if rgb { [c, b, a] } else { [a, b, c] });
        }
    }
    Ok(out)
}

fn resized(m: &Mat, scale: f64) -> Result<Mat> {
    let mut out = Mat::default();
    #[allow(clippy::cast_possible_truncation, reason = "bounded image sides")]
    let size = Size::new(
        ((f64::from(m.cols()) * scale).round() as i32).max(1),
        ((f64::from(m.rows()) * scale).round() as i32).max(1),
    );
    let interp = if scale < 1.0 {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    };
    imgproc::resize(m, &mut out, size, 0.0, 0.0, interp)?;
    Ok(out)
}

fn log_chroma(p: Px3) -> (Px3, f32) {
    let l = [
        (p[0].max(0.0) + LOG_EPS).ln(),
        (p[1].max(0.0) + LOG_EPS).ln(),
        (p[2].max(0.0) + LOG_EPS).ln(),
    ];
    let m = (l[0] + l[1] + l[2]) / 3.0;
    ([l[0] - m, l[1] - m, l[2] - m], m)
}

fn dist3(a: Px3, b: Px3) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

/// An odd kernel side of at least 3 px, nearest below `v` px.
fn odd(v: f64) -> u32 {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "kernel sides of bounded images"
    )]
    let s = v.max(1.0) as u32;
    (s | 1).max(3)
}

fn morph(src: &Mat, op: i32, k: &Mat) -> Result<Mat> {
    let mut out = Mat::default();
    imgproc::morphology_ex(
        src,
        &mut out,
        op,
        k,
        Point::new(-1, -1),
        1,
        cvcore::BORDER_CONSTANT,
        imgproc::morphology_default_border_value()?,
    )?;
    Ok(out)
}

fn dilated(src: &Mat, k: &Mat) -> Result<Mat> {
    dilate(src, k, cvcore::BORDER_CONSTANT)
}

fn gaussian(src: &Mat, sigma: f64) -> Result<Mat> {
    let mut out = Mat::default();
    imgproc::gaussian_blur(
        src,
        &mut out,
        Size::new(0, 0),
        sigma,
        sigma,
        cvcore::BORDER_REPLICATE,
    )?;
    Ok(out)
}

fn dist_transform(mask: &Mat) -> Result<Mat> {
    let mut out = Mat::default();
    imgproc::distance_transform(mask, &mut out, imgproc::DIST_L2, 5, cvcore::CV_32F)?;
    Ok(out)
}

fn u8_mat(v: &[u8], h: i32) -> Result<Mat> {
    Ok(Mat::from_slice(v)?.reshape(1, h)?.try_clone()?)
}

fn f32_vec(m: &Mat) -> Result<Vec<f32>> {
    let m = if m.is_continuous() {
        m.clone()
    } else {
        m.try_clone()?
    };
    let flat = m.reshape(1, 0)?;
    Ok(flat.data_typed::<f32>()?.to_vec())
}

fn u8_vec(m: &Mat) -> Result<Vec<u8>> {
    if m.is_continuous() {
        Ok(m.data_typed::<u8>()?.to_vec())
    } else {
        Ok(m.try_clone()?.data_typed::<u8>()?.to_vec())
    }
}

/// The photo normalised against the table's colour and light (table = [`TABLE_LEVEL`]),
/// and the table's log-chromaticity noise (4 deviations over the table pixels).
fn normalised(m: &Mat, rgb: bool) -> Result<(Vec<Px3>, f32)> {
    let (w, h) = (m.cols(), m.rows());
    let long = f64::from(w.max(h));
    let s = (LIGHT_SIDE / long).min(1.0);
    let small = resized(m, s)?;
    let (sw, sh) = (small.cols(), small.rows());
    let sp = pixels(&small, rgb)?;
    let chroma: Vec<Px3> = sp.iter().map(|p| log_chroma(*p).0).collect();
    let mut med = [0.0f32; 3];
    for (c, mc) in med.iter_mut().enumerate() {
        let mut v: Vec<f32> = chroma.iter().map(|x| x[c]).collect();
        *mc = median(&mut v);
    }
    let mut d: Vec<f32> = chroma.iter().map(|x| dist3(*x, med)).collect();
    let mad = median(&mut d.clone()).max(1e-3);
    let table: Vec<bool> = d.iter_mut().map(|x| *x < 4.0 * mad).collect();
    // The light: the table's colour where seen, carried over candies and shadows.
    let k = odd(f64::from(sw.max(sh)) / 16.0);
    let ker = kernel(k)?;
    let mut masked = Vec::with_capacity(sp.len() * 3);
    for (p, t) in sp.iter().zip(&table) {
        for c in p {
            masked.push(if *t { *c } else { 0.0 });
        }
    }
    let masked = Mat::from_slice(&masked)?.reshape(3, sh)?.try_clone()?;
    let tmask: Vec<f32> = table.iter().map(|t| if *t { 1.0 } else { 0.0 }).collect();
    let tmask = Mat::from_slice(&tmask)?.reshape(1, sh)?.try_clone()?;
    let num = gaussian(&dilated(&masked, &ker)?, f64::from(k))?;
    let den = f32_vec(&gaussian(&dilated(&tmask, &ker)?, f64::from(k))?)?;
    let num = f32_vec(&num)?;
    let mut light = Vec::with_capacity(num.len());
    for (i, v) in num.iter().enumerate() {
        light.push(v / den[i / 3].max(1e-3));
    }
    let light = Mat::from_slice(&light)?.reshape(3, sh)?.try_clone()?;
    let mut full = Mat::default();
    imgproc::resize(
        &light,
        &mut full,
        Size::new(w, h),
        0.0,
        0.0,
        imgproc::INTER_LINEAR,
    )?;
    let light = f32_vec(&full)?;
    let px = pixels(m, rgb)?;
    let (wu, hu) = (
        usize::try_from(w).map_err(|_| cv_err("width"))?,
        usize::try_from(h).map_err(|_| cv_err("height"))?,
    );
    if light.len() != wu * hu * 3 || px.len() != wu * hu {
        return Err(cv_err("light"));
    }
    let n: Vec<Px3> = px
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let l = &light[3 * i..3 * i + 3];
            [
                p[0] / l[0].max(1.0) * TABLE_LEVEL,
                p[1] / l[1].max(1.0) * TABLE_LEVEL,
                p[2] / l[2].max(1.0) * TABLE_LEVEL,
            ]
        })
        .collect();
    // The table's own chromaticity spread in the normalised photo (the noise).
    let (swu, shu) = (
        usize::try_from(sw).map_err(|_| cv_err("width"))?,
        usize::try_from(sh).map_err(|_| cv_err("height"))?,
    );
    let mut on_table = Vec::new();
    for y in 0..hu {
        let ty = (y * shu / hu).min(shu - 1);
        for x in 0..wu {
            let tx = (x * swu / wu).min(swu - 1);
            if table[ty * swu + tx] {
                on_table.push(log_chroma(n[y * wu + x]).0);
            }
        }
    }
    let mut c: Vec<f32> = on_table.iter().map(|x| dist3(*x, [0.0; 3])).collect();
    let cm = median(&mut c);
    let mut dev: Vec<f32> = c.iter().map(|x| (x - cm).abs()).collect();
    let sig = cm + 1.4826 * median(&mut dev);
    Ok((n, 4.0 * sig))
}

/// The candy mask (255) of a normalised image.
fn candy_mask(n: &[Px3], noise: f32) -> Vec<u8> {
    let min_chroma = MIN_CHROMA.max(noise);
    let dark = (DARK_LEVEL * TABLE_LEVEL + LOG_EPS).ln();
    n.iter()
        .map(|p| {
            let (c, m) = log_chroma(*p);
            if dist3(c, [0.0; 3]) > min_chroma || m < dark {
                255
            } else {
                0
            }
        })
        .collect()
}

/// `mask` (0 / 255) with its holes filled: regions of 0 not touching the border, with at
/// most `max_area` px when given.
fn fill_holes(mask: &Mat, max_area: Option<f64>) -> Result<Mat> {
    let mut inv = Mat::default();
    cvcore::bitwise_not(mask, &mut inv, &cvcore::no_array())?;
    let (mut labels, mut stats, mut cents) = (Mat::default(), Mat::default(), Mat::default());
    let nl = imgproc::connected_components_with_stats(
        &inv,
        &mut labels,
        &mut stats,
        &mut cents,
        4,
        cvcore::CV_32S,
    )?;
    let (w, h) = (mask.cols(), mask.rows());
    let mut fill = vec![false; usize::try_from(nl).unwrap_or(0)];
    for (i, f) in fill.iter_mut().enumerate().skip(1) {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_possible_wrap,
            reason = "< nl"
        )]
        let r = i as i32;
        let x = *stats.at_2d::<i32>(r, imgproc::CC_STAT_LEFT)?;
        let y = *stats.at_2d::<i32>(r, imgproc::CC_STAT_TOP)?;
        let ww = *stats.at_2d::<i32>(r, imgproc::CC_STAT_WIDTH)?;
        let hh = *stats.at_2d::<i32>(r, imgproc::CC_STAT_HEIGHT)?;
        let a = *stats.at_2d::<i32>(r, imgproc::CC_STAT_AREA)?;
        let inside = x > 0 && y > 0 && x + ww < w && y + hh < h;
        *f = inside && max_area.is_none_or(|m| f64::from(a) <= m);
    }
    let mut out = u8_vec(mask)?;
    let lab = labels.data_typed::<i32>()?;
    for (o, l) in out.iter_mut().zip(lab) {
        if fill
            .get(usize::try_from(*l).unwrap_or(0))
            .copied()
            .unwrap_or(false)
        {
            *o = 255;
        }
    }
    u8_mat(&out, h)
}

/// The candy diameter of a mask, px: twice the area-weighted median height of the local
/// maxima of its distance transform (`None` with no candy pixels).
fn diameter_of(mask: &Mat) -> Result<Option<f64>> {
    let k3 =
        imgproc::get_structuring_element(imgproc::MORPH_RECT, Size::new(3, 3), Point::new(-1, -1))?;
    let m = fill_holes(&morph(mask, imgproc::MORPH_OPEN, &k3)?, None)?;
    let dt = dist_transform(&m)?;
    let k5 =
        imgproc::get_structuring_element(imgproc::MORPH_RECT, Size::new(5, 5), Point::new(-1, -1))?;
    let mx = f32_vec(&dilated(&dt, &k5)?)?;
    let dtv = f32_vec(&dt)?;
    let mut peaks: Vec<f32> = dtv
        .iter()
        .zip(&mx)
        .filter(|(v, m)| **v > 2.0 && **v >= **m - 1e-6)
        .map(|(v, _)| *v)
        .collect();
    if peaks.is_empty() {
        return Ok(None);
    }
    peaks.sort_by(f32::total_cmp);
    let total: f64 = peaks.iter().map(|v| f64::from(*v).powi(2)).sum();
    let mut acc = 0.0;
    for v in &peaks {
        acc += f64::from(*v).powi(2);
        if acc >= total / 2.0 {
            return Ok(Some(2.0 * f64::from(*v)));
        }
    }
    Ok(peaks.last().map(|v| 2.0 * f64::from(*v)))
}

pub(crate) fn chroma_feature(v: [f64; 3]) -> [f64; 4] {
    let b = [
        v[0].max(0.0) + 1.0,
        v[1].max(0.0) + 1.0,
        v[2].max(0.0) + 1.0,
    ];
    let s = b[0] + b[1] + b[2];
    [b[0] / s, b[1] / s, b[2] / s, BRIGHTNESS_WEIGHT * s.ln()]
}

/// Runs the any-surface detector: candies of the wanted colours and the candy size used.
pub(crate) fn find(
    m: &Mat,
    rgb: bool,
    params: &DetectorParams,
) -> Result<(Vec<Found>, Vec<Vector<Point>>, CandySize)> {
    let long = f64::from(m.cols().max(m.rows()));
    // 1. The size: from the pose, or measured on a copy of at most SIZE_SIDE px.
    let mut full = None;
    let (d_full, from_pose) = if params.candy_area_px > 0.0 {
        (
            2.0 * (params.candy_area_px / std::f64::consts::PI).sqrt(),
            true,
        )
    } else {
        let s0 = (SIZE_SIDE / long).min(1.0);
        let small;
        let est = if s0 < 1.0 {
            small = resized(m, s0)?;
            &small
        } else {
            m
        };
        let (n, noise) = normalised(est, rgb)?;
        let mask = u8_mat(&candy_mask(&n, noise), est.rows())?;
        let d = diameter_of(&mask)?;
        if s0 == 1.0 {
            // The whole image was normalised: kept for the work image if it is this one.
            full = Some((n, mask));
        }
        match d {
            Some(d) => (d / s0, false),
            None => {
                let size = CandySize {
                    diameter_px: None,
                    from_pose: false,
                };
                return Ok((Vec::new(), Vec::new(), size));
            }
        }
    };
    let size = CandySize {
        diameter_px: Some(d_full),
        from_pose,
    };
    // 2. The work image: a candy WORK_DIAMETER_PX across.
    let s = (WORK_DIAMETER_PX / d_full).clamp(1.0 / 64.0, 4.0);
    let s = if (s - 1.0).abs() < 0.1 { 1.0 } else { s };
    let scaled;
    let work = if s == 1.0 {
        m
    } else {
        scaled = resized(m, s)?;
        &scaled
    };
    let d = d_full * s;
    let r = d / 2.0;
    let (w, h) = (work.cols(), work.rows());
    let wu = usize::try_from(w).map_err(|_| cv_err("width"))?;
    let (n, raw) = match full {
        Some(f) if s == 1.0 => f,
        _ => {
            let (n, noise) = normalised(work, rgb)?;
            let raw = u8_mat(&candy_mask(&n, noise), h)?;
            (n, raw)
        }
    };
    let ker = kernel(odd(0.15 * d))?;
    let fg = fill_holes(
        &morph(&raw, imgproc::MORPH_OPEN, &ker)?,
        Some(0.1 * std::f64::consts::PI * r * r),
    )?;
    let dt = f32_vec(&dist_transform(&fg)?)?;
    let (mut labels, mut stats, mut cents) = (Mat::default(), Mat::default(), Mat::default());
    let nl = imgproc::connected_components_with_stats(
        &fg,
        &mut labels,
        &mut stats,
        &mut cents,
        8,
        cvcore::CV_32S,
    )?;
    let nlu = usize::try_from(nl).unwrap_or(0);
    let lab: Vec<usize> = labels
        .data_typed::<i32>()?
        .iter()
        .map(|l| usize::try_from(*l).unwrap_or(0))
        .collect();
    // Pixels of each group and its median brightness.
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nlu];
    for (i, l) in lab.iter().enumerate() {
        if *l > 0 {
            members[*l].push(i);
        }
    }
    let bright: Vec<f32> = n.iter().map(|p| p[0].max(p[1]).max(p[2])).collect();
    // Blurred a little: the texture of a dark candy (its logo, noise) is not a shadow line.
    let bright = f32_vec(&gaussian(
        &Mat::from_slice(&bright)?.reshape(1, h)?.try_clone()?,
        BRIGHTNESS_BLUR * d,
    )?)?;
    let mut med_v = vec![0.0f32; nlu];
    for (g, mem) in members.iter().enumerate().skip(1) {
        let mut v: Vec<f32> = mem.iter().map(|i| bright[*i]).collect();
        med_v[g] = median(&mut v);
    }
    // Shadow lines cut, then the peaks of what is left.
    let fgv = u8_vec(&fg)?;
    let cut: Vec<u8> = (0..fgv.len())
        .map(|i| {
            if fgv[i] > 0 && bright[i] >= cut_of(med_v[lab[i]]) * med_v[lab[i]] {
                255
            } else {
                0
            }
        })
        .collect();
    let cut = morph(&u8_mat(&cut, h)?, imgproc::MORPH_OPEN, &ker)?;
    let dtc = dist_transform(&cut)?;
    let win = kernel(odd(0.8 * d))?;
    let mx = f32_vec(&dilated(&dtc, &win)?)?;
    let dtc = f32_vec(&dtc)?;
    #[allow(clippy::cast_possible_truncation, reason = "a radius in px")]
    let peak_floor = (0.45 * r) as f32;
    let mut peaks: Vec<Vec<(f64, f64)>> = vec![Vec::new(); nlu];
    let min_sep2 = (0.6 * d).powi(2);
    for (i, v) in dtc.iter().enumerate() {
        if *v > peak_floor && *v >= mx[i] - 1e-6 && lab[i] > 0 {
            #[allow(clippy::cast_precision_loss, reason = "pixel coordinates")]
            let p = ((i % wu) as f64, (i / wu) as f64);
            let ps = &mut peaks[lab[i]];
            if ps
                .iter()
                .all(|q| (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2) > min_sep2)
            {
                ps.push(p);
            }
        }
    }
    let area = |g: usize| -> f64 {
        #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
        let a = members[g].len() as f64;
        a
    };
    let disc = std::f64::consts::PI * r * r;
    let mut singles: Vec<f32> = (1..nlu)
        .filter(|g| area(*g) >= MIN_FRACTION * disc && peaks[*g].len() <= 1)
        .map(|g| {
            #[allow(clippy::cast_possible_truncation, reason = "pixel counts")]
            let a = area(g) as f32;
            a
        })
        .collect();
    let typical = if singles.len() >= 3 {
        f64::from(median(&mut singles))
    } else {
        disc
    };
    // Prototypes of the classes in the chromaticity feature.
    let protos: Vec<([f64; 4], usize)> = params
        .model
        .classes
        .iter()
        .enumerate()
        .flat_map(|(ci, c)| {
            c.prototypes_bgr.iter().map(move |p| {
                (
                    chroma_feature([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]),
                    ci,
                )
            })
        })
        .collect();
    let dark = DARK_LEVEL * TABLE_LEVEL;
    let mut found = Vec::new();
    #[allow(clippy::cast_possible_truncation, reason = "r in px")]
    let core_floor = (0.3 * r) as f32;
    for g in 1..nlu {
        let a = area(g);
        if a < MIN_FRACTION * typical {
            continue;
        }
        let mem = &members[g];
        let mut k = peaks[g].len().max(1);
        if med_v[g] < dark {
            k = k.max(closed_count(&stats, g, mem, wu, d, typical)?);
        }
        #[allow(clippy::cast_precision_loss, reason = "pixel coordinates")]
        let xy = |i: usize| ((i % wu) as f64, (i / wu) as f64);
        let centres = centres_of(&peaks[g], mem, k, xy);
        let owner = |i: usize| -> usize {
            let p = xy(i);
            let mut best = (f64::MAX, 0);
            for (j, c) in centres.iter().enumerate() {
                let dd = (c.0 - p.0).powi(2) + (c.1 - p.1).powi(2);
                if dd < best.0 {
                    best = (dd, j);
                }
            }
            best.1
        };
        let mut parts: Vec<Vec<usize>> = vec![Vec::new(); centres.len()];
        for &i in mem {
            parts[owner(i)].push(i);
        }
        let split_from = u32::try_from(parts.iter().filter(|p| !p.is_empty()).count()).unwrap_or(1);
        for part in parts.iter().filter(|p| !p.is_empty()) {
            let core: Vec<usize> = part
                .iter()
                .copied()
                .filter(|i| dt[*i] > core_floor)
                .collect();
            let px = if core.is_empty() { part } else { &core };
            let mut sum = [0.0f64; 3];
            for &i in px {
                for c in 0..3 {
                    sum[c] += f64::from(n[i][c]);
                }
            }
            #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
            let cnt = px.len() as f64;
            let f = chroma_feature([sum[0] / cnt, sum[1] / cnt, sum[2] / cnt]);
            let mut best = (f64::MAX, 0usize);
            for (p, ci) in &protos {
                let dd: f64 = (0..4).map(|k| (f[k] - p[k]).powi(2)).sum();
                if dd < best.0 {
                    best = (dd, *ci);
                }
            }
            let colour = params.model.classes.get(best.1).map(|c| c.colour);
            let table_bgr = Some([sum[0] / cnt, sum[1] / cnt, sum[2] / cnt]);
            if !params.colours.is_empty() && !colour.is_some_and(|c| params.colours.contains(&c)) {
                continue;
            }
            let Some(shape) = part_shape(part, wu, 1.0 / s)? else {
                continue;
            };
            found.push(Found {
                shape,
                colour,
                group: u32::try_from(g).unwrap_or(u32::MAX),
                split_from,
                table_bgr,
            });
        }
    }
    Ok((found, Vec::new(), size))
}

/// The shadow cut of a group of median brightness `med`.
fn cut_of(med: f32) -> f32 {
    if med < DARK_LEVEL * TABLE_LEVEL {
        DARK_SHADOW_CUT
    } else {
        SHADOW_CUT
    }
}

/// How many typical candies a dark group's outline holds once closed (0.2 d) and filled.
fn closed_count(
    stats: &Mat,
    g: usize,
    mem: &[usize],
    wu: usize,
    d: f64,
    typical: f64,
) -> Result<usize> {
    let gi = i32::try_from(g).map_err(|_| cv_err("group"))?;
    let x0 = *stats.at_2d::<i32>(gi, imgproc::CC_STAT_LEFT)?;
    let y0 = *stats.at_2d::<i32>(gi, imgproc::CC_STAT_TOP)?;
    let bw = *stats.at_2d::<i32>(gi, imgproc::CC_STAT_WIDTH)?;
    let bh = *stats.at_2d::<i32>(gi, imgproc::CC_STAT_HEIGHT)?;
    #[allow(clippy::cast_possible_truncation, reason = "a diameter in px")]
    let pad = d.ceil() as i32;
    let (pw, ph) = (bw + 2 * pad, bh + 2 * pad);
    let mut buf = vec![0u8; usize::try_from(pw * ph).map_err(|_| cv_err("group box"))?];
    let pwu = usize::try_from(pw).map_err(|_| cv_err("group box"))?;
    for &i in mem {
        let (x, y) = (i % wu, i / wu);
        let bx = x + usize::try_from(pad - x0).unwrap_or(0);
        let by = y + usize::try_from(pad - y0).unwrap_or(0);
        if let Some(b) = buf.get_mut(by * pwu + bx) {
            *b = 255;
        }
    }
    let m = u8_mat(&buf, ph)?;
    let closed = fill_holes(
        &morph(&m, imgproc::MORPH_CLOSE, &kernel(odd(0.2 * d))?)?,
        None,
    )?;
    let a = f64::from(cvcore::count_non_zero(&closed)?);
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "small counts"
    )]
    let k = (a / typical).round().max(1.0) as usize;
    Ok(k)
}

/// `k` centres for a group's pixels: its peaks, then the farthest pixel from them while
/// fewer than `k`, refined by a few rounds of k-means (deterministic).
fn centres_of(
    peaks: &[(f64, f64)],
    mem: &[usize],
    k: usize,
    xy: impl Fn(usize) -> (f64, f64),
) -> Vec<(f64, f64)> {
    let mut c: Vec<(f64, f64)> = peaks.to_vec();
    if c.is_empty() {
        #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
        let n = mem.len().max(1) as f64;
        let (sx, sy) = mem.iter().fold((0.0, 0.0), |a, i| {
            let p = xy(*i);
            (a.0 + p.0, a.1 + p.1)
        });
        c.push((sx / n, sy / n));
    }
    if c.len() >= k {
        return c;
    }
    let near = |c: &[(f64, f64)], p: (f64, f64)| {
        c.iter()
            .map(|q| (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2))
            .fold(f64::MAX, f64::min)
    };
    while c.len() < k {
        let far = mem
            .iter()
            .map(|i| xy(*i))
            .max_by(|a, b| near(&c, *a).total_cmp(&near(&c, *b)));
        match far {
            Some(p) => c.push(p),
            None => break,
        }
    }
    for _ in 0..10 {
        let mut acc = vec![(0.0, 0.0, 0.0f64); c.len()];
        for &i in mem {
            let p = xy(i);
            let mut best = (f64::MAX, 0);
            for (j, q) in c.iter().enumerate() {
                let dd = (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2);
                if dd < best.0 {
                    best = (dd, j);
                }
            }
            let a = &mut acc[best.1];
            *a = (a.0 + p.0, a.1 + p.1, a.2 + 1.0);
        }
        for (q, a) in c.iter_mut().zip(&acc) {
            if a.2 > 0.0 {
                *q = (a.0 / a.2, a.1 / a.2);
            }
        }
    }
    c
}

/// The outline of a part's pixels, in the input image's px (`back` = 1 / work scale).
fn part_shape(part: &[usize], wu: usize, back: f64) -> Result<Option<crate::detect::Shape>> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for &i in part {
        let (x, y) = (i % wu, i / wu);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 == usize::MAX {
        return Ok(None);
    }
    let (bw, bh) = (x1 - x0 + 3, y1 - y0 + 3);
    let mut buf = vec![0u8; bw * bh];
    for &i in part {
        let (x, y) = (i % wu - x0 + 1, i / wu - y0 + 1);
        buf[y * bw + x] = 255;
    }
    let m = u8_mat(&buf, i32::try_from(bh).map_err(|_| cv_err("part"))?)?;
    let origin = Point::new(
        i32::try_from(x0).map_err(|_| cv_err("part"))? - 1,
        i32::try_from(y0).map_err(|_| cv_err("part"))? - 1,
    );
    let Some(sh) = largest_outline(&m, origin)? else {
        return Ok(None);
    };
    if (back - 1.0).abs() < 1e-12 {
        return Ok(Some(sh));
    }
    #[allow(clippy::cast_possible_truncation, reason = "image coordinates")]
    let contour: Vector<Point> = sh
        .contour
        .iter()
        .map(|p| {
            Point::new(
                (f64::from(p.x) * back).round() as i32,
                (f64::from(p.y) * back).round() as i32,
            )
        })
        .collect();
    let mut out = crate::detect::shape(contour)?;
    // The centroid and area of the work image, scaled (more exact than the rounded outline).
    out.centroid = nalgebra::Point2::new(sh.centroid.x * back, sh.centroid.y * back);
    out.area = sh.area * back * back;
    Ok(Some(out))
}

/// The colour of every candy the any-surface detector finds in `image` (every class of
/// the model), normalised against the table (table = [`TABLE_LEVEL`]): what
/// [`crate::learn::learn`] fits a colour model to.
///
/// # Errors
/// As [`crate::detect::detect`].
pub fn candy_colours(
    image: &crate::image::ImageView<'_>,
    params: &DetectorParams,
) -> Result<Vec<[f64; 3]>> {
    let mut p = params.clone();
    p.colours = Vec::new();
    p.method = crate::detect::Method::AnySurface;
    p.validate()?;
    let rgb = image.format() == crate::image::PixelFormat::Rgb;
    image.with_mat(|m| {
        crate::detect::check_input(m, image.format())?;
        let (found, _, _) = find(m, rgb, &p)?;
        Ok(found.iter().filter_map(|f| f.table_bgr).collect())
    })
}
