//! The detector on hard cases, one at a time, and on bad input.

use arm_vision::Error;
use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, look_at};
use arm_vision::detect::{DetectorParams, HsvRange, colour_mask, detect, detect_debug, detect_mat};
use arm_vision::image::{ImageView, PixelFormat};
use arm_vision::scene::{Candy, CandyColour, SceneConfig, render_scene};
use nalgebra::{Point3, Vector3};

use crate::common::{score, typical_pose};

fn straight_down() -> arm_core::Pose {
    look_at(
        Point3::new(0.15, 0.0, 0.22),
        Point3::new(0.15, 0.0, 0.0),
        Vector3::x(),
    )
    .unwrap()
}

/// A scene made only of `colour` candies (no red at all).
fn only(colour: CandyColour, seed: u64) -> SceneConfig {
    let mut cfg = SceneConfig::new(seed, typical_pose(seed));
    cfg.required = vec![colour; 14];
    cfg.n_candies = 14;
    cfg
}

#[test]
fn pink_orange_brown_are_not_red() {
    for colour in [CandyColour::Pink, CandyColour::Orange, CandyColour::Brown] {
        for seed in 0..4 {
            let cfg = only(colour, 100 + seed);
            let scene = render_scene(&cfg).unwrap();
            assert!(
                scene.candies.len() >= 10,
                "{colour:?}: only {} placed",
                scene.candies.len()
            );
            let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
            assert!(
                blobs.is_empty(),
                "{colour:?} seed {seed}: {} false red blobs",
                blobs.len()
            );
        }
    }
}

#[test]
fn report_thresholds_miss_the_wrap_band_without_it() {
    // Red pixels straddle H = 0/180: a mask of H 0..10 alone loses part of each candy.
    let cfg = SceneConfig::new(7, straight_down());
    let scene = render_scene(&cfg).unwrap();
    let view = scene.image.view().unwrap();
    let full = colour_mask(&view, &DetectorParams::hsv_red()).unwrap();
    let mut low_only = DetectorParams::hsv_red();
    low_only.bands.truncate(1);
    let low = colour_mask(&view, &low_only).unwrap();
    let count = |m: &arm_vision::Image| m.data.iter().filter(|&&v| v > 0).count();
    assert!(
        count(&full) > count(&low) + 500,
        "wrap band adds {} px",
        count(&full) - count(&low)
    );
}

#[test]
fn specular_highlights_and_shadows_keep_red_whole() {
    for seed in 0..6 {
        let mut cfg = SceneConfig::new(200 + seed, typical_pose(200 + seed));
        cfg.specular = 1.5;
        cfg.shadows = true;
        cfg.light_gradient = 0.8;
        cfg.required = vec![CandyColour::Red; 6];
        let scene = render_scene(&cfg).unwrap();
        let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
        let s = score(&cfg, &scene, &blobs);
        assert_eq!(s.found, s.reds, "seed {seed}: {s:?}");
        assert_eq!(s.false_positives, 0, "seed {seed}: {s:?}");
        for e in &s.errors_mm {
            assert!(*e < 1.5, "seed {seed}: error {e} mm");
        }
    }
}

#[test]
fn touching_red_pairs_count_two() {
    let mut total_naive = 0;
    let mut total_reds = 0;
    for seed in 0..6 {
        let mut cfg = SceneConfig::new(300 + seed, typical_pose(300 + seed));
        cfg.touching_red_pairs = 3;
        cfg.required = vec![CandyColour::Pink, CandyColour::Orange];
        let scene = render_scene(&cfg).unwrap();
        let reds = scene
            .candies
            .iter()
            .filter(|c| c.colour == CandyColour::Red)
            .count();
        assert!(reds >= 4, "seed {seed}: {reds} reds placed");
        let view = scene.image.view().unwrap();
        let blobs = detect(&view, &DetectorParams::default()).unwrap();
        let s = score(&cfg, &scene, &blobs);
        assert_eq!(
            (s.found, s.false_positives),
            (reds, 0),
            "seed {seed}: {s:?}"
        );
        assert!(blobs.iter().filter(|b| b.split_from == 2).count() >= 4);
        for e in &s.errors_mm {
            assert!(*e < 1.5, "seed {seed}: error {e} mm");
        }
        // One candy per region.
        let naive = DetectorParams {
            peak_separation: 1000.0,
            split_area: 0.0,
            ..DetectorParams::default()
        };
        total_naive += detect(&view, &naive).unwrap().len();
        total_reds += reds;
    }
    // Without splitting every pair is one blob: the case is really exercised.
    assert!(
        total_naive + 12 <= total_reds,
        "naive {total_naive} of {total_reds}"
    );
}

#[test]
fn blur_and_noise_are_tolerated() {
    let mut cfg = SceneConfig::new(400, typical_pose(400));
    cfg.blur_sigma_px = 2.0;
    cfg.noise_sigma = 6.0;
    let scene = render_scene(&cfg).unwrap();
    let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
    let s = score(&cfg, &scene, &blobs);
    assert_eq!((s.found, s.false_positives), (s.reds, 0), "{s:?}");
}

#[test]
fn blob_fields_describe_a_red_disc() {
    let mut cfg = SceneConfig::new(9, straight_down());
    cfg.candies = Some(vec![Candy {
        colour: CandyColour::Red,
        centre: Point3::new(0.15, 0.01, CANDY_CENTRE_HEIGHT_M),
    }]);
    let scene = render_scene(&cfg).unwrap();
    let (blobs, dbg) =
        detect_debug(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
    assert_eq!(blobs.len(), 1);
    let b = blobs[0];
    // 11 mm at 218 mm depth: ~71 px across, ~4000 px^2.
    let d_px = 0.011 * 1415.0 / 0.218;
    let disc = std::f64::consts::PI * d_px * d_px / 4.0;
    assert!(
        (b.area_px / disc - 1.0).abs() < 0.15,
        "area {} vs {disc}",
        b.area_px
    );
    assert!(b.circularity > 0.8 && b.convexity > 0.95, "{b:?}");
    let [bl, g, r] = b.mean_bgr;
    assert!(r > 100.0 && r > 3.0 * g && r > 3.0 * bl, "{:?}", b.mean_bgr);
    assert_eq!(b.split_from, 1);
    assert_eq!((dbg.width, dbg.height), (1280, 960));
    assert_ne!(dbg.data, scene.image.data, "the debug image is annotated");
    // RGB input gives the same blob with the colour in RGB order.
    let rgb: Vec<u8> = scene
        .image
        .data
        .chunks(3)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect();
    let v = ImageView::new(&rgb, 1280, 960, 1280 * 3, PixelFormat::Rgb).unwrap();
    let rb = detect(&v, &DetectorParams::default()).unwrap();
    assert_eq!(rb.len(), 1);
    assert!((rb[0].centroid_px - b.centroid_px).norm() < 1e-9);
    assert!((rb[0].mean_bgr[2] - r).abs() < 1e-9);
}

#[test]
fn no_red_gives_an_empty_list() {
    let mut cfg = SceneConfig::new(11, straight_down());
    cfg.required.retain(|c| *c != CandyColour::Red);
    cfg.candies = Some(vec![]);
    let scene = render_scene(&cfg).unwrap();
    assert!(
        detect(&scene.image.view().unwrap(), &DetectorParams::default())
            .unwrap()
            .is_empty()
    );
    let grey = vec![128u8; 64 * 48 * 3];
    let v = ImageView::new(&grey, 64, 48, 64 * 3, PixelFormat::Bgr).unwrap();
    assert!(detect(&v, &DetectorParams::default()).unwrap().is_empty());
}

#[test]
fn bad_images_and_params_are_clear_errors() {
    let d = vec![0u8; 100];
    assert!(matches!(
        ImageView::new(&d, 0, 10, 0, PixelFormat::Bgr),
        Err(Error::EmptyImage { .. })
    ));
    assert!(matches!(
        ImageView::new(&d, 10, 10, 30, PixelFormat::Bgr),
        Err(Error::BadImageSize { .. })
    ));
    assert!(matches!(
        ImageView::new(&d, 10, 4, 20, PixelFormat::Bgr),
        Err(Error::BadImageSize { .. })
    ));
    let g = ImageView::new(&d, 10, 10, 10, PixelFormat::Gray).unwrap();
    let e = detect(&g, &DetectorParams::default()).unwrap_err();
    assert!(matches!(e, Error::BadChannels { expected: 3, .. }), "{e}");
    assert!(e.to_string().contains("BGR"));
    // Strided rows (a crop of a wider buffer) are fine.
    let wide = vec![200u8; 20 * 3 * 10];
    let v = ImageView::new(&wide, 10, 10, 60, PixelFormat::Bgr).unwrap();
    assert!(detect(&v, &DetectorParams::default()).unwrap().is_empty());
    let empty = opencv::core::Mat::default();
    assert!(matches!(
        detect_mat(&empty, &DetectorParams::default()),
        Err(Error::EmptyImage { .. })
    ));

    let ok = ImageView::new(&wide, 10, 10, 60, PixelFormat::Bgr).unwrap();
    let p = DetectorParams {
        min_area_px: f64::NAN,
        ..DetectorParams::default()
    };
    assert!(matches!(
        detect(&ok, &p),
        Err(Error::InvalidParameter { .. })
    ));
    let p = DetectorParams {
        bands: vec![HsvRange {
            lower: [10, 0, 0],
            upper: [5, 255, 255],
        }],
        ..DetectorParams::default()
    };
    assert!(matches!(
        detect(&ok, &p),
        Err(Error::InvalidParameter { .. })
    ));
    let mut p = DetectorParams::default();
    p.model.classes.clear();
    assert!(matches!(
        detect(&ok, &p),
        Err(Error::InvalidParameter { .. })
    ));
    let mut p = DetectorParams::default();
    p.model.classes[0].prototypes_bgr.clear();
    assert!(
        detect(&ok, &p)
            .unwrap_err()
            .to_string()
            .contains("prototype")
    );
    let p = DetectorParams {
        light_window_px: 0,
        ..DetectorParams::default()
    };
    assert!(matches!(
        detect(&ok, &p),
        Err(Error::InvalidParameter { .. })
    ));
    // The peak checks of the colour model: a fraction above one, a negative area.
    for p in [
        DetectorParams {
            min_part_colour: 1.5,
            ..DetectorParams::default()
        },
        DetectorParams {
            split_area: -1.0,
            ..DetectorParams::default()
        },
        DetectorParams {
            split_elongation: f64::INFINITY,
            ..DetectorParams::default()
        },
    ] {
        let e = detect(&ok, &p).unwrap_err().to_string();
        assert!(e.contains("min_part_colour") || e.contains("split_"), "{e}");
    }
    // Settings OpenCV would take seconds or gigabytes on are refused by name, with the bound.
    let p = DetectorParams {
        shadow_blur_px: 300.0,
        ..DetectorParams::all_colours()
    };
    let e = detect(&ok, &p).unwrap_err().to_string();
    assert!(e.contains("shadow_blur_px") && e.contains("25 px"), "{e}");
    let mut p = DetectorParams::all_colours();
    p.model.background_bgr = vec![[200, 200, 200]; 2000];
    let e = detect(&ok, &p).unwrap_err().to_string();
    assert!(e.contains("prototypes") && e.contains("1024"), "{e}");
    // 0 = no opening or closing, as documented, on either detector.
    for base in [DetectorParams::default(), DetectorParams::all_colours()] {
        let p = DetectorParams {
            open_px: 0,
            close_px: 0,
            ..base
        };
        detect(&ok, &p).expect("open_px = close_px = 0 run");
    }
    // 16-bit and 4-channel matrices are refused with advice.
    for typ in [opencv::core::CV_16UC3, opencv::core::CV_8UC4] {
        let m = opencv::core::Mat::new_rows_cols_with_default(
            20,
            20,
            typ,
            opencv::core::Scalar::all(0.0),
        )
        .unwrap();
        let e = detect_mat(&m, &DetectorParams::default()).unwrap_err();
        assert!(matches!(e, Error::BadChannels { .. }), "{e}");
    }
    // A huge image whose buffer is short is refused before anything reads it.
    assert!(matches!(
        ImageView::new(&d, 100_000, 100_000, 300_000, PixelFormat::Bgr),
        Err(Error::BadImageSize { .. })
    ));
    // A truncated photo is a read error, not a panic.
    let src = crate::common::shared_dir().join("photos/skittles/1.jpg");
    let bytes = std::fs::read(src).unwrap();
    let cut = std::env::temp_dir().join(format!("arm-vision-cut-{}.jpg", std::process::id()));
    std::fs::write(&cut, &bytes[..200]).unwrap();
    let r = arm_vision::image::load_image(&cut);
    std::fs::remove_file(&cut).unwrap();
    assert!(r.is_err(), "a 200-byte JPEG decoded");
}

#[test]
fn params_round_trip_through_json() {
    let p = DetectorParams::report();
    let s = serde_json::to_string(&p).unwrap();
    let q: DetectorParams = serde_json::from_str(&s).unwrap();
    assert_eq!(p, q);
    // Missing fields fall back to the defaults.
    let partial: DetectorParams = serde_json::from_str(r#"{"min_area_px": 500.0}"#).unwrap();
    assert_eq!(partial.min_area_px, 500.0);
    assert_eq!(partial.bands, DetectorParams::red().bands);
    assert_eq!(p.bands[0].lower, [0, 145, 145]);
}

#[test]
fn renderer_is_deterministic() {
    let cfg = SceneConfig::new(5, typical_pose(5));
    let a = render_scene(&cfg).unwrap();
    let b = render_scene(&cfg).unwrap();
    assert_eq!(a, b);
    let c = render_scene(&SceneConfig::new(6, typical_pose(5))).unwrap();
    assert_ne!(a.image.data, c.image.data);
}

#[test]
fn renderer_rejects_bad_settings() {
    let mut cfg = SceneConfig::new(1, straight_down());
    cfg.noise_sigma = f64::NAN;
    assert!(render_scene(&cfg).is_err());
    let mut cfg = SceneConfig::new(1, straight_down());
    cfg.intrinsics.fx = f64::INFINITY;
    assert!(matches!(
        render_scene(&cfg),
        Err(Error::InvalidParameter { .. })
    ));
    let mut cfg = SceneConfig::new(1, straight_down());
    cfg.intrinsics.width = 20_000;
    assert!(matches!(
        render_scene(&cfg),
        Err(Error::InvalidParameter { .. })
    ));
    let mut cfg = SceneConfig::new(1, straight_down());
    cfg.n_candies = 1_000_000;
    assert!(matches!(
        render_scene(&cfg),
        Err(Error::InvalidParameter { .. })
    ));
    let below = look_at(
        Point3::new(0.15, 0.0, -0.1),
        Point3::new(0.15, 0.0, -0.3),
        Vector3::x(),
    )
    .unwrap();
    assert!(matches!(
        render_scene(&SceneConfig::new(1, below)),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn coarse_to_fine_equals_the_whole_frame() {
    let full = DetectorParams {
        coarse_to_fine: false,
        ..DetectorParams::hsv_red()
    };
    let fast = DetectorParams::hsv_red();
    assert!(fast.coarse_to_fine);
    let mut images = Vec::new();
    for seed in 0..6 {
        let mut cfg = SceneConfig::new(500 + seed, typical_pose(500 + seed));
        cfg.touching_red_pairs = 1;
        cfg.margin_px = 0.0;
        images.push(render_scene(&cfg).unwrap().image);
    }
    let dir = crate::common::shared_dir().join("photos/skittles");
    for name in ["1.jpg", "4.jpg", "97.jpg"] {
        images.push(arm_vision::image::load_image(dir.join(name)).unwrap());
    }
    for img in &images {
        let v = img.view().unwrap();
        assert_eq!(
            colour_mask(&v, &fast).unwrap(),
            colour_mask(&v, &full).unwrap()
        );
        assert_eq!(detect(&v, &fast).unwrap(), detect(&v, &full).unwrap());
    }
}

#[test]
fn dim_and_bright_rooms_keep_working() {
    for (k, exposure) in [0.4, 0.6, 1.3].into_iter().enumerate() {
        for seed in 0..3 {
            let seed = 600 + 10 * k as u64 + seed;
            let mut cfg = SceneConfig::new(seed, typical_pose(seed));
            cfg.exposure = exposure;
            cfg.margin_px = 80.0;
            let scene = render_scene(&cfg).unwrap();
            let blobs = detect(&scene.image.view().unwrap(), &DetectorParams::default()).unwrap();
            let s = score(&cfg, &scene, &blobs);
            s.assert_exact(&format!("exposure {exposure} seed {seed}"));
        }
    }
}

#[test]
fn random_bytes_never_panic() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(77);
    for (w, h) in [(1, 1), (3, 200), (640, 480), (97, 61)] {
        let data: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
        let v = ImageView::new(&data, w, h, w * 3, PixelFormat::Bgr).unwrap();
        let blobs = detect(&v, &DetectorParams::default()).unwrap();
        for b in blobs {
            assert!(b.centroid_px.x.is_finite() && b.centroid_px.y.is_finite());
        }
        let (_, dbg) = detect_debug(&v, &DetectorParams::default()).unwrap();
        assert_eq!((dbg.width, dbg.height), (w, h));
    }
}
