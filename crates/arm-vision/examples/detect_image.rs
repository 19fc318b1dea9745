//! Runs the red detector on an image file and writes the annotated debug image.
//!
//! `cargo run -p arm-vision --example detect_image -- IMAGE OUT.png`

use arm_vision::detect::{DetectorParams, detect_debug};
use arm_vision::image::{load_image, save_image};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(input), Some(out)) = (args.get(1), args.get(2)) else {
        return Err("usage: detect_image IMAGE OUT.png".into());
    };
    let img = load_image(input)?;
    let (blobs, dbg) = detect_debug(&img.view()?, &DetectorParams::default())?;
    for (i, b) in blobs.iter().enumerate() {
        println!(
            "{i}: ({:.1}, {:.1}) px, area {:.0}, circularity {:.2}, convexity {:.2}, split from {}",
            b.centroid_px.x, b.centroid_px.y, b.area_px, b.circularity, b.convexity, b.split_from
        );
    }
    save_image(out, &dbg.view()?)?;
    Ok(())
}
