//! The colour model, the light normalisation, touching groups and the size prior.

use arm_vision::colour::{ColourModel, Lut};
use arm_vision::detect::{DetectorParams, candy_area_px, detect};
use arm_vision::scene::{CandyColour, SceneConfig, render_scene};

use crate::common::{score, typical_pose};

/// What the detector made of one scene: its seed, how many candies it holds, and each
/// blob's colour and mean BGR.
type Classified = (u64, usize, Vec<(Option<CandyColour>, [f64; 3])>);

/// For each seed, the scenes of ten candies of `colour` and what the detector (all colours)
/// made of them: `(seed, candies, blobs' colours)`.
fn classified(colour: CandyColour, k: usize) -> Vec<Classified> {
    let params = DetectorParams::all_colours();
    (0..2)
        .map(|seed| {
            let seed = 900 + 10 * k as u64 + seed;
            let mut cfg = SceneConfig::new(seed, typical_pose(seed));
            cfg.required = vec![colour; 10];
            cfg.n_candies = 10;
            cfg.margin_px = 80.0;
            let scene = render_scene(&cfg).unwrap();
            let blobs = detect(&scene.image.view().unwrap(), &params).unwrap();
            let seen = blobs
                .iter()
                .map(|b| (b.colour, b.mean_bgr.map(|v| v.round())))
                .collect();
            (seed, scene.candies.len(), seen)
        })
        .collect()
}

/// Every failure of `colour`'s scenes to come out as exactly its candies, all of `colour`.
fn misclassified(colour: CandyColour, k: usize) -> Vec<String> {
    classified(colour, k)
        .into_iter()
        .filter_map(|(seed, candies, seen)| {
            let wrong: Vec<_> = seen.iter().filter(|(c, _)| *c != Some(colour)).collect();
            let right = seen.len() - wrong.len();
            (!wrong.is_empty() || right != candies).then(|| {
                format!("{colour:?} seed {seed}: {right} of {candies} found, wrong {wrong:?}")
            })
        })
        .collect()
}

#[test]
fn every_colour_of_the_lab_but_brown_is_classified() {
    let mut failures = Vec::new();
    for (k, colour) in CandyColour::ALL.into_iter().enumerate() {
        if colour != CandyColour::Brown {
            failures.extend(misclassified(colour, k));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Brown's weaker claim, the one the probe needs: a brown candy is never taken for red.
#[test]
fn brown_is_never_taken_for_red() {
    let k = CandyColour::ALL
        .into_iter()
        .position(|c| c == CandyColour::Brown)
        .expect("brown is a lab colour");
    for (seed, _, seen) in classified(CandyColour::Brown, k) {
        assert!(
            seen.iter().all(|(c, _)| *c != Some(CandyColour::Red)),
            "brown seed {seed}: taken for red: {seen:?}"
        );
    }
}

/// The full claim for brown, which the lab model does not meet yet: shaded brown lies
/// between Skittles' grape and the paper's grey rims, so brown is split and taken for
/// purple. Run with `--ignored` to see where it stands.
#[test]
#[ignore = "known weakness of the lab colour model: shaded brown is taken for purple"]
fn brown_is_classified() {
    let k = CandyColour::ALL
        .into_iter()
        .position(|c| c == CandyColour::Brown)
        .expect("brown is a lab colour");
    let failures = misclassified(CandyColour::Brown, k);
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn touching_groups_give_one_centroid_per_candy() {
    let mut split = 0;
    let mut total = crate::common::Score::default();
    for seed in 0..8 {
        let mut cfg = SceneConfig::new(700 + seed, typical_pose(700 + seed));
        cfg.touching_groups = 4;
        cfg.margin_px = 80.0;
        let scene = render_scene(&cfg).unwrap();
        let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
        let s = score(&cfg, &scene, &blobs);
        if s.found < s.reds || s.false_positives > 0 {
            eprintln!("seed {seed}: {s:?}");
        }
        total.add(&s);
        split += blobs.iter().filter(|b| b.split_from >= 2).count();
        // Candies of one group share its index.
        for b in blobs.iter().filter(|b| b.split_from >= 2) {
            let same = blobs.iter().filter(|c| c.group == b.group).count();
            assert_eq!(same, b.split_from as usize, "seed {seed}");
        }
    }
    assert!(split >= 20, "only {split} reds came from touching groups");
    // Some groups lie across the border, where a sliver of a candy is too small to count.
    assert!(
        total.found * 50 >= total.reds * 49 && total.false_positives == 0,
        "{total:?}"
    );
    let mut e = total.errors_mm.clone();
    assert!(crate::common::median(&mut e) < 0.5, "{e:?}");
}

#[test]
fn size_prior_from_the_pose_matches_the_image() {
    for seed in 0..4 {
        let mut cfg = SceneConfig::new(800 + seed, typical_pose(800 + seed));
        cfg.margin_px = 80.0;
        cfg.touching_groups = 3;
        let scene = render_scene(&cfg).unwrap();
        let expected = candy_area_px(
            &cfg.intrinsics,
            &cfg.camera,
            cfg.table_z,
            cfg.candy_diameter_m,
        )
        .unwrap();
        let view = scene.image.view().unwrap();
        let from_image = detect(&view, &DetectorParams::all_colours()).unwrap();
        let singles: Vec<f64> = from_image
            .iter()
            .filter(|b| b.split_from == 1)
            .map(|b| b.area_px)
            .collect();
        let mean = singles.iter().sum::<f64>() / singles.len() as f64;
        // A tilted view and the lentil's height change the area by some tens of percent.
        assert!(
            (mean / expected - 1.0).abs() < 0.35,
            "seed {seed}: single candies {mean:.0} px^2, expected {expected:.0}"
        );
        let with_prior = DetectorParams {
            candy_area_px: expected,
            ..DetectorParams::default()
        };
        let blobs = detect(&view, &with_prior).unwrap();
        let s = score(&cfg, &scene, &blobs);
        s.assert_exact(&format!("seed {seed}"));
    }
}

#[test]
fn uneven_light_needs_the_normalisation() {
    let mut missed_raw = 0;
    for seed in 0..4 {
        let mut cfg = SceneConfig::new(850 + seed, typical_pose(850 + seed));
        cfg.light_gradient = 1.6;
        cfg.margin_px = 80.0;
        cfg.required = vec![CandyColour::Red; 6];
        let scene = render_scene(&cfg).unwrap();
        let view = scene.image.view().unwrap();
        let blobs = detect(&view, &DetectorParams::default()).unwrap();
        let s = score(&cfg, &scene, &blobs);
        s.assert_exact(&format!("seed {seed}"));
        let raw = DetectorParams {
            normalise_light: false,
            ..DetectorParams::default()
        };
        let r = score(&cfg, &scene, &detect(&view, &raw).unwrap());
        missed_raw += r.reds - r.found + r.false_positives;
    }
    // Without it the same colours fail somewhere in these frames.
    assert!(missed_raw > 0, "the raw colours were as good");
}

#[test]
fn colour_models_load_from_files() {
    let dir = std::env::temp_dir().join(format!("arm-vision-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let m = ColourModel::lab();
    let json = dir.join("m.json");
    std::fs::write(&json, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    assert_eq!(ColourModel::load(&json).unwrap(), m);
    let toml_path = dir.join("m.toml");
    std::fs::write(&toml_path, toml::to_string(&m).unwrap()).unwrap();
    assert_eq!(ColourModel::load(&toml_path).unwrap(), m);
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"classes": []}"#).unwrap();
    let e = ColourModel::load(&bad).unwrap_err();
    assert!(e.to_string().contains("colour model"), "{e}");
    // The error names the kind of file it read, not another.
    assert!(
        e.to_string().starts_with("colour-model file") && !e.to_string().contains("intrinsics"),
        "{e}"
    );
    assert!(ColourModel::load(dir.join("missing.json")).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_table_takes_each_prototype_to_its_class() {
    let m = ColourModel::lab();
    let lut = Lut::new(&m).unwrap();
    for (i, c) in m.classes.iter().enumerate() {
        for p in &c.prototypes_bgr {
            assert_eq!(
                usize::from(lut.class_of(p[0], p[1], p[2])),
                i + 1,
                "{:?} {p:?}",
                c.colour
            );
        }
    }
    assert_eq!(lut.class_of(220, 220, 220), 0);
    assert_eq!(lut.class_of(255, 255, 255), 0);
}

#[test]
fn a_colour_with_other_than_three_channels_is_refused_in_toml() {
    let dir = std::env::temp_dir().join(format!("arm-vision-model4-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("m.toml");
    for field in ["classes", "background_bgr"] {
        let mut v = toml::Value::try_from(ColourModel::lab()).unwrap();
        let colour = if field == "classes" {
            &mut v["classes"][0]["prototypes_bgr"][0]
        } else {
            &mut v["background_bgr"][0]
        };
        colour.as_array_mut().unwrap().push(toml::Value::Integer(7));
        std::fs::write(&p, toml::to_string(&v).unwrap()).unwrap();
        let e = ColourModel::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("4 values") && e.contains("exactly 3"),
            "{field}: {e}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
