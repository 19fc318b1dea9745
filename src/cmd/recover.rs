//! `arm-cli recover`: rewrite a recording whose writer was killed as a complete MCAP file.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::record::recover::{Recovery, recover};

/// The exit status of `arm-cli recover` when the recording was damaged beyond a killed
/// writer's unfinished end (records left out, or reading stopped at damage before the end):
/// what could be salvaged is written all the same, and scripts can tell.
pub const DAMAGED_EXIT: u8 = 3;

/// Arguments of `arm-cli recover`.
///
/// Exit status: 0 when everything was kept (a complete file, or a killed writer's file up to
/// its unfinished end); 3 when damage lost more (records left out, reading stopped early):
/// the salvage is written all the same; 1 when nothing was written.
#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The damaged recording (MCAP).
    #[arg(value_name = "FILE")]
    pub input: PathBuf,
    /// Where to write the recovered recording.
    #[arg(long, value_name = "FIXED.mcap")]
    pub out: PathBuf,
    /// Replace `--out` if it exists (never the recording itself).
    #[arg(long)]
    pub force: bool,
}

/// The summary printed after a recovery.
#[must_use]
pub fn summary_text(input: &str, output: &str, rec: &Recovery) -> String {
    let (lo, hi) = rec.time_range_ns;
    let mut text = format!(
        "{input} -> {output}: {} messages on {} topics over {:.2} s, {} metadata, {} attachments\n",
        rec.message_count(),
        rec.messages.len(),
        hi.saturating_sub(lo) as f64 / 1e9,
        rec.metadata,
        rec.attachments,
    );
    for (topic, n) in &rec.messages {
        text.push_str(&format!("  {topic:<28} {n:>8}\n"));
    }
    if rec.orphans > 0 {
        text.push_str(&format!(
            "  {} messages left out: their channel was never defined\n",
            rec.orphans
        ));
    }
    for why in &rec.damaged {
        text.push_str(&format!("  damaged: {why}\n"));
    }
    match (&rec.damage, rec.complete, rec.damaged.len()) {
        (Some(why), _, _) => text.push_str(&format!(
            "the recording was cut short after {} bytes ({why}); everything sound before the damage was kept\n",
            rec.bytes_read
        )),
        (None, true, 0) => {
            text.push_str("the recording was complete; it was rewritten as it was\n");
        }
        (None, _, n @ 1..) => text.push_str(&format!(
            "the recording is damaged: {n} damaged record(s) left out, everything else kept\n"
        )),
        (None, false, _) => {
            text.push_str("the recording had no footer; everything in it was kept\n");
        }
    }
    text
}

/// Run `arm-cli recover`; whether the recording had damage that lost more than a killed
/// writer's unfinished end ([`Recovery::lost_data`], exit status [`DAMAGED_EXIT`]).
///
/// # Errors
/// An input that cannot be read or is no MCAP, an output that cannot be written or exists.
pub fn run(args: &RecoverArgs) -> Result<bool> {
    let rec = recover(&args.input, &args.out, args.force)?;
    print!(
        "{}",
        summary_text(
            &args.input.display().to_string(),
            &args.out.display().to_string(),
            &rec
        )
    );
    if rec.lost_data() {
        eprintln!(
            "arm-cli: {} was damaged: what could be saved is in {}; exit status {DAMAGED_EXIT}",
            args.input.display(),
            args.out.display()
        );
    }
    Ok(rec.lost_data())
}
