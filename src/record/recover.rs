//! Rewriting what survives of a recording whose writer died (`kill -9`, a crash, a full
//! disk) as a complete MCAP file, with a summary and indexes, so that every reader opens it.
//!
//! The damaged file is read as a stream, record after record, up to the first record that
//! is cut short or whose framing is damaged (usually the chunk being written when the writer
//! died). Schemas, channels, messages, metadata and attachments read before that point are
//! written again; the old file's indexes and summary, if any, are rebuilt by the writer. A
//! record whose framing holds but whose content is damaged (a chunk whose CRC fails, an
//! attachment whose CRC fails) is left out, named in [`Recovery::damaged`], and reading goes
//! on after it: damage is reported, never rewritten with fresh CRCs as if it were sound.
//!
//! [`recover`] writes to a new file beside the output and renames it into place only when
//! everything was written, so an existing file is never lost on a failure; it refuses to
//! replace an existing output without `force`, and refuses the input itself (by device and
//! inode, so a hard link or a symlink to the input is caught too).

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
    /// The output exists and `force` was not given.
    #[error("--out {0} exists; choose another file, or give --force to replace it")]
    Exists(PathBuf),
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
    /// Every damaged record left out while reading went on (a chunk whose CRC fails, ...).
    pub damaged: Vec<String>,
    /// Whether reading stopped because the file ends inside a record: the unfinished last
    /// chunk of a recording whose writer was killed, the one loss `recover` is for.
    pub truncated: bool,
}

impl Recovery {
    /// Messages written in all.
    #[must_use]
    pub fn message_count(&self) -> u64 {
        self.messages.values().sum()
    }

    /// Whether anything beyond the unfinished end of a killed recording was lost: a damaged
    /// record left out, messages whose channel was lost, or damaged framing that stopped
    /// the reading before the file's end (`arm-cli recover` then exits with
    /// [`crate::cmd::recover::DAMAGED_EXIT`]).
    #[must_use]
    pub fn lost_data(&self) -> bool {
        !self.damaged.is_empty() || self.orphans > 0 || (self.damage.is_some() && !self.truncated)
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

/// Read `input` (an MCAP stream, possibly cut short or damaged) and write what it holds, up
/// to the first damage to its framing, to `output` as a complete MCAP file; damaged records
/// whose framing holds are left out and listed in [`Recovery::damaged`].
///
/// The schemas and channels of the file's summary section, when its footer reads, are known
/// from the start: messages whose chunk of definitions was damaged are still kept.
pub fn recover_stream<R: Read + Seek, W: Write + Seek>(
    mut input: R,
    output: W,
) -> Result<(Recovery, W), RecoverError> {
    let mut ids = summary_ids(&mut input).unwrap_or_default();
    input
        .seek(std::io::SeekFrom::Start(0))
        .map_err(|source| RecoverError::Read {
            path: PathBuf::from("the input"),
            source,
        })?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(false)
            .with_emit_chunks(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut rec = Recovery::default();
    let mut writer: Option<mcap::Writer<W>> = None;
    let mut output = Some(output);
    let mut eof = false;
    let mut chunks = 0usize;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                if eof {
                    rec.damage = Some("the file ends inside a record".to_owned());
                    rec.truncated = true;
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
                // A killed writer's unfinished end: the file ends inside a record, or in the
                // chunk being written, whose length is still the writer's placeholder
                // (u64::MAX, written over when the chunk is closed).
                rec.truncated = matches!(e, mcap::McapError::UnexpectedEof if eof)
                    || matches!(
                        e,
                        mcap::McapError::RecordTooLarge {
                            opcode: 0x06,
                            len: u64::MAX
                        }
                    );
                rec.damage = Some(e.to_string());
                break;
            }
        };
        let record = match mcap::parse_record(opcode, data) {
            Ok(r) => r,
            Err(e) if writer.is_some() => {
                // The framing held (the record's length led to the next one): leave this
                // record out and read on.
                rec.damaged.push(format!(
                    "{} before byte {}: {e}; left out",
                    record_name(opcode),
                    rec.bytes_read
                ));
                continue;
            }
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
        if let Record::Chunk { header, .. } = record {
            chunks += 1;
            match chunk_records(data) {
                Ok(records) => {
                    for r in records {
                        write_record(w, &mut ids, &mut rec, r)?;
                    }
                }
                Err(e) => rec.damaged.push(format!(
                    "chunk {chunks} (log times {:.3} to {:.3} s): {e}; its messages were left out",
                    header.message_start_time as f64 / 1e9,
                    header.message_end_time as f64 / 1e9,
                )),
            }
        } else {
            write_record(w, &mut ids, &mut rec, record)?;
        }
    }
    let Some(mut w) = writer else {
        return Err(RecoverError::NotMcap(PathBuf::new()));
    };
    w.finish()?;
    Ok((rec, w.into_inner()))
}

/// The largest summary section read for its schemas and channels, bytes.
const SUMMARY_LIMIT: u64 = 64 << 20;

/// The schemas and channels of the summary section of `input`, found through its footer;
/// None when the footer or the summary does not read.
fn summary_ids<R: Read + Seek>(input: &mut R) -> Option<Ids> {
    use std::io::SeekFrom;
    // Footer: opcode, length (20), summary start, summary offset start, CRC; then the magic.
    const TAIL: u64 = 1 + 8 + 20 + 8;
    let len = input.seek(SeekFrom::End(0)).ok()?;
    if len < TAIL + 8 {
        return None;
    }
    input.seek(SeekFrom::Start(len - TAIL)).ok()?;
    let mut tail = [0u8; TAIL as usize];
    input.read_exact(&mut tail).ok()?;
    if tail[0] != mcap::records::op::FOOTER || &tail[29..] != mcap::MAGIC {
        return None;
    }
    let start = u64::from_le_bytes(tail[9..17].try_into().ok()?);
    if start == 0 || start >= len - TAIL || len - TAIL - start > SUMMARY_LIMIT {
        return None;
    }
    input.seek(SeekFrom::Start(start)).ok()?;
    let mut summary = Vec::new();
    input
        .take(len - TAIL - start)
        .read_to_end(&mut summary)
        .ok()?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(SUMMARY_LIMIT as usize),
    );
    let mut ids = Ids::default();
    let mut fed = 0;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(summary.len() - fed);
                reader.insert(n).copy_from_slice(&summary[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(Record::Schema { header, data }) => {
                        ids.schemas_in.entry(header.id).or_insert((
                            header.name,
                            header.encoding,
                            data.into_owned(),
                        ));
                    }
                    Ok(Record::Channel(ch)) => {
                        ids.channels_in.entry(ch.id).or_insert(ch);
                    }
                    _ => {}
                }
            }
            // What was read before the damage is kept.
            Err(_) => break,
        }
    }
    Some(ids)
}

fn record_name(opcode: u8) -> String {
    use mcap::records::op;
    match opcode {
        op::ATTACHMENT => "an attachment".to_owned(),
        op::METADATA => "a metadata record".to_owned(),
        op::MESSAGE => "a message".to_owned(),
        op::SCHEMA => "a schema".to_owned(),
        op::CHANNEL => "a channel".to_owned(),
        op::CHUNK => "a chunk".to_owned(),
        _ => format!("a record (opcode {opcode:#04x})"),
    }
}

/// Every record of the chunk whose record body is `body`, or why the chunk is damaged (its
/// CRC fails, it does not decompress, a length in it is over [`RECORD_LIMIT`]): the CRC is
/// checked before any record is read, so nothing of a damaged chunk is kept.
fn chunk_records(body: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT),
    );
    let mut framed = Vec::with_capacity(9 + body.len());
    framed.push(mcap::records::op::CHUNK);
    framed.extend_from_slice(&(body.len() as u64).to_le_bytes());
    framed.extend_from_slice(body);
    let mut fed = 0;
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(framed.len() - fed);
                reader.insert(n).copy_from_slice(&framed[fed..fed + n]);
                reader.notify_read(n);
                fed += n;
            }
            LinearReadEvent::Record { data, opcode } => records.push(
                mcap::parse_record(opcode, data)
                    .map_err(|e| e.to_string())?
                    .into_owned(),
            ),
        }
    }
    Ok(records)
}

/// Write one record read from the input (schemas and channels are kept until a message
/// uses them).
fn write_record<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    ids: &mut Ids,
    rec: &mut Recovery,
    record: Record<'_>,
) -> Result<(), RecoverError> {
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
    Ok(())
}

fn read_some<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match input.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            r => return r,
        }
    }
}

/// Recover `input` into `output`: never onto `input` (same device and inode), never over an
/// existing `output` unless `force`, and an existing `output` is untouched on a failure (the
/// recovery is written beside it and renamed into place at the end).
pub fn recover(input: &Path, output: &Path, force: bool) -> Result<Recovery, RecoverError> {
    use std::os::unix::fs::MetadataExt as _;
    let file = File::open(input).map_err(|source| RecoverError::Read {
        path: input.to_owned(),
        source,
    })?;
    let input_meta = file.metadata().map_err(|source| RecoverError::Read {
        path: input.to_owned(),
        source,
    })?;
    match std::fs::metadata(output) {
        Ok(m) if m.dev() == input_meta.dev() && m.ino() == input_meta.ino() => {
            return Err(RecoverError::SameFile(output.to_owned()));
        }
        Ok(_) if !force => return Err(RecoverError::Exists(output.to_owned())),
        _ => {}
    }
    let create = |source| RecoverError::Create {
        path: output.to_owned(),
        source,
    };
    let name = output
        .file_name()
        .ok_or_else(|| create(std::io::Error::other("it names no file")))?;
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(name);
    temp_name.push(format!(".recover-{}.tmp", std::process::id()));
    let temp = output.with_file_name(temp_name);
    let out = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&temp)
        .map_err(create)?;
    let result = recover_stream(std::io::BufReader::new(file), BufWriter::new(out))
        .map_err(|e| match e {
            RecoverError::NotMcap(_) => RecoverError::NotMcap(input.to_owned()),
            RecoverError::Read { source, .. } => RecoverError::Read {
                path: input.to_owned(),
                source,
            },
            e => e,
        })
        .and_then(|(rec, out)| {
            out.into_inner()
                .map_err(|e| create(e.into_error()))?
                .sync_all()
                .map_err(create)?;
            std::fs::rename(&temp, output).map_err(create)?;
            Ok(rec)
        });
    if result.is_err() {
        // Leave no half-written output behind; whatever was at `output` stays.
        std::fs::remove_file(&temp).ok();
    }
    result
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
        let (rec, out) = recover_stream(
            std::io::Cursor::new(bytes),
            std::io::Cursor::new(Vec::new()),
        )
        .expect("recovers");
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
        let e = recover(&bad, &out, false).unwrap_err();
        assert!(e.to_string().contains("is not an MCAP recording"), "{e}");
        assert!(!out.exists());
        let e = recover(&bad, &bad, true).unwrap_err();
        assert!(e.to_string().contains("is the recording itself"), "{e}");
        assert_eq!(std::fs::read(&bad).unwrap(), b"not an mcap file at all");
        let e = recover(&dir.join("missing.mcap"), &out, false).unwrap_err();
        assert!(e.to_string().contains("cannot read"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Every message of a file as (topic, log time, bytes), read without the summary.
    fn messages_of(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect()
    }

    #[test]
    fn a_damaged_chunk_is_reported_left_out_and_the_chunks_after_it_kept() {
        let dir = std::env::temp_dir().join(format!("arm-recover-crc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("whole.mcap");
        // Flushed every 0.5 s: a chunk per half second, 6 of them.
        let rec = still_recording(
            &path,
            FLUSH_NS,
            (0..300).map(|k| k * CYCLE_NS),
            Joints::zeros(),
        );
        rec.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let original = messages_of(&bytes);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(summary.chunk_indexes.len() >= 3);
        for (i, c) in summary.chunk_indexes.iter().enumerate() {
            for back in [
                1,
                c.compressed_size / 2,
                c.compressed_size.saturating_sub(8),
            ] {
                let at = (c.chunk_start_offset + c.chunk_length - back.max(1)) as usize;
                let mut b = bytes.clone();
                b[at] ^= 0x10;
                let (r, fixed) = recover_bytes(&b);
                assert!(r.damage.is_none(), "chunk {i}, byte {at}: {:?}", r.damage);
                assert_eq!(r.damaged.len(), 1, "chunk {i}, byte {at}: {:?}", r.damaged);
                assert!(
                    r.damaged[0].contains(&format!("chunk {}", i + 1)),
                    "{:?}",
                    r.damaged
                );
                // Nothing altered is written as sound; every other chunk is kept.
                let got = messages_of(&fixed);
                assert!(
                    got.iter().all(|m| original.contains(m)),
                    "chunk {i}, byte {at}"
                );
                assert!(got.len() < original.len());
                assert!(got.len() as u64 == r.message_count());
                let in_chunk = original
                    .iter()
                    .filter(|m| (c.message_start_time..=c.message_end_time).contains(&m.1))
                    .count();
                assert!(
                    got.len() + in_chunk >= original.len(),
                    "{} of {}, {in_chunk} in the chunk",
                    got.len(),
                    original.len()
                );
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_damaged_attachment_is_left_out_and_every_message_kept() {
        let dir = std::env::temp_dir().join(format!("arm-recover-att-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("whole.mcap");
        let rec = still_recording(
            &path,
            FLUSH_NS,
            (0..300).map(|k| k * CYCLE_NS),
            Joints::zeros(),
        );
        rec.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let original = messages_of(&bytes);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let a = &summary.attachment_indexes[0];
        let mut b = bytes.clone();
        b[(a.offset + a.length / 2) as usize] ^= 0x01;
        let (r, fixed) = recover_bytes(&b);
        assert_eq!(r.attachments, 0);
        assert!(
            r.damaged.len() == 1 && r.damaged[0].contains("attachment"),
            "{:?}",
            r.damaged
        );
        assert_eq!(messages_of(&fixed), original);
        std::fs::remove_dir_all(&dir).ok();
    }
}
