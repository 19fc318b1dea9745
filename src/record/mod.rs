//! Recording runs as MCAP files (ROS 2 profile, CDR messages), readable by Foxglove, the
//! rosbag2 tools, `rosbags` and the `mcap` Python package.
//!
//! Topics: `/robot_description` (std_msgs/String, the URDF, also an attachment
//! `robot_description.urdf`), `/tf_static` and `/tf` (tf2_msgs/TFMessage, the URDF tree),
//! `/joint_states` (sensor_msgs/JointState, measured, with effort),
//! `/joint_commands` (sensor_msgs/JointState, the goals sent, with the planned velocity and
//! effort),
//! `/tip_pose` (geometry_msgs/PoseStamped, the measured stylus tip in `base_link`),
//! `/camera/image/compressed` (sensor_msgs/CompressedImage) and `/camera/annotations`
//! (foxglove_msgs/ImageAnnotations). Log time = publish time = header stamp. Metadata
//! record `arm`: the model (TOML), calibration, task, command line and version.
//!
//! The file is flushed (chunk closed, bytes handed to the OS) every half second of wall
//! time and every half second of recorded time, so a killed run (`kill -9`) loses at most
//! half a second (SIGTERM and Ctrl-C end the run and close the file);
//! [`Recorder::finish`] writes the summary, and [`recover`] rewrites what a killed run left
//! as a complete file.
//!
//! A recorder may also feed the live views ([`crate::live`]): every message, encoded once,
//! goes to the file, to a [`LiveTap`] that never blocks, or both ([`Recorder::open`]).

pub mod msgs;
pub mod read;
pub mod recover;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use arm_core::{ArmModel, Joints, Pose};
use nalgebra::UnitQuaternion;

use crate::live::{Frame, LiveTap};
use crate::urdf;
use msgs::{
    CompressedImage, Header, ImageAnnotations, JointState, PoseMsg, PoseStamped, Quaternion,
    RosMessage, StringMsg, TfMessage, Time, Transform, TransformStamped, Vector3,
};

/// Topic names.
pub mod topics {
    /// The URDF.
    pub const ROBOT_DESCRIPTION: &str = "/robot_description";
    /// Fixed transforms.
    pub const TF_STATIC: &str = "/tf_static";
    /// Moving transforms.
    pub const TF: &str = "/tf";
    /// Measured joint states.
    pub const JOINT_STATES: &str = "/joint_states";
    /// Commanded joint states.
    pub const JOINT_COMMANDS: &str = "/joint_commands";
    /// Measured stylus tip pose.
    pub const TIP_POSE: &str = "/tip_pose";
    /// Camera images.
    pub const IMAGE: &str = "/camera/image/compressed";
    /// Detections drawn on the camera images.
    pub const ANNOTATIONS: &str = "/camera/annotations";
    /// The servos' health (temperature, voltage) as the health watch last read it, about
    /// once a second (diagnostic_msgs/DiagnosticArray).
    pub const SERVO_HEALTH: &str = "/servo_health";
    /// Episode marks of a taught recording (std_msgs/String, the JSON of
    /// [`crate::record::read::EpisodeMark`]).
    pub const EPISODE: &str = "/episode";
}

/// How far below a servo's Temperature Limit its status turns to a warning, deg C.
pub const HEALTH_WARN_BELOW_LIMIT_C: f64 = 10.0;

/// The health watch's last readings as a diagnostic_msgs/DiagnosticArray: one status per
/// joint that was read (`joint1`..), with `temperature_c`, `voltage_v` and
/// `temperature_limit_c`; ERROR for a reading that tripped the watch, WARN within
/// [`HEALTH_WARN_BELOW_LIMIT_C`] of the limit.
#[must_use]
pub fn health_message(
    stamp_ns: u64,
    readings: &[Option<arm_hw::health::ServoReading>; 4],
) -> msgs::DiagnosticArray {
    use msgs::{DiagnosticStatus, KeyValue};
    let kv = |key: &str, value: f64| KeyValue {
        key: key.to_owned(),
        value: format!("{value}"),
    };
    let status = readings
        .iter()
        .enumerate()
        .filter_map(|(j, r)| r.map(|r| (j, r)))
        .map(|(j, r)| {
            let level = if r.fault {
                DiagnosticStatus::ERROR
            } else if r.temperature_c >= r.temperature_limit_c - HEALTH_WARN_BELOW_LIMIT_C {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            };
            DiagnosticStatus {
                level,
                name: urdf::JOINTS[j].to_owned(),
                message: format!("{:.0} deg C, {:.1} V", r.temperature_c, r.voltage_v),
                hardware_id: format!("dynamixel ID {}", r.id),
                values: vec![
                    kv("temperature_c", r.temperature_c),
                    kv("voltage_v", r.voltage_v),
                    kv("temperature_limit_c", r.temperature_limit_c),
                ],
            }
        })
        .collect();
    msgs::DiagnosticArray {
        header: Header {
            stamp: Time::from_nanos(stamp_ns),
            frame_id: String::new(),
        },
        status,
    }
}

/// How often the file is flushed, in wall time and in recorded time.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(500);

/// A recording failure.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The file cannot be created.
    #[error("cannot create recording {path}: {source}; check the folder exists and is writable")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The run's recording would replace a file that is there.
    #[error(
        "{0} exists; choose another --record file, or pass --force (Python: overwrite=True) to replace it"
    )]
    Exists(PathBuf),
    /// A killed run's recording is still beside the file (never replaced: it may be all that is
    /// left of that run).
    #[error(
        "{partial} is left from a run that was killed while recording {path}: recover it (`arm-cli recover {partial} --out FIXED.mcap`) or remove it, then run again"
    )]
    Leftover {
        /// The file the run was asked to record.
        path: PathBuf,
        /// The half-written recording beside it.
        partial: PathBuf,
    },
    /// The finished recording could not be given its name.
    #[error("cannot name the recording {path}: {source}; the whole recording is kept as {partial}")]
    Publish {
        /// The file the run was asked to record.
        path: PathBuf,
        /// Where the finished recording is.
        partial: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing the MCAP failed (disk full, ...).
    #[error("cannot write recording {path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("cannot encode a {topic} message: {source}")]
    Encode {
        /// The topic.
        topic: &'static str,
        /// Why.
        source: cdr::Error,
    },
    /// The URDF could not be written.
    #[error("cannot write the URDF for /robot_description: {0}")]
    Urdf(String),
}

/// What the recording's metadata says about the run.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    /// The task, e.g. `circle`.
    pub task: String,
    /// The command line.
    pub command_line: String,
    /// The calibration (TOML) or a note that the default is used.
    pub calibration: String,
    /// `simulated` or the port.
    pub target: String,
    /// The task's settings as TOML (the same text reads back with `--task`).
    pub settings: String,
}

/// One joint-space sample: angles (rad), rates (rad/s), torques (N m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    /// Angles, rad.
    pub position: Joints,
    /// Rates, rad/s.
    pub velocity: Joints,
    /// Torques, N m.
    pub effort: Joints,
}

impl JointSample {
    /// The arm standing still at `position`: no rate, no torque.
    pub fn still(position: Joints) -> Self {
        Self {
            position,
            velocity: Joints::zeros(),
            effort: Joints::zeros(),
        }
    }
}

/// Counts of what was written.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordSummary {
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// First and last stamps, ns since the epoch.
    pub time_range_ns: (u64, u64),
}

/// Nanoseconds since the Unix epoch, now.
#[must_use]
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

fn quat(p: &Pose) -> Quaternion {
    let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn transform(p: &Pose) -> Transform {
    Transform {
        translation: vec3(&p.translation.vector),
        rotation: quat(p),
    }
}

/// The frames as one `tf2_msgs/TFMessage` stamped `stamp_ns`.
fn tf_message(frames: &[urdf::FrameLink], stamp_ns: u64) -> TfMessage {
    let stamp = Time::from_nanos(stamp_ns);
    let transforms = frames
        .iter()
        .map(|f| TransformStamped {
            header: Header {
                stamp,
                frame_id: f.parent.to_owned(),
            },
            child_frame_id: f.child.to_owned(),
            transform: transform(&f.transform),
        })
        .collect();
    TfMessage { transforms }
}

/// An open MCAP recording.
pub struct Recorder {
    /// The file; None when only the live views are fed.
    writer: Option<mcap::Writer<BufWriter<File>>>,
    live: Option<LiveTap>,
    path: PathBuf,
    model: ArmModel,
    channels: BTreeMap<&'static str, u16>,
    schemas: BTreeMap<&'static str, u16>,
    sequence: u32,
    last_flush: Instant,
    last_flush_stamp_ns: u64,
    summary: RecordSummary,
    /// The name the recording gets when it is finished (and whether a file there may be
    /// replaced); until then it is written under [`partial_path`].
    final_path: Option<(PathBuf, bool)>,
}

/// Where a run recording `path` is written until it is finished: `path` with `.partial`
/// added, in the same folder (so the rename at the end is atomic). A run that is killed
/// (power cut, `kill -9`) leaves its recording there, never a half file under `path`.
#[must_use]
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(".partial");
    path.with_file_name(name)
}

/// Check that a run may record into `path`: nothing is there unless `replace`, and no killed
/// run's recording ([`partial_path`]) is beside it.
///
/// # Errors
/// [`RecordError::Exists`], [`RecordError::Leftover`], or a folder at `path`.
pub fn check_run_path(path: &Path, replace: bool) -> Result<(), RecordError> {
    let partial = partial_path(path);
    if partial.symlink_metadata().is_ok() {
        return Err(RecordError::Leftover {
            path: path.to_owned(),
            partial,
        });
    }
    match path.symlink_metadata() {
        Ok(m) if m.is_dir() => Err(RecordError::Create {
            path: path.to_owned(),
            source: std::io::Error::other("it is a folder; name a file"),
        }),
        Ok(_) if !replace => Err(RecordError::Exists(path.to_owned())),
        _ => Ok(()),
    }
}

impl Recorder {
    /// Create `path`, write the metadata, the URDF (message and attachment) and `/tf_static`
    /// stamped `start_ns` (ns since the epoch).
    pub fn create(
        path: &Path,
        model: &ArmModel,
        info: &RunInfo,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        Self::open(Some(path), None, model, info, start_ns)
    }

    /// A run's recorder: writes [`partial_path`]`(path)` (a new file) when `path` is given and
    /// feeds `live` when given; [`Recorder::finish`] renames the finished recording to `path`.
    /// An existing `path` is refused unless `replace` ([`check_run_path`]).
    ///
    /// # Errors
    /// As [`check_run_path`] and [`Recorder::open`].
    pub fn open_run(
        path: Option<&Path>,
        replace: bool,
        live: Option<LiveTap>,
        model: &ArmModel,
        info: &RunInfo,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        let Some(path) = path else {
            return Self::open(None, live, model, info, start_ns);
        };
        check_run_path(path, replace)?;
        let partial = partial_path(path);
        let writer = Self::writer(&partial, true)?;
        let mut rec = Self::start(Some(writer), &partial, live, model, info, start_ns)?;
        rec.final_path = Some((path.to_owned(), replace));
        Ok(rec)
    }

    /// A recorder writing `path` (when given) and feeding `live` (when given): what
    /// [`Recorder::create`] writes, sent to both.
    pub fn open(
        path: Option<&Path>,
        live: Option<LiveTap>,
        model: &ArmModel,
        info: &RunInfo,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        let writer = match path {
            Some(p) => Some(Self::writer(p, false)?),
            None => None,
        };
        Self::start(
            writer,
            path.unwrap_or(Path::new("")),
            live,
            model,
            info,
            start_ns,
        )
    }

    fn start(
        writer: Option<mcap::Writer<BufWriter<File>>>,
        path: &Path,
        live: Option<LiveTap>,
        model: &ArmModel,
        info: &RunInfo,
        start_ns: u64,
    ) -> Result<Self, RecordError> {
        let mut rec = Recorder {
            writer,
            live,
            final_path: None,
            path: path.to_owned(),
            model: *model,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            sequence: 0,
            last_flush: Instant::now(),
            last_flush_stamp_ns: start_ns,
            summary: RecordSummary {
                messages: BTreeMap::new(),
                time_range_ns: (start_ns, start_ns),
            },
        };
        let urdf_text =
            urdf::urdf_string(model, "dtu_arm").map_err(|e| RecordError::Urdf(e.to_string()))?;
        let mut meta = BTreeMap::new();
        meta.insert("task".to_owned(), info.task.clone());
        meta.insert("command_line".to_owned(), info.command_line.clone());
        meta.insert("target".to_owned(), info.target.clone());
        meta.insert("version".to_owned(), env!("CARGO_PKG_VERSION").to_owned());
        meta.insert(
            "model_toml".to_owned(),
            crate::model_file::write_model(model, Some("recorded model")),
        );
        meta.insert("calibration".to_owned(), info.calibration.clone());
        meta.insert("settings_toml".to_owned(), info.settings.clone());
        if let Some(w) = rec.writer.as_mut() {
            let mcap_err = |source| RecordError::Mcap {
                path: rec.path.clone(),
                source,
            };
            w.write_metadata(&mcap::records::Metadata {
                name: "arm".to_owned(),
                metadata: meta,
            })
            .map_err(mcap_err)?;
            w.attach(&mcap::Attachment {
                log_time: start_ns,
                create_time: start_ns,
                name: "robot_description.urdf".to_owned(),
                media_type: "application/xml".to_owned(),
                data: std::borrow::Cow::Borrowed(urdf_text.as_bytes()),
            })
            .map_err(mcap_err)?;
        }
        rec.publish(
            topics::ROBOT_DESCRIPTION,
            start_ns,
            &StringMsg { data: urdf_text },
        )?;
        let tf = tf_message(&urdf::static_frames(model), start_ns);
        rec.publish(topics::TF_STATIC, start_ns, &tf)?;
        Ok(rec)
    }

    fn writer(path: &Path, new: bool) -> Result<mcap::Writer<BufWriter<File>>, RecordError> {
        let file = if new {
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
        } else {
            File::create(path)
        };
        let file = file.map_err(|source| RecordError::Create {
            path: path.to_owned(),
            source,
        })?;
        mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("arm-cli ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|source| RecordError::Mcap {
                path: path.to_owned(),
                source,
            })
    }

    fn channel<T: RosMessage>(
        writer: &mut mcap::Writer<BufWriter<File>>,
        path: &Path,
        channels: &mut BTreeMap<&'static str, u16>,
        schemas: &mut BTreeMap<&'static str, u16>,
        topic: &'static str,
    ) -> Result<u16, RecordError> {
        if let Some(id) = channels.get(topic) {
            return Ok(*id);
        }
        let schema_id = match schemas.get(T::NAME) {
            Some(id) => *id,
            None => {
                let id = writer
                    .add_schema(T::NAME, "ros2msg", T::schema().as_bytes())
                    .map_err(|source| RecordError::Mcap {
                        path: path.to_owned(),
                        source,
                    })?;
                schemas.insert(T::NAME, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        if topic == topics::TF_STATIC || topic == topics::ROBOT_DESCRIPTION {
            // rosbag2's QoS for latched topics, so late subscribers still get them on replay.
            meta.insert(
                "offered_qos_profiles".to_owned(),
                "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n".to_owned(),
            );
        }
        let id = writer
            .add_channel(schema_id, topic, "cdr", &meta)
            .map_err(|source| RecordError::Mcap {
                path: path.to_owned(),
                source,
            })?;
        channels.insert(topic, id);
        Ok(id)
    }

    /// Write one message on `topic` at `stamp_ns` (log time = publish time = the stamp).
    pub fn publish<T: RosMessage>(
        &mut self,
        topic: &'static str,
        stamp_ns: u64,
        msg: &T,
    ) -> Result<(), RecordError> {
        let data = msgs::encode(msg).map_err(|source| RecordError::Encode { topic, source })?;
        if let Some(writer) = self.writer.as_mut() {
            let channel_id = Self::channel::<T>(
                writer,
                &self.path,
                &mut self.channels,
                &mut self.schemas,
                topic,
            )?;
            self.sequence = self.sequence.wrapping_add(1);
            writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id,
                        sequence: self.sequence,
                        log_time: stamp_ns,
                        publish_time: stamp_ns,
                    },
                    &data,
                )
                .map_err(|source| RecordError::Mcap {
                    path: self.path.clone(),
                    source,
                })?;
        }
        if let Some(tap) = &self.live {
            tap.send(Frame {
                topic,
                schema_name: T::NAME,
                schema: T::schema,
                stamp_ns,
                wall_ns: now_ns(),
                data: data.into(),
            });
        }
        *self.summary.messages.entry(topic.to_owned()).or_insert(0) += 1;
        let (lo, hi) = &mut self.summary.time_range_ns;
        *lo = (*lo).min(stamp_ns);
        *hi = (*hi).max(stamp_ns);
        let recorded = Duration::from_nanos(stamp_ns.saturating_sub(self.last_flush_stamp_ns));
        if self.last_flush.elapsed() >= FLUSH_PERIOD || recorded >= FLUSH_PERIOD {
            self.last_flush_stamp_ns = stamp_ns;
            self.flush()?;
        }
        Ok(())
    }

    /// Close the current chunk and hand the bytes to the OS.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.last_flush = Instant::now();
        match self.writer.as_mut() {
            Some(w) => w.flush().map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            }),
            None => Ok(()),
        }
    }

    fn joint_state(stamp_ns: u64, s: &JointSample) -> JointState {
        JointState {
            header: Header {
                stamp: Time::from_nanos(stamp_ns),
                frame_id: String::new(),
            },
            name: urdf::JOINTS.iter().map(|s| (*s).to_owned()).collect(),
            position: s.position.as_slice().to_vec(),
            velocity: s.velocity.as_slice().to_vec(),
            effort: s.effort.as_slice().to_vec(),
        }
    }

    /// Record one control cycle: `/joint_commands`, `/joint_states`, `/tf` and `/tip_pose`
    /// (the last two from forward kinematics of the measured angles).
    pub fn record_cycle(
        &mut self,
        stamp_ns: u64,
        commanded: &JointSample,
        measured: &JointSample,
    ) -> Result<(), RecordError> {
        let js = Self::joint_state(stamp_ns, commanded);
        self.publish(topics::JOINT_COMMANDS, stamp_ns, &js)?;
        self.record_measured(stamp_ns, measured)
    }

    /// Record what the arm measured: `/joint_states`, `/tf` and `/tip_pose` (no command,
    /// for an arm someone else drives).
    pub fn record_measured(
        &mut self,
        stamp_ns: u64,
        measured: &JointSample,
    ) -> Result<(), RecordError> {
        let js = Self::joint_state(stamp_ns, measured);
        self.publish(topics::JOINT_STATES, stamp_ns, &js)?;
        let tf = tf_message(
            &urdf::joint_frames(&self.model, &measured.position),
            stamp_ns,
        );
        self.publish(topics::TF, stamp_ns, &tf)?;
        let tip = arm_core::forward(&self.model, &measured.position).stylus(&self.model);
        self.publish(
            topics::TIP_POSE,
            stamp_ns,
            &PoseStamped {
                header: Header {
                    stamp: Time::from_nanos(stamp_ns),
                    frame_id: urdf::BASE_LINK.to_owned(),
                },
                pose: PoseMsg {
                    position: vec3(&tip.translation.vector),
                    orientation: quat(&tip),
                },
            },
        )
    }

    /// Record the servos' health ([`health_message`]) on `/servo_health`; nothing when no
    /// servo was read yet.
    pub fn record_health(
        &mut self,
        stamp_ns: u64,
        readings: &[Option<arm_hw::health::ServoReading>; 4],
    ) -> Result<(), RecordError> {
        if readings.iter().all(Option::is_none) {
            return Ok(());
        }
        self.publish(
            topics::SERVO_HEALTH,
            stamp_ns,
            &health_message(stamp_ns, readings),
        )
    }

    /// Record a camera image (`format` "png" or "jpeg") seen from `camera_optical`.
    pub fn record_image(
        &mut self,
        stamp_ns: u64,
        format: &str,
        data: Vec<u8>,
    ) -> Result<(), RecordError> {
        self.publish(
            topics::IMAGE,
            stamp_ns,
            &CompressedImage {
                header: Header {
                    stamp: Time::from_nanos(stamp_ns),
                    frame_id: urdf::CAMERA_OPTICAL.to_owned(),
                },
                format: format.to_owned(),
                data,
            },
        )
    }

    /// Mark the start or the end of an episode (`/episode`).
    pub fn record_episode(
        &mut self,
        stamp_ns: u64,
        mark: &read::EpisodeMark,
    ) -> Result<(), RecordError> {
        let data = serde_json::to_string(mark).unwrap_or_default();
        self.publish(topics::EPISODE, stamp_ns, &StringMsg { data })
    }

    /// Record annotations of the image stamped `stamp_ns`.
    pub fn record_annotations(
        &mut self,
        stamp_ns: u64,
        annotations: &ImageAnnotations,
    ) -> Result<(), RecordError> {
        self.publish(topics::ANNOTATIONS, stamp_ns, annotations)
    }

    /// The file being written (empty when only the live views are fed).
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The live pages this recorder feeds, when it feeds any.
    #[must_use]
    pub fn live_pages(&self) -> Option<std::sync::Arc<crate::live::Pages>> {
        self.live.as_ref().and_then(LiveTap::pages)
    }

    /// Messages the live views missed because they were behind (0 without them).
    #[must_use]
    pub fn live_dropped(&self) -> u64 {
        self.live.as_ref().map_or(0, LiveTap::dropped)
    }

    /// Write the summary and close the file; a run's recording ([`Recorder::open_run`]) is
    /// then renamed from its [`partial_path`] to its name.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.close()?;
        Ok(self.summary.clone())
    }

    /// Finish the file (once) and give a run's recording its name.
    fn close(&mut self) -> Result<(), RecordError> {
        if let Some(mut w) = self.writer.take() {
            let mcap_err = |source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            };
            w.finish().map_err(mcap_err)?;
            let file = w
                .into_inner()
                .into_inner()
                .map_err(|e| mcap_err(e.into_error().into()))?;
            if let Some((path, replace)) = &self.final_path {
                let publish = |source| RecordError::Publish {
                    path: path.clone(),
                    partial: self.path.clone(),
                    source,
                };
                file.sync_all().map_err(publish)?;
                if !replace && path.symlink_metadata().is_ok() {
                    // Something took the name during the run: it is not replaced.
                    return Err(publish(std::io::Error::new(
                        std::io::ErrorKind::AlreadyExists,
                        "a file took that name during the run (pass --force to replace it)",
                    )));
                }
                std::fs::rename(&self.path, path).map_err(publish)?;
            }
        }
        Ok(())
    }
}

impl Drop for Recorder {
    /// A recorder dropped without [`Recorder::finish`] (a Python session never closed, an
    /// error unwinding) finishes its file and names it all the same, as the MCAP writer's
    /// own drop does.
    fn drop(&mut self) {
        let _ = self.close();
    }
}

/// A recording of the DTU arm standing still at `q`, one control cycle at each stamp,
/// still open (for tests).
#[cfg(test)]
pub(crate) fn still_recording(
    path: &Path,
    flush_ns: u64,
    stamps: impl IntoIterator<Item = u64>,
    q: Joints,
) -> Recorder {
    let model = ArmModel::dtu();
    let mut rec = Recorder::create(path, &model, &RunInfo::default(), flush_ns).unwrap();
    let s = JointSample::still(q);
    for k in stamps {
        rec.record_cycle(k, &s, &s).unwrap();
    }
    rec
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_reads_back() {
        let dir = std::env::temp_dir().join(format!("arm-record-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let q = Joints::new(0.1, 1.2, -0.3, 0.4);
        let rec = still_recording(&path, 1_000, (0..10).map(|k| 2_000 + k), q);
        let summary = rec.finish().unwrap();
        assert_eq!(summary.messages["/joint_states"], 10);
        let bytes = std::fs::read(&path).unwrap();
        let mut tips = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.log_time, m.publish_time);
            if m.channel.topic == topics::TIP_POSE {
                let p: PoseStamped = cdr::deserialize(&m.data).unwrap();
                let want = arm_core::forward(&ArmModel::dtu(), &q).stylus(&ArmModel::dtu());
                assert!((p.pose.position.x - want.translation.vector.x).abs() < 1e-15);
                let stamp = u64::try_from(p.header.stamp.sec).unwrap() * 1_000_000_000
                    + u64::from(p.header.stamp.nanosec);
                assert_eq!(stamp, m.log_time);
                tips += 1;
            }
        }
        assert_eq!(tips, 10);
        std::fs::remove_dir_all(&dir).ok();
    }
}
