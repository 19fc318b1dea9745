//! Recordings exported as a LeRobotDataset v3.0 (`arm-cli export lerobot`,
//! `armcore.export_lerobot`): the layout of LeRobot's `lerobot/datasets/utils.py` and
//! `lerobot_dataset.py`, written with the `parquet` crate through Arrow arrays.
//!
//! ```text
//! OUT/meta/info.json                             codebase_version v3.0, fps, features, paths
//! OUT/meta/stats.json                            min, max, mean, std, count (q01..q99: joints and
//!                                                indices; the camera: per channel, 0..1, shape (3, 1, 1))
//! OUT/meta/tasks.parquet                         task (the pandas index), task_index
//! OUT/meta/episodes/chunk-000/file-000.parquet   one row per episode: length, tasks, indices, stats
//! OUT/data/chunk-000/file-000.parquet            one row per frame
//! OUT/videos/observation.images.wrist/chunk-000/file-000.mp4   the camera, when recorded
//! ```
//!
//! Each frame is one instant `t_k = t_0 + k / fps` of an episode, `t_0` its first measured
//! state. `observation.state` is the measured joint angles (rad) linearly interpolated
//! between the two `/joint_states` samples around `t_k` (held at the ends); `action` is the
//! commanded angles of `/joint_commands` interpolated the same way, or, for a recording
//! without commands (a taught demonstration), the measured state itself: where the hand
//! put the arm. The camera frame at `t_k` is the latest image at or before `t_k` (the first
//! image before it), encoded as H.264 MP4 by `ffmpeg` when it is on `PATH`; without it the
//! frames go into the data file as images (LeRobot's `image` dtype, each frame's encoded
//! image as recorded) and the summary says so.
//!
//! The dataset is written to `OUT.partial` and renamed to `OUT` when it is complete, so a
//! failed or killed export never leaves a dataset that looks whole.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use arm_core::Joints;
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array,
    RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::Serialize;
use serde_json::{Value, json};

pub use crate::record::read::interpolate;
use crate::record::read::{Recorded, read_recording};

/// The dataset format written.
pub const CODEBASE_VERSION: &str = "v3.0";
/// The camera feature's name.
pub const IMAGE_KEY: &str = "observation.images.wrist";
/// The frame rate when the recordings' own cannot be told (fewer than two states).
pub const DEFAULT_FPS: u32 = 50;
/// LeRobot's defaults for how files are split (one file holds all here).
const CHUNKS_SIZE: u32 = 1000;
const DATA_FILE_SIZE_MB: u32 = 100;
const VIDEO_FILE_SIZE_MB: u32 = 200;
const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// How to export.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Frames per second; `None`: the recordings' own rate of `/joint_states` (rounded to
    /// a whole number of Hz), [`DEFAULT_FPS`] when it cannot be told.
    pub fps: Option<u32>,
    /// Replace an `OUT` that exists and is not empty (and a leftover `OUT.partial`).
    pub force: bool,
    /// Write the camera as video when the recordings have images (needs `ffmpeg`).
    pub video: bool,
    /// `info.json`'s `robot_type`.
    pub robot_type: String,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            fps: None,
            force: false,
            video: true,
            robot_type: "dtu_arm_ax12".to_owned(),
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, Serialize)]
pub struct ExportSummary {
    /// The dataset's folder.
    pub out_dir: PathBuf,
    /// Frames per second.
    pub fps: u32,
    /// Episodes written.
    pub episodes: usize,
    /// Frames written (all episodes).
    pub frames: usize,
    /// Distinct task texts.
    pub tasks: usize,
    /// Bytes of every file of the dataset.
    pub bytes: u64,
    /// The video feature written, if any.
    pub video: Option<String>,
    /// For each episode: `commands` when its action is `/joint_commands`, `state` when it
    /// is the measured state (no commands recorded).
    pub action_source: Vec<String>,
    /// What was left out and why (e.g. the video without ffmpeg).
    pub notes: Vec<String>,
}

/// One episode resampled at the dataset's frame rate.
#[derive(Debug, Clone)]
pub struct Frames {
    /// The task text.
    pub task: String,
    /// Frame stamps, ns since the epoch.
    pub stamps_ns: Vec<u64>,
    /// Measured joint angles, rad.
    pub state: Vec<[f32; 4]>,
    /// Commanded joint angles (or the measured ones), rad.
    pub action: Vec<[f32; 4]>,
    /// Whether `action` is the commands.
    pub commanded: bool,
}

fn f32s(q: &Joints) -> [f32; 4] {
    [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]
}

/// The frame stamps of a span `[start, end]` ns at `fps`: `start + round(k * 1e9 / fps)`.
#[must_use]
pub fn frame_stamps(start_ns: u64, end_ns: u64, fps: u32) -> Vec<u64> {
    let n = (u128::from(end_ns.saturating_sub(start_ns)) * u128::from(fps) / 1_000_000_000) as u64;
    (0..=n)
        .map(|k| {
            start_ns
                + ((u128::from(k) * 1_000_000_000 + u128::from(fps) / 2) / u128::from(fps)) as u64
        })
        .filter(|t| *t <= end_ns)
        .collect()
}

/// The recording's own rate of `/joint_states`, Hz (the median interval), if it has two
/// states or more.
#[must_use]
pub fn own_rate(rec: &Recorded) -> Option<u32> {
    let mut d: Vec<u64> = rec
        .states
        .windows(2)
        .map(|w| w[1].0 - w[0].0)
        .filter(|d| *d > 0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    let median = d[d.len() / 2] as f64;
    Some((1e9 / median).round().max(1.0) as u32)
}

/// Every episode of `rec` resampled at `fps`.
///
/// # Errors
/// An episode without a measured state.
pub fn resample(rec: &Recorded, fps: u32, name: &str) -> Result<Vec<Frames>> {
    let positions: Vec<(u64, Joints)> = rec.states.iter().map(|(t, s)| (*t, s.position)).collect();
    let mut out = Vec::new();
    for e in &rec.episodes {
        let inside: Vec<&(u64, Joints)> = positions
            .iter()
            .filter(|(t, _)| (e.start_ns..=e.end_ns).contains(t))
            .collect();
        let (Some(first), Some(last)) = (inside.first(), inside.last()) else {
            bail!(
                "{name}: episode {} ('{}') has no joint states, so no frames; record it again or leave the file out",
                e.index,
                e.task
            );
        };
        let stamps = frame_stamps(first.0, last.0, fps);
        let state: Vec<[f32; 4]> = stamps
            .iter()
            .map(|t| f32s(&interpolate(&positions, *t)))
            .collect();
        let commanded = !rec.commands.is_empty();
        let action = if commanded {
            stamps
                .iter()
                .map(|t| f32s(&interpolate(&rec.commands, *t)))
                .collect()
        } else {
            state.clone()
        };
        out.push(Frames {
            task: if e.task.is_empty() {
                "demonstration".to_owned()
            } else {
                e.task.clone()
            },
            stamps_ns: stamps,
            state,
            action,
            commanded,
        });
    }
    Ok(out)
}

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build()
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let file =
        fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = ArrowWriter::try_new(file, batch.schema(), Some(props()))
        .with_context(|| format!("cannot write {}", path.display()))?;
    w.write(batch)
        .and_then(|()| w.close().map(drop))
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn joints_array(rows: &[[f32; 4]]) -> Result<ArrayRef> {
    let values = Float32Array::from_iter_values(rows.iter().flatten().copied());
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Ok(Arc::new(FixedSizeListArray::try_new(
        item,
        4,
        Arc::new(values),
        None,
    )?))
}

fn joints_type() -> DataType {
    DataType::FixedSizeList(Arc::new(Field::new("item", DataType::Float32, true)), 4)
}

/// An episode's rows `from..to` of the data and its task's index.
type Span = (usize, usize, usize);

/// The per-frame columns of every episode, in dataset order.
struct Table {
    state: Vec<[f32; 4]>,
    action: Vec<[f32; 4]>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    task_index: Vec<i64>,
}

fn stats_of(rows: &[Vec<f64>]) -> Value {
    let dims = rows.first().map_or(0, Vec::len);
    let n = rows.len() as f64;
    let col = |j: usize| -> Vec<f64> { rows.iter().map(|r| r[j]).collect() };
    let mut o = serde_json::Map::new();
    let mut min = Vec::new();
    let mut max = Vec::new();
    let mut mean = Vec::new();
    let mut std = Vec::new();
    let mut qs: Vec<Vec<f64>> = vec![Vec::new(); QUANTILES.len()];
    for j in 0..dims {
        let mut c = col(j);
        c.sort_by(f64::total_cmp);
        let m = c.iter().sum::<f64>() / n;
        min.push(c[0]);
        max.push(c[c.len() - 1]);
        mean.push(m);
        std.push((c.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt());
        for (k, (_, q)) in QUANTILES.iter().enumerate() {
            // numpy's default (linear) quantile
            let pos = q * (c.len() - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = pos.ceil() as usize;
            qs[k].push(c[lo] + (c[hi] - c[lo]) * (pos - lo as f64));
        }
    }
    o.insert("min".into(), json!(min));
    o.insert("max".into(), json!(max));
    o.insert("mean".into(), json!(mean));
    o.insert("std".into(), json!(std));
    o.insert("count".into(), json!([rows.len()]));
    for (k, (name, _)) in QUANTILES.iter().enumerate() {
        o.insert((*name).into(), json!(qs[k]));
    }
    Value::Object(o)
}

fn feature(dtype: &str, shape: &[usize], names: Option<&[&str]>) -> Value {
    json!({"dtype": dtype, "shape": shape, "names": names})
}

/// The camera of one recording, decoded lazily: the frame shown at each stamp.
struct Camera<'a> {
    rec: &'a Recorded,
    name: String,
    shown: Option<usize>,
    rgb: Vec<u8>,
    size: (u32, u32),
    /// Per channel of the shown image: min, max, mean, mean of squares (0..1).
    channels: [[f64; 4]; 3],
}

/// The camera frames' pixel statistics, per channel on LeRobot's 0..1 scale.
#[derive(Debug, Clone, Default)]
struct PixelStats {
    min: [f64; 3],
    max: [f64; 3],
    mean_sum: [f64; 3],
    sq_sum: [f64; 3],
    frames: usize,
}

impl PixelStats {
    fn add(&mut self, c: &[[f64; 4]; 3]) {
        for (k, c) in c.iter().enumerate() {
            if self.frames == 0 {
                self.min[k] = c[0];
                self.max[k] = c[1];
            }
            self.min[k] = self.min[k].min(c[0]);
            self.max[k] = self.max[k].max(c[1]);
            self.mean_sum[k] += c[2];
            self.sq_sum[k] += c[3];
        }
        self.frames += 1;
    }

    /// As stats.json holds an image's: shape (3, 1, 1) per statistic.
    fn json(&self) -> Value {
        let n = self.frames.max(1) as f64;
        let per = |f: &dyn Fn(usize) -> f64| -> Value { json!([[[f(0)]], [[f(1)]], [[f(2)]]]) };
        let mean = |k: usize| self.mean_sum[k] / n;
        json!({
            "min": per(&|k| self.min[k]),
            "max": per(&|k| self.max[k]),
            "mean": per(&mean),
            "std": per(&|k| (self.sq_sum[k] / n - mean(k) * mean(k)).max(0.0).sqrt()),
            "count": [self.frames],
        })
    }
}

impl<'a> Camera<'a> {
    fn new(rec: &'a Recorded, name: &str) -> Self {
        Self {
            rec,
            name: name.to_owned(),
            shown: None,
            rgb: Vec::new(),
            size: (0, 0),
            channels: [[0.0; 4]; 3],
        }
    }

    /// The RGB pixels of the latest image at or before `t` (the first image before it).
    fn at(&mut self, t: u64) -> Result<(&[u8], (u32, u32))> {
        let i = self
            .rec
            .images
            .partition_point(|im| im.stamp_ns <= t)
            .saturating_sub(1);
        if self.shown != Some(i) {
            let im = &self.rec.images[i];
            let img = image::load_from_memory(&im.data)
                .with_context(|| {
                    format!(
                        "{}: the camera image at {} ns ({}) does not decode",
                        self.name, im.stamp_ns, im.format
                    )
                })?
                .to_rgb8();
            self.size = img.dimensions();
            self.rgb = img.into_raw();
            self.shown = Some(i);
            let mut c = [[f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0]; 3];
            for px in self.rgb.chunks_exact(3) {
                for (k, c) in c.iter_mut().enumerate() {
                    let v = f64::from(px[k]) / 255.0;
                    c[0] = c[0].min(v);
                    c[1] = c[1].max(v);
                    c[2] += v;
                    c[3] += v * v;
                }
            }
            let n = (self.rgb.len() / 3).max(1) as f64;
            for c in &mut c {
                c[2] /= n;
                c[3] /= n;
            }
            self.channels = c;
        }
        Ok((&self.rgb, self.size))
    }
}

/// Whether `ffmpeg` runs.
#[must_use]
pub fn have_ffmpeg() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Encode every episode's camera frames into one MP4 at `path`; the frame size.
fn encode_video(
    path: &Path,
    fps: u32,
    episodes: &[(Camera<'_>, &Frames)],
) -> Result<((u32, u32), PixelStats)> {
    let mut cams: Vec<(Camera<'_>, &Frames)> = episodes
        .iter()
        .map(|(c, f)| (Camera::new(c.rec, &c.name), *f))
        .collect();
    let size = {
        let (c, f) = &mut cams[0];
        c.at(f.stamps_ns[0])?.1
    };
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let mut child = Command::new("ffmpeg")
        .args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args([
            "-s",
            &format!("{}x{}", size.0, size.1),
            "-r",
            &fps.to_string(),
            "-i",
            "-",
        ])
        // g=2 as LeRobot's encoder: every other frame a key frame, so seeks are exact.
        .args([
            "-c:v", "libx264", "-pix_fmt", "yuv420p", "-g", "2", "-crf", "23", "-preset",
            "veryfast",
        ])
        .arg(path)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot start ffmpeg")?;
    let mut pixels = PixelStats::default();
    let written = (|| -> Result<()> {
        let mut stdin = child.stdin.take().context("ffmpeg has no input")?;
        for (cam, frames) in &mut cams {
            for t in &frames.stamps_ns {
                let (rgb, s) = cam.at(*t)?;
                if s != size {
                    bail!(
                        "{}: a camera image is {}x{}, the first one {}x{}; a video needs one size (pass --no-video)",
                        cam.name,
                        s.0,
                        s.1,
                        size.0,
                        size.1
                    );
                }
                stdin
                    .write_all(rgb)
                    .context("ffmpeg stopped reading its input")?;
                pixels.add(&cam.channels);
            }
        }
        Ok(())
    })();
    let out = child.wait_with_output().context("ffmpeg did not finish")?;
    written?;
    if !out.status.success() {
        bail!(
            "ffmpeg failed ({}): {}; pass --no-video to export without the camera",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok((size, pixels))
}

fn dir_bytes(dir: &Path) -> u64 {
    fs::read_dir(dir).map_or(0, |rd| {
        rd.flatten()
            .map(|e| match e.file_type() {
                Ok(t) if t.is_dir() => dir_bytes(&e.path()),
                _ => e.metadata().map_or(0, |m| m.len()),
            })
            .sum()
    })
}

fn partial_of(out: &Path) -> PathBuf {
    let mut p = out.as_os_str().to_owned();
    p.push(".partial");
    PathBuf::from(p)
}

/// Where the export may go: refuses an `out` that is a file, or a folder that is not empty
/// (unless `force`), and a leftover `out.partial` (unless `force`).
fn check_out(out: &Path, force: bool) -> Result<()> {
    if out.is_file() {
        bail!("{} is a file; give a folder for the dataset", out.display());
    }
    if out.is_dir()
        && !force
        && fs::read_dir(out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        bail!(
            "{} exists and is not empty; choose another folder, or pass --force (Python: force=True) to replace it",
            out.display()
        );
    }
    let partial = partial_of(out);
    if partial.exists() && !force {
        bail!(
            "{} is left from an export that did not finish; remove it, or pass --force",
            partial.display()
        );
    }
    Ok(())
}

/// Export `recordings` (MCAP files) as a LeRobotDataset v3.0 in `out`.
///
/// # Errors
/// No recording given, a file that cannot be read or is no MCAP recording, an episode
/// without states, recordings that do not go together (different rates without `fps`,
/// camera in some only), an `out` that exists and is not empty (without `force`), a
/// failed write or video encoding.
pub fn export(out: &Path, recordings: &[PathBuf], opts: &ExportOptions) -> Result<ExportSummary> {
    if recordings.is_empty() {
        bail!("no recording given; name one or more MCAP files written by --record or teach");
    }
    if opts.fps == Some(0) {
        bail!("--fps must be at least 1");
    }
    check_out(out, opts.force)?;
    let mut recs = Vec::new();
    for p in recordings {
        if !p.exists() {
            bail!(
                "{} does not exist; give a recording written by --record or teach",
                p.display()
            );
        }
        recs.push((p.display().to_string(), read_recording(p)?));
    }
    let fps = match opts.fps {
        Some(f) => f,
        None => {
            let rates: Vec<(String, u32)> = recs
                .iter()
                .filter_map(|(n, r)| own_rate(r).map(|f| (n.clone(), f)))
                .collect();
            if let Some((n0, f0)) = rates.first()
                && let Some((n1, f1)) = rates.iter().find(|(_, f)| f != f0)
            {
                bail!(
                    "the recordings have different rates ({n0}: {f0} Hz, {n1}: {f1} Hz); pass --fps to resample them all at one"
                );
            }
            rates.first().map_or(DEFAULT_FPS, |r| r.1)
        }
    };
    let mut notes = Vec::new();
    let with_images: Vec<bool> = recs.iter().map(|(_, r)| !r.images.is_empty()).collect();
    let mut video = opts.video && with_images.iter().any(|b| *b);
    if video && with_images.iter().any(|b| !b) {
        let has = recs
            .iter()
            .zip(&with_images)
            .find(|(_, b)| **b)
            .map(|(r, _)| r.0.clone());
        let hasnt = recs
            .iter()
            .zip(&with_images)
            .find(|(_, b)| !**b)
            .map(|(r, _)| r.0.clone());
        bail!(
            "the recordings do not go together: {} has camera images, {} has none; export them separately, or pass --no-video",
            has.unwrap_or_default(),
            hasnt.unwrap_or_default()
        );
    }
    // Without an encoder the camera goes into the data as image frames (LeRobot's `image`
    // dtype: each frame's encoded image, as recorded).
    let mut frames_as_images = false;
    if video && !have_ffmpeg() {
        video = false;
        frames_as_images = true;
        notes.push(format!(
            "ffmpeg is not on PATH (Debian: apt-get install ffmpeg): {IMAGE_KEY} is stored as image frames in the data file instead of an MP4"
        ));
    } else if !opts.video && with_images.iter().any(|b| *b) {
        notes.push(format!(
            "video skipped (--no-video): {IMAGE_KEY} is left out"
        ));
    }

    let mut episodes: Vec<(usize, Frames)> = Vec::new();
    for (i, (name, r)) in recs.iter().enumerate() {
        for f in resample(r, fps, name)? {
            episodes.push((i, f));
        }
    }
    let mut tasks: Vec<String> = Vec::new();
    let mut table = Table {
        state: Vec::new(),
        action: Vec::new(),
        timestamp: Vec::new(),
        frame_index: Vec::new(),
        episode_index: Vec::new(),
        task_index: Vec::new(),
    };
    let mut ranges = Vec::new();
    for (e, (_, f)) in episodes.iter().enumerate() {
        let ti = tasks.iter().position(|t| *t == f.task).unwrap_or_else(|| {
            tasks.push(f.task.clone());
            tasks.len() - 1
        });
        let from = table.state.len();
        for (k, _) in f.stamps_ns.iter().enumerate() {
            table.timestamp.push((k as f64 / f64::from(fps)) as f32);
            table.frame_index.push(k as i64);
            table.episode_index.push(e as i64);
            table.task_index.push(ti as i64);
        }
        table.state.extend_from_slice(&f.state);
        table.action.extend_from_slice(&f.action);
        ranges.push((from, table.state.len(), ti));
    }
    let frames = table.state.len();

    let partial = partial_of(out);
    if partial.exists() {
        fs::remove_dir_all(&partial)
            .with_context(|| format!("cannot remove {}", partial.display()))?;
    }
    let images = if frames_as_images {
        Some(image_frames(&episodes, &recs)?)
    } else {
        None
    };
    let written = (|| -> Result<Option<(u32, u32)>> {
        write_data(
            &partial.join("data/chunk-000/file-000.parquet"),
            &table,
            images.as_ref().map(|i| i.bytes.as_slice()),
        )?;
        write_tasks(&partial.join("meta/tasks.parquet"), &tasks)?;
        let camera = if video {
            let cams: Vec<(Camera<'_>, &Frames)> = episodes
                .iter()
                .map(|(i, f)| (Camera::new(&recs[*i].1, &recs[*i].0), f))
                .collect();
            Some(encode_video(
                &partial.join(format!("videos/{IMAGE_KEY}/chunk-000/file-000.mp4")),
                fps,
                &cams,
            )?)
        } else {
            None
        };
        let size = camera.as_ref().map(|c| c.0);
        let per_episode: Vec<Value> = ranges.iter().map(|r| stats(&table, r.0..r.1)).collect();
        write_episodes(
            &partial.join("meta/episodes/chunk-000/file-000.parquet"),
            &ranges,
            &per_episode,
            &tasks,
            fps,
            size.is_some(),
        )?;
        let mut stats = stats(&table, 0..frames);
        if let Some((_, px)) = &camera {
            stats[IMAGE_KEY] = px.json();
        }
        if let Some(i) = &images {
            stats[IMAGE_KEY] = i.pixels.json();
        }
        write_json(&partial.join("meta/stats.json"), &stats)?;
        let mut info = info(opts, fps, episodes.len(), frames, tasks.len(), size);
        if let Some(ImageFrames { size: (w, h), .. }) = &images {
            info["features"][IMAGE_KEY] = json!({
                "dtype": "image",
                "shape": [h, w, 3],
                "names": ["height", "width", "channels"],
            });
        }
        write_json(&partial.join("meta/info.json"), &info)?;
        Ok(size)
    })();
    let size = match written {
        Ok(s) => s,
        Err(e) => {
            let _ = fs::remove_dir_all(&partial);
            return Err(e);
        }
    };
    if out.exists() {
        fs::remove_dir_all(out).with_context(|| {
            format!(
                "cannot replace {}; the new dataset is in {}",
                out.display(),
                partial.display()
            )
        })?;
    }
    fs::rename(&partial, out).with_context(|| {
        format!(
            "cannot name the dataset {}; it is in {}",
            out.display(),
            partial.display()
        )
    })?;
    Ok(ExportSummary {
        out_dir: out.to_owned(),
        fps,
        episodes: episodes.len(),
        frames,
        tasks: tasks.len(),
        bytes: dir_bytes(out),
        video: size.map(|_| IMAGE_KEY.to_owned()),
        action_source: episodes
            .iter()
            .map(|(_, f)| if f.commanded { "commands" } else { "state" }.to_owned())
            .collect(),
        notes,
    })
}

fn write_json(path: &Path, v: &Value) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(v)?;
    fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// The camera as image frames: each frame's image bytes, their size and pixel statistics.
struct ImageFrames<'a> {
    bytes: Vec<&'a [u8]>,
    size: (u32, u32),
    pixels: PixelStats,
}

/// Every frame's camera image (the latest recorded at or before it, its bytes as
/// recorded), their size, and their pixel statistics.
fn image_frames<'a>(
    episodes: &[(usize, Frames)],
    recs: &'a [(String, Recorded)],
) -> Result<ImageFrames<'a>> {
    let mut out = Vec::new();
    let mut pixels = PixelStats::default();
    let mut size = None;
    for (i, f) in episodes {
        let (name, rec) = &recs[*i];
        let mut cam = Camera::new(rec, name);
        for t in &f.stamps_ns {
            let (_, s) = cam.at(*t)?;
            if *size.get_or_insert(s) != s {
                bail!(
                    "{name}: a camera image is {}x{}, the first one {}x{}; image frames need one size (pass --no-video)",
                    s.0,
                    s.1,
                    size.map_or(0, |z| z.0),
                    size.map_or(0, |z| z.1)
                );
            }
            pixels.add(&cam.channels);
            let k = cam.shown.unwrap_or(0);
            out.push(rec.images[k].data.as_slice());
        }
    }
    Ok(ImageFrames {
        bytes: out,
        size: size.unwrap_or((0, 0)),
        pixels,
    })
}

/// The image column as Hugging Face's `Image` feature stores it: `{bytes, path}`.
fn image_column(images: &[&[u8]]) -> (Field, ArrayRef) {
    let fields = vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ];
    let bytes: ArrayRef = Arc::new(BinaryArray::from_iter_values(images.iter().copied()));
    let paths: ArrayRef = Arc::new(StringArray::from(vec![None::<&str>; images.len()]));
    let array = StructArray::new(fields.clone().into(), vec![bytes, paths], None);
    (
        Field::new(IMAGE_KEY, DataType::Struct(fields.into()), true),
        Arc::new(array),
    )
}

fn write_data(path: &Path, t: &Table, images: Option<&[&[u8]]>) -> Result<()> {
    let n = t.state.len() as i64;
    let mut fields = vec![
        Field::new("observation.state", joints_type(), true),
        Field::new("action", joints_type(), true),
    ];
    let mut cols: Vec<ArrayRef> = vec![joints_array(&t.state)?, joints_array(&t.action)?];
    if let Some(images) = images {
        let (f, c) = image_column(images);
        fields.push(f);
        cols.push(c);
    }
    fields.extend([
        Field::new("timestamp", DataType::Float32, true),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("index", DataType::Int64, true),
        Field::new("task_index", DataType::Int64, true),
    ]);
    cols.extend([
        Arc::new(Float32Array::from(t.timestamp.clone())) as ArrayRef,
        Arc::new(Int64Array::from(t.frame_index.clone())),
        Arc::new(Int64Array::from(t.episode_index.clone())),
        Arc::new(Int64Array::from_iter_values(0..n)),
        Arc::new(Int64Array::from(t.task_index.clone())),
    ]);
    write_parquet(
        path,
        &RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)?,
    )
}

/// `meta/tasks.parquet` as pandas writes LeRobot's: the task text is the frame's index
/// (the `pandas` schema metadata says so), `task_index` its one column.
fn write_tasks(path: &Path, tasks: &[String]) -> Result<()> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "armkit", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("task", DataType::Utf8, true),
    ])
    .with_metadata(std::collections::HashMap::from([(
        "pandas".to_owned(),
        pandas.to_string(),
    )]));
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
        Arc::new(StringArray::from_iter_values(tasks)),
    ];
    write_parquet(path, &RecordBatch::try_new(Arc::new(schema), cols)?)
}

fn write_episodes(
    path: &Path,
    ranges: &[Span],
    per_episode: &[Value],
    tasks: &[String],
    fps: u32,
    video: bool,
) -> Result<()> {
    let i64s = |f: &dyn Fn(usize, &Span) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from_iter_values(
            ranges.iter().enumerate().map(|(e, r)| f(e, r)),
        ))
    };
    let mut task_lists = ListBuilder::new(StringBuilder::new());
    for (_, _, ti) in ranges {
        task_lists.values().append_value(&tasks[*ti]);
        task_lists.append(true);
    }
    let task_lists = task_lists.finish();
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", task_lists.data_type().clone(), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        Field::new("meta/episodes/chunk_index", DataType::Int64, true),
        Field::new("meta/episodes/file_index", DataType::Int64, true),
    ];
    let mut cols: Vec<ArrayRef> = vec![
        i64s(&|e, _| e as i64),
        Arc::new(task_lists),
        i64s(&|_, r| (r.1 - r.0) as i64),
        i64s(&|_, _| 0),
        i64s(&|_, _| 0),
        i64s(&|_, r| r.0 as i64),
        i64s(&|_, r| r.1 as i64),
        i64s(&|_, _| 0),
        i64s(&|_, _| 0),
    ];
    if video {
        let key = format!("videos/{IMAGE_KEY}");
        for what in ["chunk_index", "file_index"] {
            fields.push(Field::new(format!("{key}/{what}"), DataType::Int64, true));
            cols.push(i64s(&|_, _| 0));
        }
        // One video holds every episode, one after the other at `fps`.
        let secs = |i: usize| i as f64 / f64::from(fps);
        fields.push(Field::new(
            format!("{key}/from_timestamp"),
            DataType::Float64,
            true,
        ));
        cols.push(Arc::new(Float64Array::from_iter_values(
            ranges.iter().map(|r| secs(r.0)),
        )));
        fields.push(Field::new(
            format!("{key}/to_timestamp"),
            DataType::Float64,
            true,
        ));
        cols.push(Arc::new(Float64Array::from_iter_values(
            ranges.iter().map(|r| secs(r.1)),
        )));
    }
    let (f, c) = episode_stats_columns(per_episode)?;
    fields.extend(f);
    cols.extend(c);
    write_parquet(
        path,
        &RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)?,
    )
}

/// The statistics of the rows `r` of every numeric feature.
fn stats(t: &Table, r: std::ops::Range<usize>) -> Value {
    let joints = |rows: &[[f32; 4]]| -> Vec<Vec<f64>> {
        rows.iter()
            .map(|r| r.iter().map(|x| f64::from(*x)).collect())
            .collect()
    };
    let ints = |v: &[i64]| -> Vec<Vec<f64>> { v.iter().map(|x| vec![*x as f64]).collect() };
    let index: Vec<i64> = (r.start as i64..r.end as i64).collect();
    let mut o = BTreeMap::new();
    o.insert("observation.state", stats_of(&joints(&t.state[r.clone()])));
    o.insert("action", stats_of(&joints(&t.action[r.clone()])));
    o.insert(
        "timestamp",
        stats_of(
            &t.timestamp[r.clone()]
                .iter()
                .map(|x| vec![f64::from(*x)])
                .collect::<Vec<_>>(),
        ),
    );
    o.insert("frame_index", stats_of(&ints(&t.frame_index[r.clone()])));
    o.insert(
        "episode_index",
        stats_of(&ints(&t.episode_index[r.clone()])),
    );
    o.insert("index", stats_of(&ints(&index)));
    o.insert("task_index", stats_of(&ints(&t.task_index[r])));
    json!(o)
}

/// Per-episode statistics as LeRobot's episodes table holds them: one column
/// `stats/FEATURE/STAT` per feature and statistic, a list per episode.
fn episode_stats_columns(per_episode: &[Value]) -> Result<(Vec<Field>, Vec<ArrayRef>)> {
    use arrow_array::builder::{Float64Builder, Int64Builder};
    let mut fields = Vec::new();
    let mut cols: Vec<ArrayRef> = Vec::new();
    let Some(Value::Object(first)) = per_episode.first() else {
        return Ok((fields, cols));
    };
    for (feature, stats) in first {
        let Value::Object(stats) = stats else {
            continue;
        };
        for stat in stats.keys() {
            let name = format!("stats/{feature}/{stat}");
            let values = |e: &Value| -> Vec<Value> {
                e[feature.as_str()][stat.as_str()]
                    .as_array()
                    .cloned()
                    .unwrap_or_default()
            };
            if stat == "count" {
                let mut b = ListBuilder::new(Int64Builder::new());
                for e in per_episode {
                    for v in values(e) {
                        b.values().append_option(v.as_i64());
                    }
                    b.append(true);
                }
                let a = b.finish();
                fields.push(Field::new(name, a.data_type().clone(), true));
                cols.push(Arc::new(a));
            } else {
                let mut b = ListBuilder::new(Float64Builder::new());
                for e in per_episode {
                    for v in values(e) {
                        b.values().append_option(v.as_f64());
                    }
                    b.append(true);
                }
                let a = b.finish();
                fields.push(Field::new(name, a.data_type().clone(), true));
                cols.push(Arc::new(a));
            }
        }
    }
    Ok((fields, cols))
}

fn info(
    opts: &ExportOptions,
    fps: u32,
    episodes: usize,
    frames: usize,
    tasks: usize,
    video: Option<(u32, u32)>,
) -> Value {
    let names = crate::urdf::JOINTS;
    let mut features = serde_json::Map::new();
    features.insert(
        "observation.state".into(),
        feature("float32", &[4], Some(&names)),
    );
    features.insert("action".into(), feature("float32", &[4], Some(&names)));
    if let Some((w, h)) = video {
        features.insert(
            IMAGE_KEY.into(),
            json!({
                "dtype": "video",
                "shape": [h, w, 3],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.height": h,
                    "video.width": w,
                    "video.codec": "h264",
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false,
                    "video.fps": fps,
                    "video.channels": 3,
                    "has_audio": false
                }
            }),
        );
    }
    features.insert("timestamp".into(), feature("float32", &[1], None));
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(k.into(), feature("int64", &[1], None));
    }
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": opts.robot_type,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_SIZE_MB,
        "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
        "fps": fps,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": DATA_PATH,
        "video_path": video.map(|_| VIDEO_PATH),
        "features": features,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_between_samples_and_held_at_the_ends() {
        let s = [
            (100, Joints::new(0.0, 1.0, 2.0, 3.0)),
            (200, Joints::new(1.0, 1.0, 0.0, 3.0)),
        ];
        assert_eq!(interpolate(&s, 150), Joints::new(0.5, 1.0, 1.0, 3.0));
        assert_eq!(interpolate(&s, 50), s[0].1);
        assert_eq!(interpolate(&s, 900), s[1].1);
        assert_eq!(interpolate(&s, 200), s[1].1);
    }

    #[test]
    fn frames_span_the_episode_at_the_rate() {
        // 1 s at 50 fps: frames 0..=50, 20 ms apart, the last at the end.
        let t = frame_stamps(1_000, 1_000_001_000, 50);
        assert_eq!(t.len(), 51);
        assert_eq!(t[1] - t[0], 20_000_000);
        assert_eq!(*t.last().unwrap(), 1_000_001_000);
        // 30 fps: 33.3 ms rounded to the ns, never past the end.
        let t = frame_stamps(0, 100_000_000, 30);
        assert_eq!(t, vec![0, 33_333_333, 66_666_667, 100_000_000]);
    }

    #[test]
    fn a_taught_recording_s_episodes_take_the_state_as_action() {
        use crate::record::JointSample;
        use crate::record::read::Episode;
        // 10 ms states of a joint moving at 1 rad/s, two episodes, no commands.
        let rec = Recorded {
            task: "teach".into(),
            states: (0..=300_u64)
                .map(|i| {
                    let t = i as f64 * 0.01;
                    (
                        i * 10_000_000,
                        JointSample::still(Joints::new(t, -t, 0.5, 0.0)),
                    )
                })
                .collect(),
            episodes: vec![
                Episode {
                    index: 0,
                    task: "pick".into(),
                    start_ns: 0,
                    end_ns: 1_000_000_000,
                },
                Episode {
                    index: 1,
                    task: String::new(),
                    start_ns: 1_500_000_000,
                    end_ns: 3_000_000_000,
                },
            ],
            ..Recorded::default()
        };
        let eps = resample(&rec, 25, "r.mcap").unwrap();
        assert_eq!(eps.len(), 2);
        // 1 s and 1.5 s at 25 fps, both ends included.
        assert_eq!((eps[0].state.len(), eps[1].state.len()), (26, 38));
        assert_eq!(
            (eps[0].task.as_str(), eps[1].task.as_str()),
            ("pick", "demonstration")
        );
        for e in &eps {
            assert!(!e.commanded);
            assert_eq!(e.action, e.state);
        }
        // Frame 3 of the second episode is at 1.62 s (mid-way would interpolate).
        assert!((eps[1].state[3][0] - 1.62).abs() < 1e-6);
        assert!((eps[1].state[3][1] + 1.62).abs() < 1e-6);
        let none = Recorded {
            episodes: vec![Episode {
                index: 0,
                task: "x".into(),
                start_ns: 5_000_000_000,
                end_ns: 6_000_000_000,
            }],
            ..rec
        };
        let err = resample(&none, 25, "r.mcap").unwrap_err().to_string();
        assert!(
            err.contains("r.mcap") && err.contains("no joint states"),
            "{err}"
        );
    }

    #[test]
    fn stats_are_numpy_s() {
        let rows: Vec<Vec<f64>> = [1.0, 2.0, 3.0, 4.0].iter().map(|x| vec![*x]).collect();
        let s = stats_of(&rows);
        assert_eq!(s["mean"], json!([2.5]));
        // np.std([1, 2, 3, 4]) = sqrt(1.25); np.quantile(.., 0.5) = 2.5, 0.1 -> 1.3
        assert!((s["std"][0].as_f64().unwrap() - 1.25_f64.sqrt()).abs() < 1e-12);
        assert_eq!(s["q50"], json!([2.5]));
        assert!((s["q10"][0].as_f64().unwrap() - 1.3).abs() < 1e-12);
        assert_eq!(s["count"], json!([4]));
    }
}
