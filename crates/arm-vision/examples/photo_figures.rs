//! The detector's figures on a folder of labelled photos, optionally each photo resampled
//! first: red exact, every colour within one, MARPE, and the candy diameter per photo.
//!
//! `cargo run --release -p arm-vision --example photo_figures -- DIR [SCALE] [PALETTE]`
//! (SCALE e.g. 0.5; PALETTE e.g. red,yellow,green,purple; `-` for none). With
//! `ARM_UNSCALED=1` the lengths are taken in px as given (`reference_diameter_px` 0).

use std::collections::BTreeMap;

use arm_vision::colour::CandyColour;
use arm_vision::detect::{DetectorParams, detect_sized};
use arm_vision::image::{load_image, resized};

type Labels = BTreeMap<String, BTreeMap<String, serde_json::Value>>;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1).map(std::path::PathBuf::from) else {
        return Err("usage: photo_figures DIR [SCALE] [PALETTE]".into());
    };
    let scale: f64 = args.get(2).map_or(Ok(1.0), |s| s.parse())?;
    let mut params = DetectorParams::all_colours();
    params.reference_diameter_px = if std::env::var_os("ARM_UNSCALED").is_some() {
        0.0
    } else {
        arm_vision::detect::REFERENCE_DIAMETER_PX
    };
    if let Some(m) = std::env::var_os("ARM_METHOD") {
        params.method = arm_vision::detect::Method::from_name(&m.to_string_lossy())
            .ok_or("ARM_METHOD: paper or any-surface")?;
    }
    if let Some(p) = args.get(3).filter(|p| *p != "-") {
        let mut palette = Vec::new();
        for name in p.split(',') {
            palette.push(CandyColour::from_name(name).ok_or(format!("colour {name}?"))?);
        }
        params.palette = palette;
    }
    let labels: Labels = serde_json::from_str(&std::fs::read_to_string(dir.join("labels.json"))?)?;
    let (mut red_exact, mut within, mut marpe, mut n) = (0, 0, 0.0, 0);
    for (name, want) in &labels {
        let img = load_image(dir.join(name))?;
        let img = if (scale - 1.0).abs() > 1e-9 {
            resized(&img.view()?, scale)?
        } else {
            img
        };
        let (blobs, size, _) = detect_sized(&img.view()?, &params, false)?;
        let (mut all, mut err, mut total) = (true, 0u64, 0u64);
        let mut line = format!("{name:12} d {:6.1}", size.diameter_px.unwrap_or(0.0));
        for (key, v) in want {
            let (Some(c), Some(w)) = (CandyColour::from_name(key), v.as_u64()) else {
                continue;
            };
            let got = blobs.iter().filter(|b| b.colour == Some(c)).count() as u64;
            all &= got.abs_diff(w) <= 1;
            err += got.abs_diff(w);
            total += w;
            if c == CandyColour::Red {
                red_exact += usize::from(got == w);
            }
            line += &format!(" {}:{got}/{w}", c.name());
        }
        within += usize::from(all);
        #[allow(clippy::cast_precision_loss, reason = "counts")]
        if total > 0 {
            marpe += err as f64 / total as f64;
        }
        n += 1;
        println!("{line}");
    }
    #[allow(clippy::cast_precision_loss, reason = "counts")]
    let m = 100.0 * marpe / f64::from(n.max(1));
    println!(
        "{n} photos at {scale}x: red exact {red_exact}, every colour within one {within}, MARPE {m:.1} %"
    );
    Ok(())
}
