//! `arm-cli detect IMAGE`: run the red-candy detector on a photo, print each blob and,
//! with a camera pose, where it lies on the table. How users tune thresholds to their
//! own light (`--params FILE.json` with any fields of `DetectorParams`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use arm_core::{Joints, forward};
use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, Intrinsics, pixels_to_plane};
use arm_vision::detect::{Blob, DetectorParams, detect_debug};
use arm_vision::image::{load_image, save_image};
use clap::Args;
use serde::Serialize;

use crate::model_file;

/// Arguments of `arm-cli detect`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct DetectArgs {
    /// The photo (PNG, JPEG, ...).
    pub image: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the annotated image (outlines kept in green, rejected in yellow) here.
    #[arg(long, value_name = "OUT.png")]
    pub debug: Option<PathBuf>,
    /// Joint angles (rad) at which the photo was taken: prints table positions.
    #[arg(long, num_args = 4, value_names = ["Q1", "Q2", "Q3", "Q4"])]
    pub q: Option<Vec<f64>>,
    /// Arm model file (TOML) instead of the built-in DTU arm (for --q).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Camera intrinsics file (TOML or JSON, as `arm-vision` writes) instead of the C270
    /// defaults.
    #[arg(long, value_name = "FILE")]
    pub intrinsics: Option<PathBuf>,
    /// Detector settings (JSON with any `DetectorParams` fields) instead of the defaults.
    #[arg(long, value_name = "FILE.json")]
    pub params: Option<PathBuf>,
    /// Height of the table plane, mm (base frame).
    #[arg(long, default_value_t = 0.0)]
    pub table_z_mm: f64,
}

#[derive(Debug, Serialize)]
struct Row {
    centroid_px: [f64; 2],
    area_px: f64,
    circularity: f64,
    convexity: f64,
    mean_bgr: [f64; 3],
    split_from: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    table_mm: Option<[f64; 3]>,
}

/// The image and one row per red blob (with table positions when `--q` is given).
fn detect_rows(a: &DetectArgs) -> Result<(arm_vision::Image, Vec<Row>)> {
    let img = load_image(&a.image)?;
    let params = match &a.params {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read detector settings {}", p.display()))?;
            let params: DetectorParams = serde_json::from_str(&text).with_context(|| {
                format!(
                    "{}: not DetectorParams JSON (fields as in `arm-cli detect --help`)",
                    p.display()
                )
            })?;
            params.validate()?;
            params
        }
        None => DetectorParams::default(),
    };
    let (blobs, dbg) = detect_debug(&img.view()?, &params)?;
    if let Some(out) = &a.debug {
        save_image(out, &dbg.view()?)?;
    }
    let table = match &a.q {
        Some(q) => Some(table_positions(a, q, &img, &blobs)?),
        None => None,
    };
    let rows = blobs
        .iter()
        .enumerate()
        .map(|(i, b)| Row {
            centroid_px: [b.centroid_px.x, b.centroid_px.y],
            area_px: b.area_px,
            circularity: b.circularity,
            convexity: b.convexity,
            mean_bgr: b.mean_bgr,
            split_from: b.split_from,
            table_mm: table.as_ref().map(|t: &Vec<[f64; 3]>| t[i]),
        })
        .collect();
    Ok((img, rows))
}

/// Runs `arm-cli detect`.
///
/// # Errors
/// Unreadable image or settings files, bad joint angles, an image whose size differs
/// from the intrinsics when a pose is given, rays that miss the table.
pub fn run(a: &DetectArgs) -> Result<()> {
    let (img, rows) = detect_rows(a)?;
    let mut text = String::new();
    if a.json {
        text = serde_json::to_string_pretty(&rows)?;
        text.push('\n');
        return emit(&text);
    }
    writeln!(
        text,
        "{}: {} red candies ({}x{} px)",
        a.image.display(),
        rows.len(),
        img.width,
        img.height
    )?;
    for (i, r) in rows.iter().enumerate() {
        write!(
            text,
            "{i:3}  centroid ({:7.1}, {:7.1}) px  area {:7.0} px^2  circularity {:.2}  convexity {:.2}",
            r.centroid_px[0], r.centroid_px[1], r.area_px, r.circularity, r.convexity
        )?;
        if r.split_from > 1 {
            write!(text, "  (1 of {} touching)", r.split_from)?;
        }
        if let Some(t) = r.table_mm {
            write!(
                text,
                "  table ({:6.1}, {:6.1}, {:4.1}) mm",
                t[0], t[1], t[2]
            )?;
        }
        text.push('\n');
    }
    emit(&text)
}

/// Prints to stdout; a closed pipe (`| head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn table_positions(
    a: &DetectArgs,
    q: &[f64],
    img: &arm_vision::Image,
    blobs: &[Blob],
) -> Result<Vec<[f64; 3]>> {
    let [q1, q2, q3, q4] = q else {
        bail!("--q takes four joint angles in rad");
    };
    if q.iter().any(|v| !v.is_finite()) || !a.table_z_mm.is_finite() {
        bail!("--q and --table-z-mm must be finite numbers");
    }
    let model = model_file::load_model(a.model.as_deref())?;
    let intr = match &a.intrinsics {
        Some(p) => Intrinsics::load(p)?,
        None => Intrinsics::c270(),
    };
    if img.width != intr.width as usize || img.height != intr.height as usize {
        bail!(
            "the photo is {}x{} px but the intrinsics are for {}x{}: pass --intrinsics for this resolution",
            img.width,
            img.height,
            intr.width,
            intr.height
        );
    }
    let cam = forward(&model, &Joints::new(*q1, *q2, *q3, *q4)).camera_optical(&model);
    let px: Vec<_> = blobs.iter().map(|b| b.centroid_px).collect();
    let pts = pixels_to_plane(
        &intr,
        &cam,
        &px,
        a.table_z_mm * 1e-3 + CANDY_CENTRE_HEIGHT_M,
    )?;
    Ok(pts
        .iter()
        .map(|p| [p.x * 1e3, p.y * 1e3, p.z * 1e3])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_core::ArmModel;
    use arm_vision::scene::{Candy, CandyColour, SceneConfig, render_scene};
    use nalgebra::Point3;

    #[test]
    fn table_positions_match_a_rendered_scene() {
        let model = ArmModel::dtu();
        // Stylus straight down over x = 0.12 m: the camera looks at the table below it.
        let q = [0.1, 1.3, -1.2, -0.5 * std::f64::consts::PI - 0.1];
        let cam = forward(&model, &Joints::new(q[0], q[1], q[2], q[3])).camera_optical(&model);
        let c = cam.translation.vector;
        let truth = [
            Point3::new(c.x + 0.012, c.y + 0.008, CANDY_CENTRE_HEIGHT_M),
            Point3::new(c.x - 0.015, c.y - 0.004, CANDY_CENTRE_HEIGHT_M),
        ];
        let mut cfg = SceneConfig::new(4, cam);
        cfg.candies = Some(vec![
            Candy {
                colour: CandyColour::Red,
                centre: truth[0],
            },
            Candy {
                colour: CandyColour::Red,
                centre: truth[1],
            },
            Candy {
                colour: CandyColour::Orange,
                centre: Point3::new(c.x, c.y + 0.02, 0.002),
            },
        ]);
        let scene = render_scene(&cfg).unwrap();
        let dir = std::env::temp_dir().join(format!("arm-detect-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.png");
        save_image(&path, &scene.image.view().unwrap()).unwrap();
        let args = DetectArgs {
            image: path.clone(),
            json: true,
            debug: Some(dir.join("debug.png")),
            q: Some(q.to_vec()),
            model: None,
            intrinsics: None,
            params: None,
            table_z_mm: 0.0,
        };
        let (_, rows) = detect_rows(&args).unwrap();
        assert_eq!(rows.len(), 2);
        for t in &truth {
            let best = rows
                .iter()
                .filter_map(|r| r.table_mm)
                .map(|p| ((p[0] - t.x * 1e3).powi(2) + (p[1] - t.y * 1e3).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 0.5, "candy at {t}: nearest detection {best} mm away");
        }
        assert!(dir.join("debug.png").is_file());
        // A wrong resolution for the intrinsics is refused with advice.
        let small = dir.join("small.png");
        let px = vec![0u8; 64 * 48 * 3];
        let v = arm_vision::ImageView::new(&px, 64, 48, 192, arm_vision::PixelFormat::Bgr).unwrap();
        save_image(&small, &v).unwrap();
        let e = detect_rows(&DetectArgs {
            image: small,
            ..args
        })
        .unwrap_err();
        assert!(e.to_string().contains("--intrinsics"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
