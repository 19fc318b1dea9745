//! Rewriting what survives of a recording whose writer died (`kill -9`, a crash, a full
//! disk) as a complete MCAP file, with a summary and indexes, so that every reader opens it.
//!
//! The damaged file is read as a stream, record after record, up to the first record that
//! is cut short or damaged (usually the chunk being written when the writer died). Schemas,
//! channels, messages, metadata and attachments read before that point are written again;
//! the old file's indexes and summary, if any, are rebuilt by the writer.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// The largest record read (a chunk, compressed or not, or an attachment): 1 GiB.
pub const RECORD_LIMIT: usize = 1 << 30;

/// A recovery failure (reading stops quietly at damage; these are the failures before or
/// after that).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecoverError {
    /// The input cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The input does not start as an MCAP file.
    #[error("{0} is not an MCAP recording (it does not start with the MCAP magic and header)")]
    NotMcap(PathBuf),
    /// The output would overwrite the input.
    #[error("--out {0} is the recording itself; choose another file")]
    SameFile(PathBuf),
    /// The output cannot be created.
    #[error("cannot create {path}: {source}; check the folder exists and is writable")]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing the output failed.
    #[error("cannot write the recovered recording: {0}")]
    Write(#[from] mcap::McapError),
}

/// What was recovered.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Messages written per topic.
    pub messages: BTreeMap<String, u64>,
    /// First and last log times of the messages written, ns (0, 0 without messages).
    pub time_range_ns: (u64, u64),
    /// Metadata records written.
    pub metadata: usize,
    /// Attachments written.
    pub attachments: usize,
    /// Messages left out because their channel was never defined before them.
    pub orphans: u64,
    /// Bytes of the input read.
    pub bytes_read: u64,
    /// Whether the input ended with its footer and magic (a file that was closed properly).
    pub complete: bool,
    /// Why reading stopped early (the damage), when it did.
    pub damage: Option<String>,
}

impl Recovery {
    /// Messages written in all.
    #[must_use]
    pub fn message_count(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// Ids of the output's schemas and channels, by the input's ids.
#[derive(Default)]
struct Ids {
    schemas_in: BTreeMap<u16, (String, String, Vec<u8>)>,
    schemas_out: BTreeMap<u16, u16>,
    channels_in: BTreeMap<u16, mcap::records::Channel>,
    channels_out: BTreeMap<u16, (u16, String)>,
}

impl Ids {
    /// The output channel for input channel `id`, added (with its schema) on first use.
    fn channel<W: Write + Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        id: u16,
    ) -> Result<Option<(u16, String)>, mcap::McapError> {
        if let Some(out) = self.channels_out.get(&id) {
            return Ok(Some(out.clone()));
        }
        let Some(ch) = self.channels_in.get(&id) else {
            return Ok(None);
        };
        let schema_out = match ch.schema_id {
            0 => 0,
            s => match (self.schemas_out.get(&s), self.schemas_in.get(&s)) {
                (Some(out), _) => *out,
                (None, Some((name, encoding, data))) => {
                    let out = writer.add_schema(name, encoding, data)?;
                    self.schemas_out.insert(s, out);
                    out
                }
                (None, None) => return Ok(None),
            },
        };
        let out = writer.add_channel(schema_out, &ch.topic, &ch.message_encoding, &ch.metadata)?;
        let entry = (out, ch.topic.clone());
        self.channels_out.insert(id, entry.clone());
        Ok(Some(entry))
    }
}

/// Read `input` (an MCAP stream, possibly cut short) and write what it holds, up to the
/// first damage, to `output` as a complete MCAP file.
pub fn recover_stream<R: Read, W: Write + Seek>(
    mut input: R,
    output: W,
) -> Result<(Recovery, W), RecoverError> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(false)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut rec = Recovery::default();
    let mut ids = Ids::default();
    let mut writer: Option<mcap::Writer<W>> = None;
    let mut output = Some(output);
    let mut eof = false;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                if eof {
                    rec.damage = Some("the file ends inside a record".to_owned());
                    break;
                }
                let buf = reader.insert(need.min(1 << 20));
                let n = read_some(&mut input, buf).map_err(|source| RecoverError::Read {
                    path: PathBuf::from("the input"),
                    source,
                })?;
                reader.notify_read(n);
                rec.bytes_read += n as u64;
                eof = n == 0;
                continue;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => (opcode, data),
            Err(e) => {
                rec.damage = Some(e.to_string());
                break;
            }
        };
        let record = match mcap::parse_record(opcode, data) {
            Ok(r) => r,
            Err(e) => {
                rec.damage = Some(e.to_string());
                break;
            }
        };
        let Some(w) = writer.as_mut() else {
            // The first record must be the header.
            let (Record::Header(h), Some(out)) = (&record, output.take()) else {
                break;
            };
            writer = Some(
                mcap::WriteOptions::new()
                    .profile(h.profile.clone())
                    .library(concat!("arm-cli recover ", env!("CARGO_PKG_VERSION")))
                    .compression(Some(mcap::Compression::Zstd))
                    .create(out)?,
            );
            continue;
        };
        match record {
            Record::Schema { header, data } => {
                ids.schemas_in.entry(header.id).or_insert((
                    header.name,
                    header.encoding,
                    data.into_owned(),
                ));
            }
            Record::Channel(ch) => {
                ids.channels_in.entry(ch.id).or_insert(ch);
            }
            Record::Message { header, data } => match ids.channel(w, header.channel_id)? {
                Some((out, topic)) => {
                    let t = header.log_time;
                    w.write_to_known_channel(
                        &MessageHeader {
                            channel_id: out,
                            ..header
                        },
                        &data,
                    )?;
                    let (lo, hi) = &mut rec.time_range_ns;
                    if rec.messages.is_empty() {
                        (*lo, *hi) = (t, t);
                    } else {
                        (*lo, *hi) = ((*lo).min(t), (*hi).max(t));
                    }
                    *rec.messages.entry(topic).or_insert(0) += 1;
                }
                None => rec.orphans += 1,
            },
            Record::Metadata(m) => {
                w.write_metadata(&m)?;
                rec.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                w.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })?;
                rec.attachments += 1;
            }
            Record::Footer(_) => rec.complete = true,
            _ => {}
        }
    }
    let Some(mut w) = writer else {
        return Err(RecoverError::NotMcap(PathBuf::new()));
    };
    w.finish()?;
    Ok((rec, w.into_inner()))
}

fn read_some<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match input.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            r => return r,
        }
    }
}

/// Recover `input` into `output` (which must not be `input`).
pub fn recover(input: &Path, output: &Path) -> Result<Recovery, RecoverError> {
    let file = File::open(input).map_err(|source| RecoverError::Read {
        path: input.to_owned(),
        source,
    })?;
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize())
        && a == b
    {
        return Err(RecoverError::SameFile(output.to_owned()));
    }
    let out = File::create(output).map_err(|source| RecoverError::Create {
        path: output.to_owned(),
        source,
    })?;
    let result = recover_stream(std::io::BufReader::new(file), BufWriter::new(out));
    if result.is_err() {
        // Leave no half-written output behind.
        std::fs::remove_file(output).ok();
    }
    let (rec, out) = result.map_err(|e| match e {
        RecoverError::NotMcap(_) => RecoverError::NotMcap(input.to_owned()),
        RecoverError::Read { source, .. } => RecoverError::Read {
            path: input.to_owned(),
            source,
        },
        e => e,
    })?;
    out.into_inner()
        .map_err(|e| RecoverError::Create {
            path: output.to_owned(),
            source: e.into_error(),
        })?
        .sync_all()
        .map_err(|source| RecoverError::Create {
            path: output.to_owned(),
            source,
        })?;
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{still_recording, topics};
    use arm_core::Joints;
    use rand::{Rng, SeedableRng};

    const CYCLE_NS: u64 = 10_000_000;

    /// Record `cycles` control cycles at 100 Hz and die without closing the file, as
    /// `kill -9` does; the file's bytes and the last stamp the run had recorded.
    fn killed_recording(dir: &Path, cycles: u64) -> (Vec<u8>, u64) {
        let path = dir.join(format!("killed-{cycles}.mcap"));
        let q = Joints::new(0.1, 1.2, -0.3, 0.4);
        let rec = still_recording(&path, 0, (0..cycles).map(|k| k * CYCLE_NS), q);
        // No finish, no drop: what the process had handed to the OS is all there is.
        std::mem::forget(rec);
        (std::fs::read(&path).unwrap(), (cycles - 1) * CYCLE_NS)
    }

    fn recover_bytes(bytes: &[u8]) -> (Recovery, Vec<u8>) {
        let (rec, out) = recover_stream(bytes, std::io::Cursor::new(Vec::new())).expect("recovers");
        (rec, out.into_inner())
    }

    /// Stamps of `/joint_states` in a file read through its summary and indexes (as
    /// `make_reader(...).iter_messages()` and rosbags do).
    fn indexed_joint_states(bytes: &[u8]) -> Vec<u64> {
        let summary = mcap::Summary::read(bytes).unwrap().expect("has a summary");
        let mut stamps = Vec::new();
        for chunk in &summary.chunk_indexes {
            for m in summary.stream_chunk(bytes, chunk).unwrap() {
                let m = m.unwrap();
                if m.channel.topic == topics::JOINT_STATES {
                    stamps.push(m.log_time);
                }
            }
        }
        stamps
    }

    #[test]
    fn a_killed_fast_run_loses_at_most_half_a_second_after_recovery() {
        let dir = std::env::temp_dir().join(format!("arm-recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(17);
        for _ in 0..8 {
            let cycles = rng.random_range(2..900);
            let (bytes, last) = killed_recording(&dir, cycles);
            // Readers that need the summary find none in the killed file.
            assert!(mcap::Summary::read(&bytes).map_or(true, |s| s.is_none()));
            let (rec, fixed) = recover_bytes(&bytes);
            assert!(!rec.complete);
            let stamps = indexed_joint_states(&fixed);
            assert_eq!(
                stamps.len() as u64,
                rec.messages.get(topics::JOINT_STATES).copied().unwrap_or(0)
            );
            // The run's first messages are always flushed with the first full half second.
            let lost_ns = last - stamps.last().copied().unwrap_or(0);
            assert!(
                lost_ns <= FLUSH_NS,
                "{cycles} cycles: {:.3} s lost",
                lost_ns as f64 / 1e9
            );
            // Every stamp recovered is one the run wrote, in order, none twice.
            assert!(stamps.windows(2).all(|w| w[1] == w[0] + CYCLE_NS));
            assert_eq!(rec.metadata, 1);
            assert_eq!(rec.attachments, 1);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    const FLUSH_NS: u64 = 500_000_000;

    #[test]
    fn a_complete_recording_is_rewritten_whole_and_a_cut_one_up_to_the_cut() {
        let dir = std::env::temp_dir().join(format!("arm-recover-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("whole.mcap");
        let rec = still_recording(&path, 0, (0..300).map(|k| k * CYCLE_NS), Joints::zeros());
        let written = rec.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let (whole, fixed) = recover_bytes(&bytes);
        assert!(whole.complete && whole.damage.is_none());
        assert_eq!(whole.messages, written.messages);
        assert_eq!(indexed_joint_states(&fixed).len(), 300);
        // Cut anywhere: never an error past the header, never more than was there.
        let mut last = 0;
        for cut in (64..bytes.len()).step_by(997) {
            let (r, fixed) = recover_bytes(&bytes[..cut]);
            assert!(r.damage.is_some(), "cut at {cut}");
            let n = r.message_count();
            assert!(n >= last, "a longer prefix recovered fewer messages");
            last = n;
            assert_eq!(mcap::MessageStream::new(&fixed).unwrap().count() as u64, n);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn what_is_not_an_mcap_file_is_refused_and_leaves_no_output() {
        let dir = std::env::temp_dir().join(format!("arm-recover-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.mcap");
        std::fs::write(&bad, b"not an mcap file at all").unwrap();
        let out = dir.join("out.mcap");
        let e = recover(&bad, &out).unwrap_err();
        assert!(e.to_string().contains("is not an MCAP recording"), "{e}");
        assert!(!out.exists());
        let e = recover(&bad, &bad).unwrap_err();
        assert!(e.to_string().contains("is the recording itself"), "{e}");
        assert_eq!(std::fs::read(&bad).unwrap(), b"not an mcap file at all");
        let e = recover(&dir.join("missing.mcap"), &out).unwrap_err();
        assert!(e.to_string().contains("cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
