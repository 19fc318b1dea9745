//! Real photos: Skittles on paper, uneven light, touching pairs (shared/photos/skittles).

use arm_vision::detect::{DetectorParams, detect};
use arm_vision::image::load_image;

use crate::common::shared_dir;

#[test]
fn labelled_photos_have_the_right_red_count() {
    let dir = shared_dir().join("photos/skittles");
    let text = std::fs::read_to_string(dir.join("labels-examples.json"))
        .expect("shared/photos/skittles/labels-examples.json (set ARM_SHARED_DIR)");
    let labels: serde_json::Value = serde_json::from_str(&text).unwrap();
    let labels = labels.as_object().unwrap();
    assert!(labels.len() >= 4);
    let mut touching_seen = 0;
    for (name, counts) in labels {
        let want = counts["red"].as_u64().unwrap() as usize;
        let img = load_image(dir.join(name)).unwrap();
        let blobs = detect(&img.view().unwrap(), &DetectorParams::default()).unwrap();
        assert_eq!(
            blobs.len(),
            want,
            "{name}: found {} red, labelled {want}",
            blobs.len()
        );
        touching_seen += blobs.iter().filter(|b| b.split_from >= 2).count();
        for b in &blobs {
            let [bl, g, r] = b.mean_bgr;
            assert!(r > g && r > bl, "{name}: a non-red blob {b:?}");
        }
    }
    // Touching red pairs are in these photos and each counts two.
    assert!(
        touching_seen >= 4,
        "only {touching_seen} blobs came from split regions"
    );
}

#[test]
fn every_photo_gives_plausible_reds() {
    let dir = shared_dir().join("photos/skittles");
    let mut n = 0;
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
        n += 1;
    }
    assert_eq!(n, 24);
}
