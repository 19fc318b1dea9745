//! Fitting a colour model to a set-up from labelled photos of it (`arm-cli detect --learn`,
//! issue 21): the labels give only counts per colour, not which candy is which.
//!
//! **Method.** The any-surface detector finds every candy of each photo and its colour
//! normalised against the table ([`crate::surface::candy_colours`]). Then, four rounds:
//! in each photo the candies are given the labelled colours by counts, nearest pair
//! first (the distance is the detector's own: chromaticity plus a little log brightness,
//! to the class's nearest prototype), so each colour gets at most its count and candies
//! beyond the counts (fragments, shadows) get none; each labelled colour's prototypes
//! become the median colour of its candies and, with at least [`SPLIT_AT`] of them, the
//! medians of its darker and brighter halves (light varies over a table). Colours the
//! labels never count keep the model's prototypes.

use crate::colour::{CandyColour, ColourModel};
use crate::error::{Error, Result};
use crate::surface::chroma_feature;

/// Candies of one colour from which its darker and brighter halves get prototypes of
/// their own: a choice (fewer give medians of a handful).
pub const SPLIT_AT: usize = 16;

/// Rounds of assignment and refit: a choice (the assignment stops changing after two or
/// three on the shared sets).
const ROUNDS: usize = 4;

/// One labelled photo: the normalised colours of its candies and the counts per colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// Normalised (B, G, R) of every candy found.
    pub candies: Vec<[f64; 3]>,
    /// The labelled count of each colour.
    pub counts: Vec<(CandyColour, usize)>,
}

fn dist(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    (0..4).map(|k| (a[k] - b[k]).powi(2)).sum()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn median_colour(c: &[[f64; 3]]) -> [u8; 3] {
    let mut out = [0u8; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f64> = c.iter().map(|x| x[k]).collect();
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "clamped"
        )]
        let m = median(&mut v).round().clamp(0.0, 255.0) as u8;
        *o = m;
    }
    out
}

/// The prototypes of one colour's candies.
fn prototypes(c: &mut [[f64; 3]]) -> Vec<[u8; 3]> {
    let mut out = vec![median_colour(c)];
    if c.len() >= SPLIT_AT {
        c.sort_by(|a, b| (a[0] + a[1] + a[2]).total_cmp(&(b[0] + b[1] + b[2])));
        let (dark, light) = c.split_at(c.len() / 2);
        out.push(median_colour(dark));
        out.push(median_colour(light));
    }
    out
}

/// `model` with the prototypes of every labelled colour fitted to `photos`.
///
/// # Errors
/// [`Error::InvalidParameter`] when no photo has both candies and counts, or a labelled
/// colour is not a class of the model.
pub fn learn(model: &ColourModel, photos: &[Labelled]) -> Result<ColourModel> {
    for p in photos {
        for (c, _) in &p.counts {
            if model.index_of(*c).is_none() {
                return Err(Error::InvalidParameter {
                    what: "labels",
                    value: c.name().to_string(),
                    hint: "a labelled colour the colour model has no class for",
                });
            }
        }
    }
    if !photos
        .iter()
        .any(|p| !p.candies.is_empty() && p.counts.iter().any(|(_, n)| *n > 0))
    {
        return Err(Error::InvalidParameter {
            what: "labels",
            value: format!("{} photos", photos.len()),
            hint: "no photo has both candies found and a count above 0",
        });
    }
    let mut out = model.clone();
    for _ in 0..ROUNDS {
        let feats: Vec<Vec<[f64; 4]>> = out
            .classes
            .iter()
            .map(|c| {
                c.prototypes_bgr
                    .iter()
                    .map(|p| chroma_feature([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]))
                    .collect()
            })
            .collect();
        let mut members: Vec<Vec<[f64; 3]>> = vec![Vec::new(); out.classes.len()];
        for p in photos {
            let mut quota: Vec<(usize, usize)> = p
                .counts
                .iter()
                .filter_map(|(c, n)| out.index_of(*c).map(|i| (i, *n)))
                .collect();
            let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
            for (ci, cand) in p.candies.iter().enumerate() {
                let f = chroma_feature(*cand);
                for (q, (class, _)) in quota.iter().enumerate() {
                    let d = feats[*class]
                        .iter()
                        .map(|pf| dist(&f, pf))
                        .fold(f64::MAX, f64::min);
                    pairs.push((d, ci, q));
                }
            }
            pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut taken = vec![false; p.candies.len()];
            for (_, ci, q) in pairs {
                if taken[ci] || quota[q].1 == 0 {
                    continue;
                }
                taken[ci] = true;
                quota[q].1 -= 1;
                members[quota[q].0].push(p.candies[ci]);
            }
        }
        for (class, m) in out.classes.iter_mut().zip(members.iter_mut()) {
            if !m.is_empty() {
                class.prototypes_bgr = prototypes(m);
            }
        }
    }
    out.validate()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_alone_teach_a_colour_the_model_has_wrong() {
        // Lime candies (G high, R half) that the built-in green (R low) and yellow (R > G)
        // both miss: taught by counts, the green class learns them.
        let lime = [20.0, 160.0, 80.0];
        let yellow = [15.0, 160.0, 200.0];
        let photos: Vec<Labelled> = (0..6)
            .map(|i| {
                let k = f64::from(i) * 3.0;
                Labelled {
                    candies: vec![
                        [lime[0] + k, lime[1] - k, lime[2] + k],
                        [yellow[0], yellow[1] + k, yellow[2] - k],
                    ],
                    counts: vec![(CandyColour::Green, 1), (CandyColour::Yellow, 1)],
                }
            })
            .collect();
        let model = ColourModel::lab();
        let learned = learn(&model, &photos).unwrap();
        let g = &learned.classes[learned.index_of(CandyColour::Green).unwrap()];
        let p = g.prototypes_bgr[0];
        assert!(
            (f64::from(p[2]) - 87.0).abs() < 10.0 && p[1] > 140,
            "green learned {p:?}"
        );
        // A colour the labels never count keeps its prototypes.
        let o = learned.index_of(CandyColour::Orange).unwrap();
        assert_eq!(learned.classes[o], model.classes[o]);
        // Errors name what is wrong.
        let e = learn(&model, &[]).unwrap_err().to_string();
        assert!(e.contains("labels"), "{e}");
    }
}
