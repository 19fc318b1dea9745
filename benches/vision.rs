//! arm-vision hot paths: candy detection on a 1280x960 frame with touching groups (red
//! only and every colour; goal: at most half the time of the same pipeline in
//! opencv-python), the HSV detector of the report, the colour mask alone, the colour
//! table's build, back-projection, and the scene renderer.
//!
//! OpenCV runs on one thread here (`set_opencv_threads(1)`), as does the Python peer
//! `scripts/vision_peer.py` on the same frames (`--write-frames` below writes them).

use std::hint::black_box;

use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, look_at, pixels_to_plane};
use arm_vision::colour::{ColourModel, Lut};
use arm_vision::detect::{DetectorParams, colour_mask, detect};
use arm_vision::scene::{SceneConfig, render_scene};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point3, Vector3};

fn frame(seed: u64) -> (SceneConfig, arm_vision::scene::Scene) {
    let cam = look_at(
        Point3::new(0.11, 0.03, 0.22),
        Point3::new(0.15, 0.0, 0.0),
        Vector3::x(),
    )
    .expect("valid pose");
    let mut cfg = SceneConfig::new(seed, cam);
    cfg.n_candies = 24;
    cfg.touching_red_pairs = 1;
    cfg.touching_groups = 4;
    let scene = render_scene(&cfg).expect("scene renders");
    (cfg, scene)
}

fn bench(c: &mut Criterion) {
    arm_vision::set_opencv_threads(1).expect("OpenCV threads");
    let (cfg, scene) = frame(1);
    if let Ok(dir) = std::env::var("ARM_VISION_WRITE_FRAMES") {
        std::fs::create_dir_all(&dir).expect("the folder of ARM_VISION_WRITE_FRAMES");
        for seed in 1..=3 {
            let (_, s) = frame(seed);
            let path = std::path::Path::new(&dir).join(format!("frame-{seed}.png"));
            arm_vision::image::save_image(&path, &s.image.view().expect("view"))
                .expect("write frame");
        }
    }
    let view = scene.image.view().expect("view");
    let params = DetectorParams::default();
    let blobs = detect(&view, &params).expect("detect");
    assert!(!blobs.is_empty());

    let mut g = c.benchmark_group("vision");
    g.bench_function("detect_1280x960", |b| {
        b.iter(|| detect(black_box(&view), black_box(&params)).expect("detect"));
    });
    let all = DetectorParams::all_colours();
    g.bench_function("detect_1280x960_all_colours", |b| {
        b.iter(|| detect(black_box(&view), black_box(&all)).expect("detect"));
    });
    let hsv = DetectorParams::hsv_red();
    g.bench_function("detect_1280x960_hsv", |b| {
        b.iter(|| detect(black_box(&view), black_box(&hsv)).expect("detect"));
    });
    let model = ColourModel::lab();
    g.bench_function("colour_lut_build", |b| {
        b.iter(|| Lut::new(black_box(&model)).expect("lut"));
    });
    g.bench_function("colour_mask_1280x960", |b| {
        b.iter(|| colour_mask(black_box(&view), black_box(&params)).expect("mask"));
    });
    let px: Vec<_> = blobs.iter().map(|b| b.centroid_px).collect();
    g.bench_function("pixels_to_plane_blobs", |b| {
        b.iter(|| {
            pixels_to_plane(
                &cfg.intrinsics,
                black_box(&cfg.camera),
                black_box(&px),
                CANDY_CENTRE_HEIGHT_M,
            )
            .expect("back-project")
        });
    });
    g.sample_size(10);
    g.bench_function("render_scene_1280x960", |b| {
        b.iter(|| render_scene(black_box(&cfg)).expect("render"));
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
