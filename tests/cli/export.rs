//! `arm-cli export lerobot`: recordings of simulated runs exported as a LeRobotDataset
//! v3.0, its files read back with the `parquet` crate and checked against the MCAP files
//! read here on their own.

use std::path::{Path, PathBuf};

use arrow_array::{Array, FixedSizeListArray, Float32Array, Int64Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::app::tmp;
use crate::arm_cli;

/// `(stamp_ns, position)` of every message on `topic`, in stamp order.
fn joints_on(path: &Path, topic: &str) -> Vec<(u64, [f64; 4])> {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut v: Vec<(u64, [f64; 4])> = mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            let js: arm::record::msgs::JointState = cdr::deserialize(&m.data).expect("JointState");
            (
                m.log_time,
                [
                    js.position[0],
                    js.position[1],
                    js.position[2],
                    js.position[3],
                ],
            )
        })
        .collect();
    v.sort_by_key(|s| s.0);
    v
}

/// Linear interpolation of `s` at `t`, held at the ends (written here, not imported).
fn lerp(s: &[(u64, [f64; 4])], t: u64) -> [f64; 4] {
    let after = s.iter().position(|(u, _)| *u > t).unwrap_or(s.len());
    if after == 0 {
        return s[0].1;
    }
    if after == s.len() {
        return s[s.len() - 1].1;
    }
    let (t0, a) = s[after - 1];
    let (t1, b) = s[after];
    let w = (t - t0) as f64 / (t1 - t0) as f64;
    [0, 1, 2, 3].map(|j| a[j] + (b[j] - a[j]) * w)
}

fn read_parquet(path: &Path) -> RecordBatch {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut batches: Vec<RecordBatch> = ParquetRecordBatchReaderBuilder::try_new(f)
        .expect("parquet")
        .with_batch_size(1 << 24)
        .build()
        .expect("reader")
        .map(|b| b.expect("batch"))
        .collect();
    assert_eq!(batches.len(), 1, "{}", path.display());
    batches.remove(0)
}

fn i64s(b: &RecordBatch, name: &str) -> Vec<i64> {
    let c = b
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"));
    c.as_any()
        .downcast_ref::<Int64Array>()
        .expect(name)
        .values()
        .to_vec()
}

fn joints_col(b: &RecordBatch, name: &str) -> Vec<[f32; 4]> {
    let c = b
        .column_by_name(name)
        .unwrap_or_else(|| panic!("column {name}"));
    let l = c
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .expect("fixed-size list");
    assert_eq!(l.value_length(), 4, "{name}");
    let v = l
        .values()
        .as_any()
        .downcast_ref::<Float32Array>()
        .expect("float32")
        .values()
        .to_vec();
    v.chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
}

fn record(d: &Path, name: &str, args: &[&str]) -> PathBuf {
    let rec = d.join(name);
    let mut a = args.to_vec();
    a.extend(["--fast", "--record", rec.to_str().unwrap()]);
    let out = arm_cli(&a);
    assert!(
        out.status.success(),
        "{a:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    rec
}

#[test]
fn export_lerobot_writes_three_episodes_that_match_the_recordings() {
    let d = tmp("export-lerobot");
    let recs = [
        record(&d, "circle.mcap", &["circle"]),
        record(
            &d,
            "move1.mcap",
            &["move", "150", "0", "120", "--pitch", "0"],
        ),
        record(
            &d,
            "move2.mcap",
            &["move", "120", "60", "90", "--pitch", "0.3"],
        ),
    ];
    let out = d.join("ds");
    // 30 fps: frames fall between the 100 Hz samples, so interpolation shows.
    let fps = 30_u64;
    let mut args = vec![
        "export",
        "lerobot",
        out.to_str().unwrap(),
        "--fps",
        "30",
        "--json",
    ];
    args.extend(recs.iter().map(|r| r.to_str().unwrap()));
    let o = arm_cli(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert!(!d.join("ds.partial").exists());

    // Frames per episode: every 1/30 s from the first to the last measured state.
    let states: Vec<_> = recs.iter().map(|r| joints_on(r, "/joint_states")).collect();
    let commands: Vec<_> = recs
        .iter()
        .map(|r| joints_on(r, "/joint_commands"))
        .collect();
    let lengths: Vec<i64> = states
        .iter()
        .map(|s| ((s[s.len() - 1].0 - s[0].0) * fps / 1_000_000_000 + 1) as i64)
        .collect();
    let total: i64 = lengths.iter().sum();
    assert!(lengths.iter().all(|n| *n > 5), "{lengths:?}");
    assert_eq!(summary["frames"], total);
    assert_eq!(summary["episodes"], 3);

    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(info["fps"], 30);
    assert_eq!(info["total_episodes"], 3);
    assert_eq!(info["total_frames"], total);
    assert_eq!(info["total_tasks"], 2, "circle and move");
    assert_eq!(info["splits"]["train"], "0:3");
    assert_eq!(
        info["data_path"],
        "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    );
    for k in ["observation.state", "action"] {
        assert_eq!(info["features"][k]["dtype"], "float32");
        assert_eq!(info["features"][k]["shape"], serde_json::json!([4]));
        assert_eq!(
            info["features"][k]["names"],
            serde_json::json!(["joint1", "joint2", "joint3", "joint4"])
        );
    }
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        assert_eq!(info["features"][k]["dtype"], "int64", "{k}");
    }
    assert!(
        info["features"].get("observation.images.wrist").is_none(),
        "no camera recorded"
    );

    let data = read_parquet(&out.join("data/chunk-000/file-000.parquet"));
    assert_eq!(data.num_rows() as i64, total);
    assert_eq!(i64s(&data, "index"), (0..total).collect::<Vec<_>>());
    let ep = i64s(&data, "episode_index");
    let fi = i64s(&data, "frame_index");
    let ts = data
        .column_by_name("timestamp")
        .unwrap()
        .as_any()
        .downcast_ref::<Float32Array>()
        .expect("float32 timestamp")
        .values()
        .to_vec();
    let state = joints_col(&data, "observation.state");
    let action = joints_col(&data, "action");
    let mut row = 0_usize;
    for (e, n) in lengths.iter().enumerate() {
        let t0 = states[e][0].0;
        for k in 0..*n as usize {
            assert_eq!((ep[row], fi[row]), (e as i64, k as i64));
            assert!((f64::from(ts[row]) - k as f64 / 30.0).abs() < 1e-5);
            // Spot checks: first, last, and every 7th frame.
            if k == 0 || k + 1 == *n as usize || k % 7 == 0 {
                let t = t0 + k as u64 * 1_000_000_000 / fps;
                let want_s = lerp(&states[e], t);
                let want_a = lerp(&commands[e], t);
                for j in 0..4 {
                    assert!(
                        (f64::from(state[row][j]) - want_s[j]).abs() < 1e-6,
                        "ep {e} frame {k} joint {j}"
                    );
                    assert!(
                        (f64::from(action[row][j]) - want_a[j]).abs() < 1e-6,
                        "ep {e} frame {k} joint {j}"
                    );
                }
            }
            row += 1;
        }
        // The first frame is the first measured state.
        let first = row - *n as usize;
        assert_eq!(state[first], states[e][0].1.map(|x| x as f32));
    }

    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    assert_eq!(i64s(&eps, "episode_index"), vec![0, 1, 2]);
    assert_eq!(i64s(&eps, "length"), lengths);
    let from = i64s(&eps, "dataset_from_index");
    let to = i64s(&eps, "dataset_to_index");
    assert_eq!(from, vec![0, lengths[0], lengths[0] + lengths[1]]);
    assert_eq!(to, vec![lengths[0], lengths[0] + lengths[1], total]);
    assert_eq!(i64s(&eps, "data/chunk_index"), vec![0, 0, 0]);
    assert_eq!(i64s(&eps, "data/file_index"), vec![0, 0, 0]);
    // Each episode's own statistics, as LeRobot's episodes table holds them.
    let mins = eps
        .column_by_name("stats/observation.state/min")
        .expect("per-episode stats")
        .as_any()
        .downcast_ref::<arrow_array::ListArray>()
        .expect("a list per episode")
        .clone();
    for e in 0..3 {
        let got = mins.value(e);
        let got = got
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .unwrap();
        let rows = &state[from[e] as usize..to[e] as usize];
        for j in 0..4 {
            let want = rows.iter().map(|q| q[j]).fold(f32::INFINITY, f32::min);
            assert_eq!(got.value(j), f64::from(want), "episode {e} joint {j}");
        }
    }
    let tasks = read_parquet(&out.join("meta/tasks.parquet"));
    assert_eq!(tasks.num_rows(), 2);

    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap())
            .unwrap();
    for k in [
        "observation.state",
        "action",
        "timestamp",
        "frame_index",
        "index",
    ] {
        for s in ["min", "max", "mean", "std", "count"] {
            assert!(stats[k][s].is_array(), "stats {k} {s}");
        }
    }
    assert_eq!(stats["index"]["count"], serde_json::json!([total]));
    assert_eq!(
        stats["index"]["max"],
        serde_json::json!([(total - 1) as f64])
    );
    let j1_min = state.iter().map(|q| q[0]).fold(f32::INFINITY, f32::min);
    assert!(
        (stats["observation.state"]["min"][0].as_f64().unwrap() - f64::from(j1_min)).abs() < 1e-9
    );

    // The dataset is there: a second export is refused, --force replaces it.
    let o = arm_cli(&args);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not empty") && err.contains("--force"),
        "{err}"
    );
    let mut forced = args.clone();
    forced.push("--force");
    forced.retain(|a| *a != recs[2].to_str().unwrap());
    let o = arm_cli(&forced);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["total_episodes"], 2);
}

#[test]
fn export_lerobot_refuses_bad_input_and_leaves_no_dataset() {
    let d = tmp("export-lerobot-bad");
    let out = d.join("ds");
    let o = out.to_str().unwrap();
    let missing = d.join("nope.mcap");
    let text = d.join("notes.mcap");
    std::fs::write(&text, "not a recording").unwrap();
    for (file, says) in [
        (missing.to_str().unwrap(), "does not exist"),
        (text.to_str().unwrap(), "not an MCAP file"),
    ] {
        let r = arm_cli(&["export", "lerobot", o, file]);
        assert!(!r.status.success(), "{file}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(says) && err.contains(file), "{err}");
        assert!(!out.exists() && !d.join("ds.partial").exists());
    }
    let r = arm_cli(&["export", "lerobot", o, text.to_str().unwrap(), "--fps", "0"]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--fps"));
    // A recording with camera images and one without do not make one dataset with video.
    let probe = record(&d, "p.mcap", &["probe"]);
    let plain = record(&d, "c.mcap", &["move", "150", "0", "120", "--pitch", "0"]);
    let r = arm_cli(&[
        "export",
        "lerobot",
        o,
        probe.to_str().unwrap(),
        plain.to_str().unwrap(),
    ]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("do not go together") && err.contains("--no-video"),
        "{err}"
    );
    assert!(!out.exists() && !d.join("ds.partial").exists());
    // A folder with something in it is not replaced without --force.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let rec = record(&d, "m.mcap", &["move", "150", "0", "120", "--pitch", "0"]);
    let r = arm_cli(&["export", "lerobot", o, rec.to_str().unwrap()]);
    assert!(!r.status.success());
    assert!(out.join("keep.txt").exists());
}

/// `(stamp_ns, encoded image)` of every camera image, in stamp order.
fn camera_images(path: &Path) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("recording readable");
    let mut v: Vec<(u64, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == "/camera/image/compressed")
        .map(|m| {
            let im: arm::record::msgs::CompressedImage = cdr::deserialize(&m.data).expect("image");
            (m.log_time, im.data)
        })
        .collect();
    v.sort_by_key(|i| i.0);
    v
}

/// `(width, height)` of the first camera image of a recording, decoded here.
fn first_image_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("recording readable");
    let m = mcap::MessageStream::new(&bytes)
        .expect("MCAP")
        .map(|m| m.expect("message"))
        .find(|m| m.channel.topic == "/camera/image/compressed")
        .expect("a camera image");
    let im: arm::record::msgs::CompressedImage = cdr::deserialize(&m.data).expect("image");
    let img = image::load_from_memory(&im.data).expect("decodes");
    (img.width(), img.height())
}

#[test]
fn export_lerobot_writes_the_camera_as_video_or_as_image_frames() {
    let d = tmp("export-lerobot-video");
    let rec = record(&d, "probe.mcap", &["probe"]);
    let (w, h) = first_image_size(&rec);
    let out = d.join("ds");
    let args = [
        "export",
        "lerobot",
        out.to_str().unwrap(),
        rec.to_str().unwrap(),
        "--fps",
        "5",
        "--json",
    ];
    let have_ffmpeg = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if have_ffmpeg {
        let o = arm_cli(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap())
                .unwrap();
        let v = &info["features"]["observation.images.wrist"];
        assert_eq!(v["dtype"], "video");
        assert_eq!(v["shape"], serde_json::json!([h, w, 3]));
        assert_eq!(
            info["video_path"],
            "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
        );
        let mp4 = out.join("videos/observation.images.wrist/chunk-000/file-000.mp4");
        let head = std::fs::read(&mp4).expect("the video");
        assert_eq!(&head[4..8], b"ftyp", "an MP4 file");
        let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
        let to = eps
            .column_by_name("videos/observation.images.wrist/to_timestamp")
            .expect("video columns")
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()
            .expect("float64")
            .value(0);
        let n = info["total_frames"].as_f64().unwrap();
        assert!((to - n / 5.0).abs() < 1e-9, "{to} s for {n} frames");
        // The image statistics: each channel's mean over the frames (0..1), each frame
        // showing the latest image at or before its time, computed here on its own.
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap())
                .unwrap();
        let s = &stats["observation.images.wrist"];
        assert_eq!(s["count"], serde_json::json!([n as u64]));
        let images = camera_images(&rec);
        let t0 = joints_on(&rec, "/joint_states")[0].0;
        let mut sum = [0.0_f64; 3];
        let mut means: std::collections::HashMap<usize, [f64; 3]> = Default::default();
        for k in 0..n as u64 {
            let t = t0 + k * 200_000_000;
            let i = images.iter().rposition(|(s, _)| *s <= t).unwrap_or(0);
            let m = means.entry(i).or_insert_with(|| {
                let img = image::load_from_memory(&images[i].1).unwrap().to_rgb8();
                let mut c = [0.0; 3];
                for p in img.pixels() {
                    for j in 0..3 {
                        c[j] += f64::from(p[j]) / 255.0;
                    }
                }
                c.map(|x| x / f64::from(img.width() * img.height()))
            });
            for j in 0..3 {
                sum[j] += m[j];
            }
        }
        for j in 0..3 {
            let got = s["mean"][j][0][0].as_f64().unwrap();
            assert!((got - sum[j] / n).abs() < 1e-9, "channel {j}: {got}");
            let (lo, hi) = (
                s["min"][j][0][0].as_f64().unwrap(),
                s["max"][j][0][0].as_f64().unwrap(),
            );
            assert!(0.0 <= lo && lo < got && got < hi && hi <= 1.0);
        }
    }
    // Without ffmpeg on PATH the frames are image frames in the data file, each the
    // recording's latest image at the frame's time, byte for byte; the export says so.
    let empty = d.join("no-ffmpeg");
    std::fs::create_dir_all(&empty).unwrap();
    let out2 = d.join("ds2");
    let mut args2 = args;
    args2[2] = out2.to_str().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(args2)
        .env("PATH", &empty)
        .output()
        .expect("arm-cli runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("image frames") && err.contains("ffmpeg"),
        "{err}"
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out2.join("meta/info.json")).unwrap())
            .unwrap();
    let f = &info["features"]["observation.images.wrist"];
    assert_eq!(f["dtype"], "image", "{f}");
    assert_eq!(f["shape"], serde_json::json!([h, w, 3]));
    assert!(!out2.join("videos").exists());
    let data = read_parquet(&out2.join("data/chunk-000/file-000.parquet"));
    let col = data
        .column_by_name("observation.images.wrist")
        .expect("the image column");
    let col = col
        .as_any()
        .downcast_ref::<arrow_array::StructArray>()
        .expect("{bytes, path}");
    let bytes = col
        .column_by_name("bytes")
        .unwrap()
        .as_any()
        .downcast_ref::<arrow_array::BinaryArray>()
        .unwrap();
    let images = camera_images(&rec);
    let stamps = joints_on(&rec, "/joint_states");
    let ts: Vec<f32> = data
        .column_by_name("timestamp")
        .unwrap()
        .as_any()
        .downcast_ref::<arrow_array::Float32Array>()
        .unwrap()
        .values()
        .to_vec();
    assert_eq!(bytes.len(), ts.len());
    for k in [0, ts.len() / 2, ts.len() - 1] {
        let t = stamps[0].0 + (f64::from(ts[k]) * 1e9).round() as u64;
        let i = images.partition_point(|im| im.0 <= t).saturating_sub(1);
        assert_eq!(bytes.value(k), images[i].1.as_slice(), "frame {k}");
    }
}
