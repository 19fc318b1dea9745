//! The any-surface detector (`method = "any-surface"`, issue 21): another set-up than the
//! one the paper detector was developed on (shared/photos/put-candies: other surfaces,
//! heights and light, jelly beans), the same photo at other sizes, rendered scenes, and
//! hostile frames.

use std::collections::BTreeMap;

use arm_vision::detect::{DetectorParams, Method, detect, detect_sized};
use arm_vision::image::{ImageView, PixelFormat, load_image, resized};
use arm_vision::scene::{CandyColour, SceneConfig, render_scene};

use crate::common::{score, shared_dir, typical_pose};

type Labels = BTreeMap<String, BTreeMap<String, serde_json::Value>>;

fn surface_params(palette: Option<&[CandyColour]>) -> DetectorParams {
    let mut p = DetectorParams::all_colours();
    p.method = Method::AnySurface;
    if let Some(pal) = palette {
        p.palette = pal.to_vec();
    }
    p
}

/// `(red exact, MARPE %)` of `params` over a labelled folder.
fn figures(set: &str, params: &DetectorParams) -> (usize, f64, usize) {
    let dir = shared_dir().join("photos").join(set);
    let text = std::fs::read_to_string(dir.join("labels.json")).expect("labels.json");
    let labels: Labels = serde_json::from_str(&text).unwrap();
    let (mut exact, mut marpe) = (0, 0.0);
    for (name, want) in &labels {
        let img = load_image(dir.join(name)).unwrap();
        let blobs = detect(&img.view().unwrap(), params).unwrap();
        let (mut err, mut total) = (0u64, 0u64);
        for (key, v) in want {
            let (Some(c), Some(w)) = (CandyColour::from_name(key), v.as_u64()) else {
                continue;
            };
            let got = blobs.iter().filter(|b| b.colour == Some(c)).count() as u64;
            err += got.abs_diff(w);
            total += w;
            if c == CandyColour::Red {
                exact += usize::from(got == w);
            }
        }
        marpe += err as f64 / total.max(1) as f64;
    }
    (exact, 100.0 * marpe / labels.len() as f64, labels.len())
}

/// On the second set-up the any-surface detector counts what the paper detector cannot
/// (issue 21 measured red exact on 4 of 19 and MARPE 258 % for the paper detector).
#[test]
fn another_set_up_is_counted_on_any_surface() {
    use CandyColour as C;
    let pal = [C::Red, C::Yellow, C::Green, C::Purple];
    let (exact, marpe, n) = figures("put-candies", &surface_params(Some(&pal)));
    eprintln!("put-candies with the palette: red exact {exact} of {n}, MARPE {marpe:.1} %");
    assert_eq!(n, 19);
    assert!(exact >= 14, "red exact on {exact} of 19");
    assert!(marpe <= 20.0, "MARPE {marpe:.1} %");
    let mut paper = DetectorParams::all_colours();
    paper.palette = pal.to_vec();
    let (p_exact, p_marpe, _) = figures("put-candies", &paper);
    eprintln!("the paper detector: red exact {p_exact}, MARPE {p_marpe:.1} %");
    assert!(
        marpe * 4.0 < p_marpe,
        "any-surface {marpe:.1} % vs paper {p_marpe:.1} %"
    );
}

/// Every length is a multiple of the candy diameter: the diameter follows the photo's
/// size and the red count stays.
#[test]
fn the_same_photo_at_other_sizes_gives_the_same_red_count() {
    let names = crate::photos::top_photos();
    let params = surface_params(None);
    let red = |img: &arm_vision::Image| {
        let (blobs, size, _) = detect_sized(&img.view().unwrap(), &params, false).unwrap();
        let n = blobs
            .iter()
            .filter(|b| b.colour == Some(CandyColour::Red))
            .count();
        (n, size.diameter_px.unwrap_or(0.0))
    };
    let (mut same, mut tried) = (0, 0);
    for p in names.iter().step_by(3) {
        let img = load_image(p).unwrap();
        let (want, d) = red(&img);
        for f in [0.5, 2.0] {
            let (got, ds) = red(&resized(&img.view().unwrap(), f).unwrap());
            assert!(
                (ds / (f * d) - 1.0).abs() < 0.15,
                "{} at {f}x: diameter {ds:.1} px, {d:.1} px at 1x",
                p.display()
            );
            tried += 1;
            if got == want {
                same += 1;
            } else {
                eprintln!("{} at {f}x: {got} red, {want} at 1x", p.display());
            }
        }
    }
    assert!(same + 1 >= tried, "the same red count on {same} of {tried}");
}

/// Rendered scenes (white table, uneven light, two exposures): every red found, none
/// wrong, with the size from the image and from the pose.
#[test]
fn rendered_scenes_are_counted_exactly() {
    for seed in 0..6u64 {
        for exposure in [0.6, 1.0] {
            let mut cfg = SceneConfig::new(seed, typical_pose(seed));
            cfg.exposure = exposure;
            cfg.margin_px = 80.0;
            let scene = render_scene(&cfg).unwrap();
            let mut params = surface_params(None);
            params.colours = vec![CandyColour::Red];
            let blobs = detect(&scene.image.view().unwrap(), &params).unwrap();
            score(&cfg, &scene, &blobs).assert_exact(&format!("seed {seed} exposure {exposure}"));
        }
    }
}

#[test]
fn random_frames_never_panic() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(78);
    let params = surface_params(None);
    for (w, h) in [(1, 1), (2, 2), (3, 200), (640, 480), (97, 61), (5000, 3)] {
        for kind in 0..3 {
            let data: Vec<u8> = (0..w * h * 3)
                .map(|i| match kind {
                    0 => rng.random(),
                    1 => 0,
                    _ => u8::try_from(i % 251).unwrap(),
                })
                .collect();
            let v = ImageView::new(&data, w, h, w * 3, PixelFormat::Bgr).unwrap();
            let blobs = detect(&v, &params).unwrap();
            for b in blobs {
                assert!(b.centroid_px.x.is_finite() && b.centroid_px.y.is_finite());
                assert!(b.area_px.is_finite() && b.area_px > 0.0);
            }
        }
    }
}
