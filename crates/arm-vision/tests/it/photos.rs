//! Real photos: Skittles on paper, uneven light, columns of touching candies
//! (shared/photos/skittles, 100 photos with hand counts per colour).

use std::collections::BTreeMap;

use arm_vision::detect::{DetectorParams, detect};
use arm_vision::image::load_image;
use arm_vision::scene::CandyColour;

use crate::common::shared_dir;

type Labels = BTreeMap<String, BTreeMap<String, u64>>;

fn labels() -> Labels {
    let dir = shared_dir().join("photos/skittles");
    let text = std::fs::read_to_string(dir.join("labels.json"))
        .expect("shared/photos/skittles/labels.json (set ARM_SHARED_DIR)");
    serde_json::from_str(&text).unwrap()
}

/// `(red exact, every colour within one, photos)` over `names`.
fn figures(labels: &Labels, names: &[&String]) -> (usize, usize, usize) {
    let dir = shared_dir().join("photos/skittles");
    let params = DetectorParams::all_colours();
    let (mut exact, mut within) = (0, 0);
    for name in names {
        let img = load_image(dir.join(name)).unwrap();
        let blobs = detect(&img.view().unwrap(), &params).unwrap();
        let mut all = true;
        for (key, &want) in &labels[*name] {
            let Some(c) = CandyColour::from_name(key) else {
                continue;
            };
            let got = blobs.iter().filter(|b| b.colour == Some(c)).count() as u64;
            all &= got.abs_diff(want) <= 1;
            if c == CandyColour::Red {
                exact += usize::from(got == want);
                if got != want {
                    eprintln!("{name}: {got} red, labelled {want}");
                }
            }
        }
        within += usize::from(all);
    }
    (exact, within, names.len())
}

#[test]
fn labelled_photos_are_counted_per_colour() {
    let labels = labels();
    assert_eq!(labels.len(), 100);
    let names: Vec<&String> = labels.keys().collect();
    // The colour model was fitted on every second photo (sorted by name): the others are
    // held out.
    let fit: Vec<&String> = names.iter().step_by(2).copied().collect();
    let held: Vec<&String> = names.iter().skip(1).step_by(2).copied().collect();
    let (a, b) = std::thread::scope(|s| {
        let h = s.spawn(|| figures(&labels, &fit));
        let b = figures(&labels, &held);
        (h.join().unwrap(), b)
    });
    eprintln!(
        "fitting half: red exact {}/{}, every colour within one {}/{}; held out: red exact {}/{}, within one {}/{}",
        a.0, a.2, a.1, a.2, b.0, b.2, b.1, b.2
    );
    let (exact, within) = (a.0 + b.0, a.1 + b.1);
    // The goal of issue 13: red exact on 97 of 100, every colour within one on 90.
    assert!(exact >= 97, "red count exact on {exact} of 100");
    assert!(within >= 90, "every colour within one on {within} of 100");
    // Not fitted to one half only.
    assert!(
        b.0 + 3 >= a.0,
        "held-out red {} vs fitting half {}",
        b.0,
        a.0
    );
}

#[test]
fn red_candies_of_the_photos_are_red_and_split() {
    let dir = shared_dir().join("photos/skittles");
    let mut n = 0;
    let mut split = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "jpg") {
            continue;
        }
        let img = load_image(&p).unwrap();
        let blobs = detect(&img.view().unwrap(), &DetectorParams::default()).unwrap();
        // A pack holds a handful to about twenty reds.
        assert!(
            (1..=25).contains(&blobs.len()),
            "{}: {} reds",
            p.display(),
            blobs.len()
        );
        for b in &blobs {
            let [bl, g, r] = b.mean_bgr;
            assert!(r > g && r > bl, "{}: a non-red blob {b:?}", p.display());
            assert_eq!(b.colour, Some(CandyColour::Red));
        }
        split += blobs.iter().filter(|b| b.split_from >= 2).count();
        n += 1;
    }
    assert_eq!(n, 24);
    // The reds lie in columns of touching candies: most come from split groups.
    assert!(split >= 100, "only {split} reds came from split groups");
}

/// Per-colour counts of `img` with every colour of the lab model.
fn counts(img: &arm_vision::Image) -> (Vec<usize>, f64) {
    let (blobs, size, _) = arm_vision::detect::detect_sized(
        &img.view().unwrap(),
        &DetectorParams::all_colours(),
        false,
    )
    .unwrap();
    let n = CandyColour::ALL
        .iter()
        .map(|c| blobs.iter().filter(|b| b.colour == Some(*c)).count())
        .collect();
    (n, size.diameter_px.unwrap_or(0.0))
}

/// The 24 photos of the top folder of `shared/photos/skittles`, sorted.
pub(crate) fn top_photos() -> Vec<std::path::PathBuf> {
    let dir = shared_dir().join("photos/skittles");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .collect();
    names.sort();
    assert_eq!(names.len(), 24);
    names
}

/// Issue 21: without a pose the candy diameter is estimated from the image, so it scales
/// with the image: the same photo at half and at twice the resolution gives half and
/// twice the diameter.
#[test]
#[ignore = "scaling is opt-in (reference_diameter_px) until the SIGSEGV on random frames is fixed"]
fn the_estimated_candy_diameter_scales_with_the_photo() {
    for p in top_photos().iter().step_by(4) {
        let img = load_image(p).unwrap();
        let (want, d) = counts(&img);
        assert!(want.iter().sum::<usize>() > 20, "{}: {want:?}", p.display());
        for f in [0.5, 2.0] {
            let s = arm_vision::image::resized(&img.view().unwrap(), f).unwrap();
            let (got, ds) = counts(&s);
            assert!(
                (ds / (f * d) - 1.0).abs() < 0.15,
                "{} at {f}x: diameter {ds} px, {d} px at 1x",
                p.display()
            );
            // The counts of each colour stay within one of the 1x counts.
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    g.abs_diff(*w) <= 1,
                    "{} at {f}x: {got:?}, at 1x {want:?}",
                    p.display()
                );
            }
        }
    }
}

/// Issue 21's goal, not met yet (see BENCHMARKS.md): the same photo at half and at twice
/// the resolution gives the same counts on at least 95 % of the photos.
#[test]
#[ignore = "issue 21 goal not met yet: 19 of 24 at 0.5x, 15 of 24 at 2x"]
fn the_same_photo_at_half_and_twice_the_size_gives_the_same_counts() {
    let names = top_photos();
    let same = |f: f64| {
        let mut same = 0;
        for p in &names {
            let img = load_image(p).unwrap();
            let (want, _) = counts(&img);
            let s = arm_vision::image::resized(&img.view().unwrap(), f).unwrap();
            let (got, _) = counts(&s);
            if got == want {
                same += 1;
            } else {
                eprintln!("{} at {f}x: {got:?}, at 1x {want:?}", p.display());
            }
        }
        same
    };
    let (half, twice) = std::thread::scope(|s| {
        let h = s.spawn(|| same(0.5));
        (h.join().unwrap(), same(2.0))
    });
    assert!(half >= 23, "same counts at 0.5x on {half} of 24");
    assert!(twice >= 23, "same counts at 2x on {twice} of 24");
}
