//! A recording read back: the joint states, the commands, the camera images and the
//! episodes of an MCAP file written by `--record` or `teach`, for `replay` and `export`.
//! The file is read through [`super::recover`]'s bounded reader, so a damaged file gives
//! what is sound in it and its damage named, never an abort.

use std::path::Path;

use anyhow::{Context, Result, bail};
use arm_core::Joints;
use serde::{Deserialize, Serialize};

use super::JointSample;
use super::msgs::{CompressedImage, JointState, StringMsg};
use super::topics;

/// One `/episode` message: an episode starts or ends.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeMark {
    /// `start` or `end`.
    pub event: String,
    /// The episode's number in the recording, from 0.
    pub index: usize,
    /// What the episode shows (LeRobot's task text).
    pub task: String,
}

/// One episode of a recording: a stamp range and its task text.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Episode {
    /// The episode's number in the recording, from 0.
    pub index: usize,
    /// What the episode shows.
    pub task: String,
    /// First stamp, ns since the epoch.
    pub start_ns: u64,
    /// Last stamp (inclusive), ns since the epoch.
    pub end_ns: u64,
}

/// A camera image of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedImage {
    /// Stamp, ns since the epoch.
    pub stamp_ns: u64,
    /// `jpeg` or `png`.
    pub format: String,
    /// The encoded image.
    pub data: Vec<u8>,
}

/// What a recording holds.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    /// The run's task (the metadata's `task`), e.g. `circle` or `teach`.
    pub task: String,
    /// The measured states, `(stamp_ns, sample)` in stamp order.
    pub states: Vec<(u64, JointSample)>,
    /// The commanded angles, `(stamp_ns, q)` in stamp order (none for a taught run).
    pub commands: Vec<(u64, Joints)>,
    /// The camera images in stamp order.
    pub images: Vec<RecordedImage>,
    /// The episodes: from the `/episode` marks, or the whole recording as one episode
    /// (task text: the run's task) when it has none.
    pub episodes: Vec<Episode>,
    /// What was damaged in the file (empty for a sound one).
    pub damage: Vec<String>,
}

impl Recorded {
    /// The measured states of episode `index`.
    ///
    /// # Errors
    /// No such episode (the count named).
    pub fn episode_states(&self, index: usize) -> Result<(&Episode, Vec<(u64, JointSample)>)> {
        let Some(e) = self.episodes.get(index) else {
            bail!(
                "the recording has {} episode(s), numbered from 0; there is no episode {index}",
                self.episodes.len()
            );
        };
        let s = self
            .states
            .iter()
            .filter(|(t, _)| (e.start_ns..=e.end_ns).contains(t))
            .copied()
            .collect();
        Ok((e, s))
    }
}

/// `samples` (sorted by stamp) linearly interpolated at `t` ns, held at the ends.
#[must_use]
pub fn interpolate(samples: &[(u64, Joints)], t: u64) -> Joints {
    let i = samples.partition_point(|(s, _)| *s <= t);
    match (
        i.checked_sub(1).and_then(|j| samples.get(j)),
        samples.get(i),
    ) {
        (Some((t0, q0)), Some((t1, q1))) => {
            let w = (t - t0) as f64 / (t1 - t0) as f64;
            q0 + (q1 - q0) * w
        }
        (Some((_, q)), None) | (None, Some((_, q))) => *q,
        (None, None) => Joints::zeros(),
    }
}

fn joints(v: &[f64], what: &str, stamp: u64) -> Result<Joints> {
    if v.len() < 4 || v[..4].iter().any(|x| !x.is_finite()) {
        bail!("a {what} message at {stamp} ns has no 4 finite joint values");
    }
    Ok(Joints::new(v[0], v[1], v[2], v[3]))
}

fn sample(m: &JointState, stamp: u64) -> Result<JointSample> {
    let position = joints(&m.position, "/joint_states", stamp)?;
    let opt = |v: &[f64]| joints(v, "/joint_states", stamp).unwrap_or_else(|_| Joints::zeros());
    Ok(JointSample {
        position,
        velocity: opt(&m.velocity),
        effort: opt(&m.effort),
    })
}

/// Read the recording at `path` (bounded in size, damage reported, not fatal).
///
/// # Errors
/// Not a readable MCAP file, a message that does not decode, no `/joint_states` at all,
/// episode marks that do not pair.
pub fn read_recording(path: &Path) -> Result<Recorded> {
    let bytes = crate::files::read_bytes(path, crate::files::MAX_RECORDING_BYTES)
        .with_context(|| format!("cannot read {}", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        bail!(
            "{} is not an MCAP file (it does not start with MCAP's magic bytes); give a file written by --record or teach",
            path.display()
        );
    }
    let (rec, sound) = super::recover::recover_stream(
        std::io::Cursor::new(&bytes[..]),
        std::io::Cursor::new(Vec::new()),
    )
    .with_context(|| format!("{} is not a readable MCAP file", path.display()))?;
    let sound = sound.into_inner();
    let mut out = Recorded {
        damage: rec.damage.iter().chain(&rec.damaged).cloned().collect(),
        ..Recorded::default()
    };
    if let Ok(Some(summary)) = mcap::Summary::read(&sound) {
        for i in &summary.metadata_indexes {
            if let Ok(m) = mcap::read::metadata(&sound, i)
                && let Some(t) = m.metadata.get("task")
            {
                out.task.clone_from(t);
            }
        }
    }
    let mut marks: Vec<(u64, EpisodeMark)> = Vec::new();
    let stream = mcap::MessageStream::new(&sound)
        .with_context(|| format!("{} is not an MCAP file", path.display()))?;
    for m in stream {
        let m = m.with_context(|| format!("{} is damaged", path.display()))?;
        let t = m.log_time;
        let bad = |what: &str| {
            format!(
                "{}: a {what} message at {t} ns does not decode",
                path.display()
            )
        };
        match m.channel.topic.as_str() {
            topics::JOINT_STATES => {
                let js: JointState =
                    cdr::deserialize(&m.data).with_context(|| bad("/joint_states"))?;
                out.states.push((t, sample(&js, t)?));
            }
            topics::JOINT_COMMANDS => {
                let js: JointState =
                    cdr::deserialize(&m.data).with_context(|| bad("/joint_commands"))?;
                out.commands
                    .push((t, joints(&js.position, "/joint_commands", t)?));
            }
            topics::IMAGE => {
                let im: CompressedImage =
                    cdr::deserialize(&m.data).with_context(|| bad("camera"))?;
                out.images.push(RecordedImage {
                    stamp_ns: t,
                    format: im.format,
                    data: im.data,
                });
            }
            topics::EPISODE => {
                let s: StringMsg = cdr::deserialize(&m.data).with_context(|| bad("/episode"))?;
                let mark: EpisodeMark =
                    serde_json::from_str(&s.data).with_context(|| bad("/episode"))?;
                marks.push((t, mark));
            }
            _ => {}
        }
    }
    if out.states.is_empty() {
        bail!(
            "{} has no /joint_states; record a run with --record or a demonstration with `arm-cli teach`",
            path.display()
        );
    }
    out.states.sort_by_key(|(t, _)| *t);
    out.commands.sort_by_key(|(t, _)| *t);
    out.images.sort_by_key(|i| i.stamp_ns);
    marks.sort_by_key(|(t, _)| *t);
    out.episodes = episodes(&marks, &out, path)?;
    Ok(out)
}

fn episodes(marks: &[(u64, EpisodeMark)], rec: &Recorded, path: &Path) -> Result<Vec<Episode>> {
    let first = rec.states.first().map_or(0, |s| s.0);
    let last = rec.states.last().map_or(0, |s| s.0);
    if marks.is_empty() {
        return Ok(vec![Episode {
            index: 0,
            task: rec.task.clone(),
            start_ns: first,
            end_ns: last,
        }]);
    }
    let mut eps: Vec<Episode> = Vec::new();
    let mut open: Option<(u64, &EpisodeMark)> = None;
    for (t, m) in marks {
        match (m.event.as_str(), open) {
            ("start", None) => open = Some((*t, m)),
            ("end", Some((s, om))) if om.index == m.index => {
                eps.push(Episode {
                    index: eps.len(),
                    task: om.task.clone(),
                    start_ns: s,
                    end_ns: *t,
                });
                open = None;
            }
            _ => bail!(
                "{}: the /episode marks do not pair (a '{}' of episode {} at {t} ns); the recording may be damaged",
                path.display(),
                m.event,
                m.index
            ),
        }
    }
    // A recording cut short (Ctrl-C, recovered) ends its open episode at its last state.
    if let Some((s, om)) = open {
        eps.push(Episode {
            index: eps.len(),
            task: om.task.clone(),
            start_ns: s,
            end_ns: last,
        });
    }
    Ok(eps)
}
