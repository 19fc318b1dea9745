//! The colour-model detector behind [`crate::detect::detect`]: light normalised against
//! the paper, every pixel classified through a lookup table ([`crate::colour`]), regions
//! per colour, and touching candies split by a size prior.
//!
//! **Size prior.** With a camera pose the expected candy area follows from the intrinsics
//! and the distance to the table ([`crate::detect::candy_area_px`], passed as
//! `DetectorParams::candy_area_px`); for a photo it is estimated from the image: the
//! median height of the distance-transform peaks of every region of every colour is the
//! radius of one candy.
//!
//! **Splitting** (chosen by measurement on the 100 labelled photos of
//! `shared/photos/skittles`: every second photo by name for fitting, the others held out;
//! red counts exact on the fitting half, in the prototype of `scripts/vision_peer.py`):
//! area division by the typical area 8/50; one core threshold of the distance transform
//! 9/50; distance-transform peaks with non-maximum suppression 19/50; the same after
//! cutting the dark shadow lines between touching candies 46/50 (held out 46/50); with the
//! brightness blurred (sigma 1.5 px) and a lower cut for dark colours 47/50. So: inside a
//! region, pixels darker than the class's `shadow_cut` times the region's median
//! brightness are cut, the distance transform of what is left gives peaks (higher than
//! half a radius, at least `peak_separation` radii apart, highest first), one candy per
//! peak, and every pixel of the region goes to the nearest peak, so that each candy gets
//! its own centroid and area. With these steps alone (every colour of the lab model): red
//! exact on 91 of 100 photos (47 of the fitting half, 44 held out), every colour within
//! one on 89 (45 and 44).
//!
//! **Peaks checked against the size and the colour** (issue 13). The misses were a pair of
//! candies pressed so closely that no shadow line parts them (one peak for two, often at
//! the end of a column) and peaks on the paper seen in the gap between four candies (the
//! region is filled inside its outline). The typical candy of the image is the median
//! pixel count of the regions of every colour that have one peak (over all 100 photos,
//! one-peak regions that are one candy measure 0.5..1.3 of it, mostly 0.8..1.2, with an
//! elongation below 1.7; the six merged pairs 1.6..1.9, elongation 2.0..2.5). Then, per
//! region: while its largest part (the pixels nearest to one peak) covers at least
//! `split_area` = 1.5 typical candies and is elongated (major / minor standard deviation
//! at least `split_elongation` = 1.4; 1 for a disc, sqrt 5 for two touching discs), it is
//! split in two by 2-means of its pixels; a part of a packed group takes its share of the
//! gaps (up to about 4 / pi of a candy) but stays round. Then, while two or more peaks are
//! left, a peak whose part is less than `min_part_colour` = 0.65 of the region's colour is
//! dropped (real candies' parts are 0.7..1, logos and highlights included; gap peaks
//! 0.47..0.59). The three values were chosen on the fitting half only (red exact 49/50 at
//! 1.5 and 0.65; the plateau of `min_part_colour` is 0.6..0.7, 0.75 loses 3 photos). Red
//! exact on 98 of 100 (49 fitting, 49 held out), every colour within one on 95 (48, 47).

use opencv::core::{self as cvcore, Mat, Point, Rect, Scalar, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::colour::{CandyColour, classify, lut_for};
use crate::detect::{
    DetectorParams, Shape, contours_of, dilate, fill_mask, kernel, label_mask, largest_outline,
    shape,
};
use crate::error::Result;

/// One candy found by the colour-model path.
pub(crate) struct Found {
    pub shape: Shape,
    pub colour: Option<CandyColour>,
    pub group: u32,
    pub split_from: u32,
    /// Its mean colour normalised against the table (the any-surface detector only).
    pub table_bgr: Option<[f64; 3]>,
}

/// A connected region of one colour class.
struct Region {
    class: usize,
    shape: Shape,
    /// The region filled, in its bounding box plus `PAD` px.
    roi: Mat,
    /// Distance transform of the region with its shadow lines cut.
    dt: Mat,
    dt_max: f64,
}

const PAD: i32 = 2;

/// The candy size of one image as the detector used it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandySize {
    /// Diameter of one candy, px: from the camera pose, or estimated from the image
    /// (`None`: the image has no candy-coloured region to measure).
    pub diameter_px: Option<f64>,
    /// The diameter came from the camera pose (`DetectorParams::candy_area_px`).
    pub from_pose: bool,
}

/// The lengths of the colour-model path for one image, px.
struct Lengths {
    window: u32,
    open: u32,
    min_area: f64,
    blur: f64,
}

/// The light window of the first classification (the one the candy size is measured
/// on), as a fraction of the image's long side: 136 px of the 1024 px of the
/// development photos. It scales with the image, so the first estimate does not depend
/// on the resolution; the lengths of the detection proper then scale with the candy.
const FIRST_WINDOW_OF_LONG_SIDE: f64 = 136.0 / 1024.0;

/// The smallest candy diameter the estimate may give, px: a choice of resolution, not
/// of photos. Below it the opening (5 px at 64 px) is under a pixel and the shadow lines
/// between touching candies vanish, and a noisy frame would make every speck a region
/// (thousands of them, each split and checked: slow for nothing).
const MIN_DIAMETER_PX: f64 = 16.0;

/// The lengths scaled to the candy size (see `DetectorParams::reference_diameter_px`),
/// the first estimate of that size, and the classified image (labels, brightness).
#[allow(clippy::type_complexity, reason = "internal")]
fn scaled(
    m: &Mat,
    rgb: bool,
    lut: &crate::colour::Lut,
    params: &DetectorParams,
) -> Result<(Lengths, CandySize, Vec<u8>, Vec<u8>)> {
    let as_given = Lengths {
        window: params.light_window_px,
        open: params.open_px,
        min_area: params.min_area_px,
        blur: params.shadow_blur_px,
    };
    let from_pose = params.candy_area_px > 0.0;
    let pose_d = from_pose.then(|| (4.0 * params.candy_area_px / std::f64::consts::PI).sqrt());
    if params.reference_diameter_px <= 0.0 {
        let (l, b) = classify(m, lut, as_given.window, params.normalise_light, rgb)?;
        let size = CandySize {
            diameter_px: pose_d,
            from_pose,
        };
        return Ok((as_given, size, l, b));
    }
    let mut first = None;
    let d = match pose_d {
        Some(d) => d,
        None => {
            let long = f64::from(m.cols().max(m.rows()));
            let w1 = window_px(long * FIRST_WINDOW_OF_LONG_SIDE);
            let (l, b) = classify(m, lut, w1, params.normalise_light, rgb)?;
            let d = diameter_from_labels(&l, m.cols(), m.rows())?;
            let Some(d) = d else {
                let size = CandySize {
                    diameter_px: None,
                    from_pose,
                };
                return Ok((as_given, size, l, b));
            };
            first = Some((w1, l, b));
            d.max(MIN_DIAMETER_PX)
        }
    };
    let f = d / params.reference_diameter_px;
    let len = Lengths {
        window: window_px(f64::from(params.light_window_px) * f),
        open: if params.open_px > 1 {
            odd_px(f64::from(params.open_px) * f)
        } else {
            params.open_px
        },
        min_area: params.min_area_px * f * f,
        blur: params.shadow_blur_px * f,
    };
    let size = CandySize {
        diameter_px: Some(d),
        from_pose,
    };
    let (l, b) = match first {
        Some((w1, l, b)) if w1 == len.window => (l, b),
        _ => classify(m, lut, len.window, params.normalise_light, rgb)?,
    };
    Ok((len, size, l, b))
}

/// A light window of `v` px within the range `DetectorParams::validate` allows.
fn window_px(v: f64) -> u32 {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "clamped"
    )]
    let w = v.round().clamp(16.0, 4096.0) as u32;
    w
}

/// The odd kernel side nearest to `v` px (a centred kernel), 1..=101.
fn odd_px(v: f64) -> u32 {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "clamped"
    )]
    let k = (2.0 * ((v - 1.0) / 2.0).round() + 1.0).clamp(1.0, 101.0) as u32;
    k
}

/// The candy diameter of a classified image, px, from the distance transform of its
/// candy-coloured regions (the pixels of any candy colour, so that a candy whose dark
/// side reads as another colour stays whole; regions filled, holes such as logos
/// included):
/// a disc of radius r has its distance-transform peak of height r at its centre, and a
/// candy in a row or a packed group still has one of about r (its nearest background is
/// to the side), so the median height of the peaks is the radius. The peaks are local
/// maxima over a window of one radius, higher than half a radius; the radius they need
/// is first guessed from the median distance of all region pixels (r (1 - 1/sqrt 2) for
/// a disc), then refined twice by the peaks themselves. Nothing in it is in px, so it
/// scales with the image; specks and fragments count little because the median is taken
/// over pixels first and then over the peaks of at least half a radius, each weighted by
/// the area of its disc. `None` without any candy-coloured pixel.
fn diameter_from_labels(labels: &[u8], w: i32, h: i32) -> Result<Option<f64>> {
    let fg: Vec<u8> = labels
        .iter()
        .map(|&l| if l == 0 { 0 } else { 255 })
        .collect();
    let mask = Mat::from_slice(&fg)?.reshape(1, h)?.try_clone()?;
    let cs = contours_of(&mask, Point::new(0, 0))?;
    let mut filled = Mat::new_rows_cols_with_default(h, w, cvcore::CV_8UC1, Scalar::all(0.0))?;
    imgproc::draw_contours(
        &mut filled,
        &cs,
        -1,
        Scalar::all(255.0),
        imgproc::FILLED,
        imgproc::LINE_8,
        &cvcore::no_array(),
        i32::MAX,
        Point::new(0, 0),
    )?;
    let mut all = Mat::default();
    imgproc::distance_transform(&filled, &mut all, imgproc::DIST_L2, 5, cvcore::CV_32F)?;
    let mut vals = Vec::new();
    for y in 0..h {
        vals.extend(
            all.at_row::<f32>(y)?
                .iter()
                .filter(|&&v| v > 0.0)
                .map(|&v| f64::from(v)),
        );
    }
    let Some(m) = median(&mut vals) else {
        return Ok(None);
    };
    let mut r = (m / (1.0 - std::f64::consts::FRAC_1_SQRT_2)).max(1.0);
    for _ in 0..3 {
        let mut peaks: Vec<f64> = local_maxima(&all, r, 0.5 * r)?
            .into_iter()
            .map(|(_, _, v)| f64::from(v))
            .collect();
        match area_median(&mut peaks) {
            Some(p) => r = p.max(1.0),
            None => break,
        }
    }
    Ok(Some(2.0 * r))
}

/// Runs the colour-model detector: candies of the wanted colours, the outlines it
/// rejected (fragments smaller than a third of a candy), and the candy size it used.
pub(crate) fn find(
    m: &Mat,
    rgb: bool,
    params: &DetectorParams,
) -> Result<(Vec<Found>, Vec<Vector<Point>>, CandySize)> {
    let model = &params.model;
    let lut = lut_for(model)?;
    let (len, mut size, labels, bright) = scaled(m, rgb, &lut, params)?;
    let (w, h) = (m.cols(), m.rows());
    let label_mat = Mat::from_slice(&labels)?.reshape(1, h)?.try_clone()?;
    let mut bright_mat = Mat::from_slice(&bright)?.reshape(1, h)?.try_clone()?;
    if len.blur > 0.0 {
        let src = std::mem::take(&mut bright_mat);
        imgproc::gaussian_blur(
            &src,
            &mut bright_mat,
            cvcore::Size::new(0, 0),
            len.blur,
            len.blur,
            cvcore::BORDER_REPLICATE,
        )?;
    }
    let mut counts = vec![0usize; model.classes.len() + 1];
    for &l in &labels {
        counts[usize::from(l)] += 1;
    }
    let wanted =
        |i: usize| params.colours.is_empty() || params.colours.contains(&model.classes[i].colour);
    let open = kernel(len.open)?;
    let mut regions = Vec::new();
    let mut rejected = Vec::new();
    #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
    for (i, class) in model.classes.iter().enumerate() {
        if (counts[i + 1] as f64) < len.min_area {
            continue;
        }
        let mut mask = label_mask(&label_mat, i + 1)?;
        if len.open > 1 {
            let src = std::mem::take(&mut mask);
            imgproc::morphology_ex(
                &src,
                &mut mask,
                imgproc::MORPH_OPEN,
                &open,
                Point::new(-1, -1),
                1,
                cvcore::BORDER_CONSTANT,
                imgproc::morphology_default_border_value()?,
            )?;
        }
        for c in contours_of(&mask, Point::new(0, 0))? {
            let s = shape(c)?;
            if s.area < len.min_area {
                continue;
            }
            regions.push(region(s, i, &bright_mat, class.shadow_cut, &open, w, h)?);
        }
    }
    let radius = if params.candy_area_px > 0.0 {
        (params.candy_area_px / std::f64::consts::PI).sqrt()
    } else {
        match radius_estimate(&regions, len.min_area)? {
            Some(r) => r,
            None => return Ok((Vec::new(), rejected, size)),
        }
    };
    if !size.from_pose {
        // The diameter the splitting uses: measured again on the regions with their
        // shadow lines cut.
        size.diameter_px = Some(2.0 * radius);
    }
    let single = std::f64::consts::PI * radius * radius;
    // Peaks of every region (also of colours not reported): the regions with one peak
    // give the typical area of one candy.
    let mut kept = Vec::with_capacity(regions.len());
    for reg in regions {
        if reg.shape.area < 0.35 * single {
            if wanted(reg.class) {
                rejected.push(reg.shape.contour);
            }
            continue;
        }
        let p = peaks(&reg.dt, radius, params.peak_separation)?;
        kept.push((reg, p));
    }
    let typical = if params.candy_area_px > 0.0 {
        params.candy_area_px
    } else {
        typical_area(&kept, single)?
    };
    let mut out = Vec::new();
    #[allow(clippy::cast_possible_truncation, reason = "a few thousand regions")]
    for (g, (reg, mut peaks)) in kept.into_iter().enumerate() {
        if !wanted(reg.class) {
            continue;
        }
        let colour = Some(model.classes[reg.class].colour);
        if params.split_area > 0.0 || params.min_part_colour > 0.0 {
            let px = pixels_of(&reg, &labels, w, h)?;
            if params.split_area > 0.0 {
                peaks = split_large_parts(&reg, &px, peaks, typical, params);
            }
            if params.min_part_colour > 0.0 {
                peaks = drop_paper_peaks(&px, peaks, params.min_part_colour);
            }
        }
        if peaks.len() < 2 {
            out.push(Found {
                shape: reg.shape,
                colour,
                group: g as u32,
                split_from: 1,
                table_bgr: None,
            });
            continue;
        }
        let parts = assign(&reg, &peaks)?;
        let n = parts.len() as u32;
        for p in parts {
            out.push(Found {
                shape: p,
                colour,
                group: g as u32,
                split_from: n,
                table_bgr: None,
            });
        }
    }
    Ok((out, rejected, size))
}

/// One pixel of a region's filled mask: ROI coordinates and whether it is of the
/// region's colour (not a logo, highlight or paper seen between candies).
#[derive(Clone, Copy)]
struct Px {
    x: f64,
    y: f64,
    own: bool,
}

/// The pixels of a region's filled mask.
fn pixels_of(reg: &Region, labels: &[u8], w: i32, h: i32) -> Result<Vec<Px>> {
    let roi = &reg.roi;
    let (ox, oy) = (reg.shape.bbox.x - PAD, reg.shape.bbox.y - PAD);
    let want = reg.class + 1;
    let mut px = Vec::new();
    for y in 0..roi.rows() {
        for (x, &v) in roi.at_row::<u8>(y)?.iter().enumerate() {
            if v == 0 {
                continue;
            }
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_possible_wrap,
                reason = "ROI px"
            )]
            let xi = x as i32;
            let (fx, fy) = (xi + ox, y + oy);
            let own = fx >= 0
                && fy >= 0
                && fx < w
                && fy < h
                && usize::try_from(fy * w + fx)
                    .ok()
                    .and_then(|i| labels.get(i))
                    .is_some_and(|&l| usize::from(l) == want);
            px.push(Px {
                x: f64::from(xi),
                y: f64::from(y),
                own,
            });
        }
    }
    Ok(px)
}

/// Each pixel's nearest peak.
fn owners(px: &[Px], peaks: &[(i32, i32)]) -> Vec<usize> {
    let centres = centres_of(peaks);
    px.iter().map(|p| nearest(&centres, p.x, p.y)).collect()
}

/// Peaks (ROI px) as centres for [`nearest`].
fn centres_of(peaks: &[(i32, i32)]) -> Vec<(f64, f64)> {
    peaks
        .iter()
        .map(|&(x, y)| (f64::from(x), f64::from(y)))
        .collect()
}

/// Drops the peaks whose part (the pixels nearest to them) is less than `min_own` of
/// the region's colour, worst first, while two or more are left: a peak in the gap
/// between four candies (paper and shadow, filled in with the region) is no candy.
#[allow(clippy::cast_precision_loss, reason = "pixel counts")]
fn drop_paper_peaks(px: &[Px], mut peaks: Vec<(i32, i32)>, min_own: f64) -> Vec<(i32, i32)> {
    while peaks.len() >= 2 {
        let owner = owners(px, &peaks);
        let mut n = vec![(0usize, 0usize); peaks.len()];
        for (p, &o) in px.iter().zip(&owner) {
            n[o].0 += 1;
            n[o].1 += usize::from(p.own);
        }
        let worst = n
            .iter()
            .enumerate()
            .map(|(k, &(all, own))| (k, own as f64 / all.max(1) as f64))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match worst {
            Some((k, f)) if f < min_own => {
                peaks.remove(k);
            }
            _ => break,
        }
    }
    peaks
}

/// The typical area of one candy in this image, px: the median pixel count of the
/// regions with one peak (of every colour); with fewer than three such regions, the
/// median area per peak; with no peak at all, `fallback`.
#[allow(clippy::cast_precision_loss, reason = "pixel counts")]
fn typical_area(regions: &[(Region, Vec<(i32, i32)>)], fallback: f64) -> Result<f64> {
    let mut one = Vec::new();
    let mut per = Vec::new();
    for (reg, p) in regions {
        if p.is_empty() {
            continue;
        }
        let n = cvcore::count_non_zero(&reg.roi)? as f64;
        if p.len() == 1 {
            one.push(n);
        }
        per.push(n / p.len() as f64);
    }
    let m = if one.len() >= 3 {
        median(&mut one)
    } else {
        median(&mut per)
    };
    Ok(m.unwrap_or(fallback))
}

/// Index of the nearest centre.
fn nearest(centres: &[(f64, f64)], x: f64, y: f64) -> usize {
    let mut best = 0;
    let mut best_d = f64::INFINITY;
    for (k, &(u, v)) in centres.iter().enumerate() {
        let d = (x - u).powi(2) + (y - v).powi(2);
        if d < best_d {
            best_d = d;
            best = k;
        }
    }
    best
}

/// Ratio of the standard deviations along the major and the minor axis of `pts` (1 for
/// a disc, about 2.2 for two touching discs).
#[allow(clippy::cast_precision_loss, reason = "pixel counts")]
fn elongation(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    if n < 3.0 {
        return 1.0;
    }
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in pts {
        sxx += (x - mx) * (x - mx) / n;
        syy += (y - my) * (y - my) / n;
        sxy += (x - mx) * (y - my) / n;
    }
    let tr = 0.5 * (sxx + syy);
    let det = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (big, small) = (tr + det, (tr - det).max(1e-9));
    (big / small).sqrt()
}

/// Two centres of `pts` by k-means (Lloyd, started at the mean and the pixel farthest
/// from it).
#[allow(clippy::cast_precision_loss, reason = "pixel counts")]
fn two_means(pts: &[(f64, f64)]) -> [(f64, f64); 2] {
    let n = pts.len().max(1) as f64;
    let m = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let far = pts
        .iter()
        .copied()
        .max_by(|a, b| {
            let da = (a.0 - m.0).powi(2) + (a.1 - m.1).powi(2);
            let db = (b.0 - m.0).powi(2) + (b.1 - m.1).powi(2);
            da.total_cmp(&db)
        })
        .unwrap_or(m);
    let mut c = [m, far];
    for _ in 0..10 {
        let mut acc = [(0.0, 0.0, 0usize); 2];
        for &(x, y) in pts {
            let k = nearest(&c, x, y);
            acc[k].0 += x;
            acc[k].1 += y;
            acc[k].2 += 1;
        }
        for (ck, a) in c.iter_mut().zip(acc) {
            if a.2 > 0 {
                *ck = (a.0 / a.2 as f64, a.1 / a.2 as f64);
            }
        }
    }
    c
}

/// Where the peaks are too few: while the largest part of the region (its pixels nearest
/// to one peak) that covers at least `split_area` typical candies is elongated (at least
/// `split_elongation`, see [`elongation`]), it is replaced by two parts (k-means of its
/// pixels). Candies touching so closely that the shadow between them is not cut leave one
/// peak for two; a single candy, alone or in a packed group, stays round and near the
/// typical area.
fn split_large_parts(
    reg: &Region,
    px: &[Px],
    mut peaks: Vec<(i32, i32)>,
    typical: f64,
    params: &DetectorParams,
) -> Vec<(i32, i32)> {
    #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
    let total = px.len() as f64;
    if total < params.split_area * typical {
        return peaks;
    }
    if peaks.is_empty() {
        // A region without a peak (e.g. a thin crescent): its centroid in ROI px.
        #[allow(clippy::cast_possible_truncation, reason = "ROI px")]
        peaks.push((
            (reg.shape.centroid.x - f64::from(reg.shape.bbox.x - PAD)).round() as i32,
            (reg.shape.centroid.y - f64::from(reg.shape.bbox.y - PAD)).round() as i32,
        ));
    }
    // At most one split per typical candy of the region.
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "bounded"
    )]
    let rounds = (total / typical.max(1.0)).ceil().min(256.0) as usize;
    for _ in 0..rounds {
        let owner = owners(px, &peaks);
        let mut count = vec![0usize; peaks.len()];
        for &o in &owner {
            count[o] += 1;
        }
        let mut order: Vec<usize> = (0..peaks.len()).collect();
        order.sort_by(|&a, &b| count[b].cmp(&count[a]));
        let mut split = None;
        for j in order {
            #[allow(clippy::cast_precision_loss, reason = "pixel counts")]
            if (count[j] as f64) < params.split_area * typical {
                break;
            }
            let part: Vec<(f64, f64)> = px
                .iter()
                .zip(&owner)
                .filter(|&(_, &o)| o == j)
                .map(|(p, _)| (p.x, p.y))
                .collect();
            if elongation(&part) >= params.split_elongation {
                split = Some((j, part));
                break;
            }
        }
        let Some((j, part)) = split else {
            break;
        };
        peaks.remove(j);
        #[allow(clippy::cast_possible_truncation, reason = "ROI px")]
        peaks.extend(
            two_means(&part)
                .iter()
                .map(|&(x, y)| (x.round() as i32, y.round() as i32)),
        );
    }
    peaks
}

/// The mask (255) of the wanted colours' pixels after the opening, as one matrix.
pub(crate) fn mask(m: &Mat, rgb: bool, params: &DetectorParams) -> Result<Mat> {
    let model = &params.model;
    let lut = lut_for(model)?;
    let (len, _, mut labels, _) = scaled(m, rgb, &lut, params)?;
    for l in &mut labels {
        let keep = *l != 0
            && (params.colours.is_empty()
                || params
                    .colours
                    .contains(&model.classes[usize::from(*l) - 1].colour));
        *l = if keep { 255 } else { 0 };
    }
    let raw = Mat::from_slice(&labels)?
        .reshape(1, m.rows())?
        .try_clone()?;
    if len.open <= 1 {
        return Ok(raw);
    }
    let mut out = Mat::default();
    imgproc::morphology_ex(
        &raw,
        &mut out,
        imgproc::MORPH_OPEN,
        &kernel(len.open)?,
        Point::new(-1, -1),
        1,
        cvcore::BORDER_CONSTANT,
        imgproc::morphology_default_border_value()?,
    )?;
    Ok(out)
}

/// The region of `s` with its distance transform after the shadow cut.
fn region(
    s: Shape,
    class: usize,
    bright: &Mat,
    cut: f64,
    open: &Mat,
    w: i32,
    h: i32,
) -> Result<Region> {
    let roi = fill_mask(&s, s.bbox, PAD)?;
    let mut core = roi.try_clone()?;
    if cut > 0.0 {
        let r = s.bbox;
        let frame = Rect::new(0, 0, w, h);
        let inner = r & frame;
        let sub = Mat::roi(bright, inner)?;
        // Median brightness of the region's pixels.
        let mut hist = [0usize; 256];
        let mut n = 0usize;
        for y in 0..inner.height {
            let brow = sub.at_row::<u8>(y)?;
            let mrow = roi.at_row::<u8>(y + inner.y - r.y + PAD)?;
            let off = usize::try_from(inner.x - r.x + PAD).unwrap_or(0);
            for (x, &b) in brow.iter().enumerate() {
                if mrow[x + off] != 0 {
                    hist[usize::from(b)] += 1;
                    n += 1;
                }
            }
        }
        let mut acc = 0;
        let mut med = 0u8;
        for (v, &c) in hist.iter().enumerate() {
            acc += c;
            if 2 * acc >= n {
                med = u8::try_from(v).unwrap_or(255);
                break;
            }
        }
        let thr = f64::from(med) * cut;
        for y in 0..inner.height {
            let brow = sub.at_row::<u8>(y)?.to_vec();
            let crow = core.at_row_mut::<u8>(y + inner.y - r.y + PAD)?;
            let off = usize::try_from(inner.x - r.x + PAD).unwrap_or(0);
            for (x, b) in brow.into_iter().enumerate() {
                if f64::from(b) < thr {
                    crow[x + off] = 0;
                }
            }
        }
        let src = std::mem::take(&mut core);
        imgproc::morphology_ex(
            &src,
            &mut core,
            imgproc::MORPH_OPEN,
            open,
            Point::new(-1, -1),
            1,
            cvcore::BORDER_CONSTANT,
            imgproc::morphology_default_border_value()?,
        )?;
    }
    let mut dt = Mat::default();
    imgproc::distance_transform(&core, &mut dt, imgproc::DIST_L2, 5, cvcore::CV_32F)?;
    let mut dt_max = 0.0;
    cvcore::min_max_loc(
        &dt,
        None,
        Some(&mut dt_max),
        None,
        None,
        &cvcore::no_array(),
    )?;
    Ok(Region {
        class,
        shape: s,
        roi,
        dt,
        dt_max,
    })
}

/// Local maxima of a distance transform higher than `floor`, `(x, y, value)` in ROI
/// pixels, within windows of side `win`.
fn local_maxima(dt: &Mat, win: f64, floor: f64) -> Result<Vec<(i32, i32, f32)>> {
    #[allow(clippy::cast_possible_truncation, reason = "a candy's size in px")]
    let k = ((win.round() as i32) | 1).max(3);
    let ker = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        cvcore::Size::new(k, k),
        Point::new(-1, -1),
    )?;
    let dil = dilate(dt, &ker, cvcore::BORDER_CONSTANT)?;
    let mut out = Vec::new();
    for y in 0..dt.rows() {
        let a = dt.at_row::<f32>(y)?;
        let b = dil.at_row::<f32>(y)?;
        for (x, (&v, &m)) in a.iter().zip(b).enumerate() {
            if f64::from(v) > floor && v >= m - 1e-3 {
                #[allow(
                    clippy::cast_possible_truncation,
                    clippy::cast_possible_wrap,
                    reason = "ROI px"
                )]
                out.push((x as i32, y, v));
            }
        }
    }
    Ok(out)
}

/// The radius of one candy: the median height of the distance-transform peaks of every
/// region (first guess: the median of the regions' largest distances).
fn radius_estimate(regions: &[Region], min_area: f64) -> Result<Option<f64>> {
    let mut maxima: Vec<f64> = regions
        .iter()
        .filter(|r| r.shape.area >= 2.0 * min_area)
        .map(|r| r.dt_max)
        .collect();
    if maxima.is_empty() {
        maxima = regions.iter().map(|r| r.dt_max).collect();
    }
    let Some(r0) = median(&mut maxima) else {
        return Ok(None);
    };
    let mut vals = Vec::new();
    for r in regions {
        vals.extend(
            local_maxima(&r.dt, r0, 0.5 * r0)?
                .into_iter()
                .map(|(_, _, v)| f64::from(v)),
        );
    }
    Ok(Some(median(&mut vals).unwrap_or(r0).max(1.0)))
}

/// The median of peak heights `v` weighted by the area of a disc of that radius: the
/// height below which half the area of the peaks' discs lies (specks weigh little).
fn area_median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let total: f64 = v.iter().map(|x| x * x).sum();
    let mut acc = 0.0;
    for &x in v.iter() {
        acc += x * x;
        if 2.0 * acc >= total {
            return Some(x);
        }
    }
    None
}

fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// Candy centres in a region: peaks higher than half a radius, at least `sep` radii
/// apart, highest first.
fn peaks(dt: &Mat, radius: f64, sep: f64) -> Result<Vec<(i32, i32)>> {
    let mut cand = local_maxima(dt, radius, 0.5 * radius)?;
    cand.sort_by(|a, b| b.2.total_cmp(&a.2).then((a.1, a.0).cmp(&(b.1, b.0))));
    let min_d2 = (sep * radius).powi(2);
    let mut acc: Vec<(i32, i32)> = Vec::new();
    for (x, y, _) in cand {
        if acc
            .iter()
            .all(|&(u, v)| f64::from((x - u).pow(2) + (y - v).pow(2)) >= min_d2)
        {
            acc.push((x, y));
        }
    }
    Ok(acc)
}

/// Splits a region among its peaks: every pixel goes to the nearest one.
fn assign(reg: &Region, peaks: &[(i32, i32)]) -> Result<Vec<Shape>> {
    let roi = &reg.roi;
    let centres = centres_of(peaks);
    let mut owner =
        Mat::new_rows_cols_with_default(roi.rows(), roi.cols(), cvcore::CV_8UC1, Scalar::all(0.0))?;
    for y in 0..roi.rows() {
        let src = roi.at_row::<u8>(y)?.to_vec();
        let dst = owner.at_row_mut::<u8>(y)?;
        for (x, v) in src.into_iter().enumerate() {
            if v == 0 {
                continue;
            }
            #[allow(clippy::cast_precision_loss, reason = "ROI px")]
            let best = nearest(&centres, x as f64, f64::from(y));
            dst[x] = u8::try_from(best + 1).unwrap_or(u8::MAX);
        }
    }
    let origin = Point::new(reg.shape.bbox.x - PAD, reg.shape.bbox.y - PAD);
    let mut out = Vec::with_capacity(peaks.len());
    for k in 0..peaks.len() {
        out.extend(largest_outline(&label_mask(&owner, k + 1)?, origin)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two discs of radius 20 px side by side split into two candies at their centres.
    #[test]
    fn two_touching_discs_give_two_peaks_at_their_centres() {
        let (_, reg) = discs(100, 60, &[(30, 30, 20), (70, 30, 20)]);
        let p = peaks(&reg.dt, 20.0, 1.5).unwrap();
        assert_eq!(p.len(), 2);
        let parts = assign(&reg, &p).unwrap();
        let mut xs: Vec<f64> = parts.iter().map(|s| s.centroid.x).collect();
        xs.sort_by(f64::total_cmp);
        assert!(
            (xs[0] - 30.0).abs() < 1.5 && (xs[1] - 70.0).abs() < 1.5,
            "{xs:?}"
        );
    }

    /// A mask of discs `(cx, cy, r)` on a `w` x `h` frame and its single region.
    fn discs(w: i32, h: i32, d: &[(i32, i32, i32)]) -> (Mat, Region) {
        let mut m =
            Mat::new_rows_cols_with_default(h, w, cvcore::CV_8UC1, Scalar::all(0.0)).unwrap();
        for &(cx, cy, r) in d {
            imgproc::circle(
                &mut m,
                Point::new(cx, cy),
                r,
                Scalar::all(255.0),
                -1,
                imgproc::LINE_8,
                0,
            )
            .unwrap();
        }
        let c = contours_of(&m, Point::new(0, 0)).unwrap();
        assert_eq!(c.len(), 1);
        let s = shape(c.get(0).unwrap()).unwrap();
        let bright =
            Mat::new_rows_cols_with_default(h, w, cvcore::CV_8UC1, Scalar::all(100.0)).unwrap();
        let reg = region(s, 0, &bright, 0.0, &kernel(3).unwrap(), w, h).unwrap();
        (m, reg)
    }

    /// Class labels (1 = the region's class) from a mask.
    fn labels_of(m: &Mat) -> Vec<u8> {
        let mut out = Vec::new();
        for y in 0..m.rows() {
            out.extend(m.at_row::<u8>(y).unwrap().iter().map(|&v| u8::from(v != 0)));
        }
        out
    }

    #[test]
    fn elongation_of_one_disc_and_of_two_touching_discs() {
        let (m, reg) = discs(200, 100, &[(100, 50, 30)]);
        let px = pixels_of(&reg, &labels_of(&m), 200, 100).unwrap();
        let pts: Vec<(f64, f64)> = px.iter().map(|p| (p.x, p.y)).collect();
        assert!((elongation(&pts) - 1.0).abs() < 0.05);
        // Two discs of radius R side by side: variance R^2/4 + R^2 along the axis, R^2/4
        // across it, so the ratio of standard deviations is sqrt(5).
        let (m, reg) = discs(200, 100, &[(70, 50, 30), (130, 50, 30)]);
        let px = pixels_of(&reg, &labels_of(&m), 200, 100).unwrap();
        let pts: Vec<(f64, f64)> = px.iter().map(|p| (p.x, p.y)).collect();
        assert!(
            (elongation(&pts) - 5f64.sqrt()).abs() < 0.1,
            "{}",
            elongation(&pts)
        );
    }

    /// Two discs pressed together so closely that the distance transform keeps one peak:
    /// the part is twice a candy and elongated, so it is split at the two centres.
    #[test]
    fn a_pair_with_one_peak_is_split_by_its_area() {
        let (m, reg) = discs(120, 60, &[(46, 30, 20), (74, 30, 20)]);
        let p = peaks(&reg.dt, 20.0, 1.5).unwrap();
        assert_eq!(p.len(), 1, "the case needs a single peak");
        let px = pixels_of(&reg, &labels_of(&m), 120, 60).unwrap();
        let single = std::f64::consts::PI * 400.0;
        let params = DetectorParams::default();
        let two = split_large_parts(&reg, &px, p.clone(), single, &params);
        assert_eq!(two.len(), 2);
        let mut xs: Vec<i32> = two
            .iter()
            .map(|&(x, _)| x + reg.shape.bbox.x - PAD)
            .collect();
        xs.sort_unstable();
        // The k-means halves of the union have their centroids within a few px of the
        // centres.
        assert!((xs[0] - 46).abs() <= 4 && (xs[1] - 74).abs() <= 4, "{xs:?}");
        // Taken as one bigger candy (typical area of the pair), it stays whole.
        let kept = split_large_parts(&reg, &px, p, 2.0 * single, &params);
        assert_eq!(kept.len(), 1);
    }

    /// Four discs in a square leave a gap of paper in the middle that the filled region
    /// covers: a peak put there is mostly not the candy's colour and goes.
    #[test]
    fn a_peak_on_the_paper_between_four_candies_is_dropped() {
        // Just touching: the gap is (4 - pi) r^2, about half of the gap peak's part.
        let d = [(40, 40, 21), (82, 40, 21), (40, 82, 21), (82, 82, 21)];
        let (m, reg) = discs(130, 130, &d);
        let px = pixels_of(&reg, &labels_of(&m), 130, 130).unwrap();
        let (ox, oy) = (reg.shape.bbox.x - PAD, reg.shape.bbox.y - PAD);
        let mut p: Vec<(i32, i32)> = d.iter().map(|&(x, y, _)| (x - ox, y - oy)).collect();
        p.push((61 - ox, 61 - oy));
        let kept = drop_paper_peaks(&px, p.clone(), 0.65);
        assert_eq!(kept, p[..4].to_vec());
        // Without it the four candies keep their peaks (each takes a quarter of the gap).
        assert_eq!(drop_paper_peaks(&px, p[..4].to_vec(), 0.65).len(), 4);
    }
}
