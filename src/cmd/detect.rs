//! `arm-cli detect IMAGE`: run the candy detector on a photo, print each candy (colour,
//! centroid, area, touching group) and, with a camera pose, where it lies on the table.
//! How users tune the detector to their own light and candies (`--params FILE.json` with
//! any fields of `DetectorParams`, `--colour-model FILE` for the colour model alone).
//! `arm-cli detect --eval DIR`: the detector measured on labelled photos.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use arm_core::{Joints, forward};
use arm_vision::camera::{CANDY_CENTRE_HEIGHT_M, Intrinsics, pixels_to_plane};
use arm_vision::colour::{CandyColour, ColourModel};
use arm_vision::detect::{
    Blob, CandySize, DetectorParams, Method, candy_area_px, detect, detect_sized,
};
use arm_vision::image::{load_image, save_image};
use clap::Args;
use serde::Serialize;

use crate::model_file;

/// Arguments of `arm-cli detect`.
#[derive(Args, Debug)]
#[command(allow_negative_numbers = true)]
pub struct DetectArgs {
    /// The photo (PNG, JPEG, ...).
    #[arg(required_unless_present_any = ["eval", "learn"])]
    pub image: Option<PathBuf>,
    /// Colours to report: `red` (the default), `all`, or a colour name (orange, yellow,
    /// green, blue, pink, purple, brown).
    #[arg(long, default_value = "red")]
    pub colour: String,
    /// The colours present, comma-separated (e.g. `red,yellow,green,purple`): the model
    /// keeps only these classes and gives every candy the nearest of them (pink to red,
    /// lime to green). Without it every class of the model is possible.
    #[arg(long, value_name = "COLOURS", value_delimiter = ',')]
    pub palette: Option<Vec<String>>,
    /// The detector: `paper` (candies on white paper; the default) or `any-surface` (the
    /// table's colour and light estimated from the photo, every length a multiple of the
    /// candy diameter: other tables, light and camera heights).
    #[arg(long, value_name = "METHOD")]
    pub method: Option<String>,
    /// Colour model file (JSON or TOML with `background_bgr` and `classes`, as
    /// `ColourModel` serialises) instead of the built-in lab model.
    #[arg(long, value_name = "FILE")]
    pub colour_model: Option<PathBuf>,
    /// Measure the detector on the photos of DIR against DIR/labels.json (per photo, per
    /// colour counts: `{"a.jpg": {"red": 3, "orange": 5, ...}}`).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["image", "q", "debug"])]
    pub eval: Option<PathBuf>,
    /// Fit the colour model to a set-up from the photos of DIR and DIR/labels.json (counts
    /// per colour, as --eval reads them) with the any-surface detector, write it to --out
    /// and print the figures before and after on the half of the photos it was not fitted
    /// on (then fitted on all of them for --out). Use it with --colour-model FILE
    /// --method any-surface.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["image", "q", "debug", "eval"], requires = "out")]
    pub learn: Option<PathBuf>,
    /// The colour model file --learn writes (TOML; an existing file is refused).
    #[arg(long, value_name = "FILE.toml", requires = "learn")]
    pub out: Option<PathBuf>,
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
    colour: Option<CandyColour>,
    group: u32,
    centroid_px: [f64; 2],
    area_px: f64,
    circularity: f64,
    convexity: f64,
    mean_bgr: [f64; 3],
    split_from: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    table_mm: Option<[f64; 3]>,
    /// The candy diameter of the photo the detector used, px, and where it came from
    /// (`pose` or `image`).
    #[serde(skip_serializing_if = "Option::is_none")]
    candy_diameter_px: Option<f64>,
    candy_size_from: &'static str,
}

/// Where the candy size came from.
fn size_from(s: CandySize) -> &'static str {
    if s.from_pose { "pose" } else { "image" }
}

/// The detector settings of the arguments: `--params`, then `--colour-model` and
/// `--colour` on top.
fn params_of(a: &DetectArgs) -> Result<DetectorParams> {
    let mut params = match &a.params {
        Some(p) => {
            let text = crate::files::read_text(p, crate::files::MAX_SETTINGS_BYTES)
                .with_context(|| format!("cannot read detector settings {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| {
                format!(
                    "{}: not DetectorParams JSON (fields as in `arm-cli detect --help`)",
                    p.display()
                )
            })?
        }
        None => DetectorParams::default(),
    };
    if let Some(m) = &a.colour_model {
        params.model = ColourModel::load(m)?;
    }
    if let Some(names) = &a.palette {
        params.palette.clear();
        for name in names {
            match CandyColour::from_name(name.trim()) {
                Some(c) if params.model.index_of(c).is_some() => params.palette.push(c),
                Some(_) => bail!("--palette: the colour model has no {name:?} class"),
                None => bail!(
                    "--palette: {name:?} is no colour: list some of red, orange, yellow, green, blue, pink, purple, brown"
                ),
            }
        }
    }
    if let Some(m) = &a.method {
        params.method = match Method::from_name(m) {
            Some(m) => m,
            None => bail!(
                "--method {m:?}: use paper (candies on white paper, the default) or any-surface (any table, light and scale)"
            ),
        };
    }
    params.colours = match a.colour.as_str() {
        "all" => Vec::new(),
        name => match CandyColour::from_name(name) {
            Some(c) if params.palette.is_empty() || params.palette.contains(&c) => vec![c],
            Some(_) => {
                bail!("--colour {name:?} is not in the --palette: add it there or pick another")
            }
            None => bail!(
                "--colour {name:?}: use red, all, or one of orange, yellow, green, blue, pink, purple, brown"
            ),
        },
    };
    params.validate()?;
    Ok(params)
}

/// The image, one row per candy (with table positions when `--q` is given) and the candy
/// size used.
fn detect_rows(a: &DetectArgs) -> Result<(arm_vision::Image, Vec<Row>, CandySize)> {
    let Some(path) = &a.image else {
        bail!("give a photo (arm-cli detect IMAGE) or --eval DIR");
    };
    let img = load_image(path)?;
    let mut params = params_of(a)?;
    let pose = match &a.q {
        Some(q) => Some(camera_pose(a, q, &img)?),
        None => None,
    };
    // With a pose the size prior comes from the camera: a Smartie's 11 mm at the table's
    // distance.
    if let Some((intr, cam)) = &pose {
        if params.candy_area_px == 0.0 {
            params.candy_area_px = candy_area_px(intr, cam, a.table_z_mm * 1e-3, 0.011)?;
        }
    }
    let (blobs, size, dbg) = detect_sized(&img.view()?, &params, a.debug.is_some())?;
    if let (Some(out), Some(dbg)) = (&a.debug, dbg) {
        save_image(out, &dbg.view()?)?;
        if let Some(d) = size.diameter_px {
            eprintln!(
                "candy diameter {d:.1} px (from the {}); debug image {}",
                size_from(size),
                out.display()
            );
        }
    }
    let table = match &pose {
        Some((intr, cam)) => Some(table_positions(a, intr, cam, &blobs)?),
        None => None,
    };
    let rows = blobs
        .iter()
        .enumerate()
        .map(|(i, b)| Row {
            colour: b.colour,
            group: b.group,
            centroid_px: [b.centroid_px.x, b.centroid_px.y],
            area_px: b.area_px,
            circularity: b.circularity,
            convexity: b.convexity,
            mean_bgr: b.mean_bgr,
            split_from: b.split_from,
            table_mm: table.as_ref().map(|t: &Vec<[f64; 3]>| t[i]),
            candy_diameter_px: size.diameter_px,
            candy_size_from: size_from(size),
        })
        .collect();
    Ok((img, rows, size))
}

/// Runs `arm-cli detect`.
///
/// # Errors
/// Unreadable image or settings files, bad joint angles, an image whose size differs
/// from the intrinsics when a pose is given, rays that miss the table.
pub fn run(a: &DetectArgs) -> Result<()> {
    if let (Some(dir), Some(out)) = (&a.learn, &a.out) {
        let text = learn(a, dir, out)?;
        return emit(&text);
    }
    if let Some(dir) = &a.eval {
        let text = evaluate(a, dir)?;
        return emit(&text);
    }
    let (img, rows, size) = detect_rows(a)?;
    let mut text = String::new();
    if a.json {
        text = serde_json::to_string_pretty(&rows)?;
        text.push('\n');
        return emit(&text);
    }
    let what = if a.colour == "all" {
        String::new()
    } else {
        format!(" {}", a.colour)
    };
    let dia = size.diameter_px.map_or(String::new(), |d| {
        format!(", candy diameter {d:.1} px from the {}", size_from(size))
    });
    writeln!(
        text,
        "{}: {} candies{what} ({}x{} px{dia})",
        a.image
            .as_deref()
            .unwrap_or(std::path::Path::new(""))
            .display(),
        rows.len(),
        img.width,
        img.height
    )?;
    for (i, r) in rows.iter().enumerate() {
        let colour = r.colour.map_or("-", CandyColour::name);
        write!(
            text,
            "{i:3}  {colour:6}  group {:3}  centroid ({:7.1}, {:7.1}) px  area {:7.0} px^2  circularity {:.2}  convexity {:.2}",
            r.group, r.centroid_px[0], r.centroid_px[1], r.area_px, r.circularity, r.convexity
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

/// The camera model and pose of `--q` (the photo must have the intrinsics' size).
fn camera_pose(
    a: &DetectArgs,
    q: &[f64],
    img: &arm_vision::Image,
) -> Result<(Intrinsics, arm_core::Pose)> {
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
    Ok((intr, cam))
}

fn table_positions(
    a: &DetectArgs,
    intr: &Intrinsics,
    cam: &arm_core::Pose,
    blobs: &[Blob],
) -> Result<Vec<[f64; 3]>> {
    let px: Vec<_> = blobs.iter().map(|b| b.centroid_px).collect();
    let pts = pixels_to_plane(intr, cam, &px, a.table_z_mm * 1e-3 + CANDY_CENTRE_HEIGHT_M)?;
    Ok(pts
        .iter()
        .map(|p| [p.x * 1e3, p.y * 1e3, p.z * 1e3])
        .collect())
}

/// Counted and labelled candies of one photo, per colour of its label.
#[derive(Debug, Serialize)]
struct EvalRow {
    photo: String,
    counts: Vec<(CandyColour, usize, usize)>,
}

/// Per-photo labels of a folder: `{"a.jpg": {"red": 3, ...}}` from DIR/labels.json.
type LabelFile =
    std::collections::BTreeMap<String, std::collections::BTreeMap<String, serde_json::Value>>;

fn read_labels(dir: &std::path::Path) -> Result<LabelFile> {
    let lpath = dir.join("labels.json");
    let text =
        crate::files::read_text(&lpath, crate::files::MAX_SETTINGS_BYTES).with_context(|| {
            format!(
                "cannot read {}: --eval and --learn need DIR/labels.json",
                lpath.display()
            )
        })?;
    let labels: LabelFile = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: expected {{\"photo.jpg\": {{\"red\": 3, \"orange\": 5, ...}}, ...}}",
            lpath.display()
        )
    })?;
    if labels.is_empty() {
        bail!("{} lists no photos", lpath.display());
    }
    Ok(labels)
}

/// The labelled counts of one photo's entry (colours only; other keys are notes).
fn counts_of(
    lpath: &std::path::Path,
    name: &str,
    want: &std::collections::BTreeMap<String, serde_json::Value>,
) -> Result<Vec<(CandyColour, usize)>> {
    let mut out = Vec::new();
    for (key, v) in want {
        let Some(colour) = CandyColour::from_name(key) else {
            continue;
        };
        let Some(n) = v.as_u64() else {
            bail!(
                "{}: {name}: {key} must be a count, got {v}",
                lpath.display()
            );
        };
        out.push((colour, usize::try_from(n).unwrap_or(usize::MAX)));
    }
    Ok(out)
}

/// One photo's counted and labelled candies.
fn eval_row(
    name: &str,
    img: &arm_vision::Image,
    want: &[(CandyColour, usize)],
    params: &DetectorParams,
) -> Result<EvalRow> {
    let blobs =
        detect(&img.view()?, params).with_context(|| format!("detection failed on {name}"))?;
    let counts = want
        .iter()
        .map(|&(c, n)| (c, blobs.iter().filter(|b| b.colour == Some(c)).count(), n))
        .collect();
    Ok(EvalRow {
        photo: name.to_owned(),
        counts,
    })
}

/// The figures of some photos' rows.
#[derive(Debug, Default)]
struct Summary {
    photos: usize,
    red_n: usize,
    red_exact: usize,
    within: usize,
    /// MARPE (the score of the course whose photos are in shared/photos/put-candies): per
    /// photo the sum of the absolute count errors over its labelled colours divided by
    /// their total, averaged over the photos with any candy, %.
    marpe: f64,
}

fn summary<'a>(rows: impl IntoIterator<Item = &'a EvalRow>) -> Summary {
    let mut s = Summary::default();
    let (mut marpe_sum, mut marpe_n) = (0.0, 0usize);
    for r in rows {
        s.photos += 1;
        let mut all_ok = true;
        for (c, got, want) in &r.counts {
            all_ok &= got.abs_diff(*want) <= 1;
            if *c == CandyColour::Red {
                s.red_n += 1;
                s.red_exact += usize::from(got == want);
            }
        }
        s.within += usize::from(all_ok);
        let total: usize = r.counts.iter().map(|c| c.2).sum();
        if total > 0 {
            let err: usize = r.counts.iter().map(|c| c.1.abs_diff(c.2)).sum();
            #[allow(clippy::cast_precision_loss, reason = "counts")]
            {
                marpe_sum += err as f64 / total as f64;
            }
            marpe_n += 1;
        }
    }
    #[allow(clippy::cast_precision_loss, reason = "counts")]
    {
        s.marpe = 100.0 * marpe_sum / marpe_n.max(1) as f64;
    }
    s
}

/// Runs `arm-cli detect --learn DIR --out FILE`: the report. Each photo is read once.
fn learn(a: &DetectArgs, dir: &std::path::Path, out: &std::path::Path) -> Result<String> {
    use arm_vision::learn::{Labelled, learn};
    if out.exists() {
        bail!(
            "{} exists: --learn does not write over a file; remove it or choose another --out",
            out.display()
        );
    }
    let labels = read_labels(dir)?;
    let lpath = dir.join("labels.json");
    let mut params = params_of(a)?;
    params.colours = Vec::new();
    params.method = Method::AnySurface;
    let colours = |name: &str, img: &arm_vision::Image| -> Result<Vec<[f64; 3]>> {
        arm_vision::surface::candy_colours(&img.view()?, &params)
            .with_context(|| format!("detection failed on {name}"))
    };
    // Fitted on every second photo by name (from the first), measured on the others.
    let mut photos = Vec::with_capacity(labels.len());
    let mut held = Vec::new();
    for (i, (name, want)) in labels.iter().enumerate() {
        let img =
            load_image(dir.join(name)).with_context(|| format!("photo {name} of the labels"))?;
        let counts = counts_of(&lpath, name, want)?;
        photos.push(Labelled {
            candies: colours(name, &img)?,
            counts,
        });
        if i % 2 == 1 {
            held.push((name, img));
        }
    }
    let mut text = String::new();
    if !held.is_empty() {
        let fit: Vec<Labelled> = photos.iter().step_by(2).cloned().collect();
        let after_params = DetectorParams {
            model: learn(&params.model, &fit)?,
            ..params.clone()
        };
        let (mut before, mut after) = (Vec::new(), Vec::new());
        for (k, (name, img)) in held.iter().enumerate() {
            let want = &photos[2 * k + 1].counts;
            before.push(eval_row(name, img, want, &params)?);
            after.push(eval_row(name, img, want, &after_params)?);
        }
        let (b, f) = (summary(&before), summary(&after));
        writeln!(
            text,
            "fitted on {} photos, measured on the other {}: red exact {} of {} before, {} after; MARPE {:.1} % before, {:.1} % after",
            fit.len(),
            held.len(),
            b.red_exact,
            b.red_n,
            f.red_exact,
            b.marpe,
            f.marpe
        )?;
    }
    let model = learn(&params.model, &photos)?;
    let toml = toml::to_string(&model).context("cannot write the colour model as TOML")?;
    std::fs::write(out, toml).with_context(|| format!("cannot write {}", out.display()))?;
    writeln!(
        text,
        "colour model fitted on all {} photos written to {} (use: arm-cli detect --method any-surface --colour-model {})",
        photos.len(),
        out.display(),
        out.display()
    )?;
    Ok(text)
}

/// `--eval DIR`: every photo of `DIR/labels.json` detected with every colour; per photo
/// the counted / labelled numbers, then the summary.
fn evaluate(a: &DetectArgs, dir: &std::path::Path) -> Result<String> {
    let labels = read_labels(dir)?;
    let lpath = dir.join("labels.json");
    let mut params = params_of(a)?;
    params.colours = Vec::new();
    let mut rows = Vec::with_capacity(labels.len());
    for (name, want) in &labels {
        let img =
            load_image(dir.join(name)).with_context(|| format!("photo {name} of the labels"))?;
        rows.push(eval_row(
            name,
            &img,
            &counts_of(&lpath, name, want)?,
            &params,
        )?);
    }
    if a.json {
        let mut t = serde_json::to_string_pretty(&rows)?;
        t.push('\n');
        return Ok(t);
    }
    let mut out = String::new();
    for r in &rows {
        write!(out, "{:20}", r.photo)?;
        for (c, got, want) in &r.counts {
            let mark = if got == want { ' ' } else { '*' };
            write!(out, "  {} {got:3}/{want:<3}{mark}", c.name())?;
        }
        out.push('\n');
    }
    if rows.len() >= 2 {
        // Per half (every second photo by name, from the first / from the second): the
        // built-in model and settings were fitted on the first half only.
        let a = summary(rows.iter().step_by(2));
        let b = summary(rows.iter().skip(1).step_by(2));
        writeln!(
            out,
            "every second photo by name from the first: red exact {} of {}, every colour within one {} of {}; from the second: {} of {}, {} of {}",
            a.red_exact, a.red_n, a.within, a.photos, b.red_exact, b.red_n, b.within, b.photos
        )?;
    }
    let s = summary(&rows);
    writeln!(
        out,
        "{} photos: red count exact on {} of {}; every colour within one on {} of {}; MARPE {:.1} %",
        s.photos, s.red_exact, s.red_n, s.within, s.photos, s.marpe
    )?;
    Ok(out)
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
            image: Some(path.clone()),
            colour: "red".into(),
            palette: None,
            method: None,
            learn: None,
            out: None,
            colour_model: None,
            eval: None,
            json: true,
            debug: Some(dir.join("debug.png")),
            q: Some(q.to_vec()),
            model: None,
            intrinsics: None,
            params: None,
            table_z_mm: 0.0,
        };
        let (_, rows, size) = detect_rows(&args).unwrap();
        assert!(size.from_pose && size.diameter_px.is_some_and(|d| d > 5.0));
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
            image: Some(small),
            ..args
        })
        .unwrap_err();
        assert!(e.to_string().contains("--intrinsics"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
