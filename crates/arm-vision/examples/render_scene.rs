//! Renders one synthetic scene, runs the detector on it and writes both images.
//!
//! `cargo run -p arm-vision --example render_scene -- SEED OUT_DIR`

use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, look_at, pixels_to_plane};
use arm_vision::detect::{DetectorParams, detect_debug};
use arm_vision::image::save_image;
use arm_vision::scene::{SceneConfig, render_scene};
use nalgebra::{Point3, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map_or(Ok(1), |s| s.parse())?;
    let out = std::path::PathBuf::from(args.get(2).map_or("/tmp", String::as_str));
    let cam = look_at(
        Point3::new(0.10, 0.02, 0.22),
        Point3::new(0.15, 0.0, 0.0),
        Vector3::x(),
    )?;
    let mut cfg = SceneConfig::new(seed, cam);
    cfg.touching_red_pairs = 1;
    let scene = render_scene(&cfg)?;
    save_image(out.join("scene.png"), &scene.image.view()?)?;
    let (blobs, dbg) = detect_debug(&scene.image.view()?, &DetectorParams::default())?;
    save_image(out.join("scene-debug.png"), &dbg.view()?)?;
    let px: Vec<_> = blobs.iter().map(|b| b.centroid_px).collect();
    let pts = pixels_to_plane(&cfg.intrinsics, &cam, &px, CANDY_CENTRE_HEIGHT_M)?;
    for (b, p) in blobs.iter().zip(&pts) {
        println!(
            "blob ({:.1}, {:.1}) px area {:.0} circ {:.2} conv {:.2} -> ({:.1}, {:.1}) mm",
            b.centroid_px.x,
            b.centroid_px.y,
            b.area_px,
            b.circularity,
            b.convexity,
            p.x * 1e3,
            p.y * 1e3
        );
    }
    for c in &scene.candies {
        println!(
            "truth {} ({:.1}, {:.1}) mm",
            c.colour.name(),
            c.centre.x * 1e3,
            c.centre.y * 1e3
        );
    }
    Ok(())
}
