//! `--live [ADDR]` on the commands that move the arm, and `arm-cli view FILE.mcap`: the live
//! page (and the Foxglove WebSocket) of [`crate::live`].

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::{Context, Result, bail};
use arm_core::ArmModel;
use arm_hw::sim::ServoBus;
use clap::Args;

use crate::live::{self, Live, Pages, event_json, http};
use crate::record::{JointSample, Recorder, RunInfo, now_ns};

/// Where the page is served when `--live` has no address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8090";

/// `--live [ADDR]`.
#[derive(Args, Debug, Clone, Default)]
pub struct LiveArgs {
    /// Show the run live in a browser at http://ADDR/ (default 127.0.0.1:8090; 0.0.0.0:PORT
    /// for other machines), and to the Foxglove app at ws://HOST:PORT+1.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_ADDR)]
    pub live: Option<String>,
}

impl LiveArgs {
    /// Start the live views if asked for, printing where they are.
    ///
    /// # Errors
    /// The address is bad or taken.
    pub fn start(&self, model: &ArmModel) -> Result<Option<Live>> {
        let Some(addr) = &self.live else {
            return Ok(None);
        };
        let live = Live::start(addr, model)?;
        eprintln!(
            "live: {} (page), ws://{} (Foxglove WebSocket)",
            live::page_urls(live.page_addr).join(" or "),
            live.foxglove_addr
        );
        Ok(Some(live))
    }
}

/// As [`crate::live::recorder`], with the `--live` options.
///
/// # Errors
/// As [`crate::live::recorder`].
pub fn recorder(
    record: Option<&Path>,
    live: &LiveArgs,
    model: &ArmModel,
    info: &RunInfo,
    start_ns: u64,
) -> Result<Option<Recorder>> {
    live::recorder(record, false, live.live.as_deref(), model, info, start_ns)
}

/// For `sim serve --live`: a watcher of the simulated bus that shows what the servos measure
/// (at most every 10 ms of the bus's clock), or None without `--live`.
///
/// # Errors
/// The live address is bad or taken.
pub fn bus_watcher(live: &LiveArgs) -> Result<Option<impl FnMut(&ServoBus)>> {
    let model = ArmModel::dtu();
    let info = RunInfo {
        task: "sim serve".to_owned(),
        command_line: std::env::args().collect::<Vec<_>>().join(" "),
        calibration: "simulated bus".to_owned(),
        target: "simulated".to_owned(),
        settings: String::new(),
    };
    let Some(mut rec) = recorder(None, live, &model, &info, now_ns())? else {
        return Ok(None);
    };
    let mut last = f64::NEG_INFINITY;
    Ok(Some(move |bus: &ServoBus| {
        if bus.time() - last < 0.01 {
            return;
        }
        last = bus.time();
        if let Some(q) = bus.joint_angles() {
            let s = JointSample::still(q);
            // Without a file, recording can only fail to encode, which these messages do not.
            let _ = rec.record_measured(now_ns(), &s);
        }
    }))
}

/// Arguments of `arm-cli view`.
#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The recording (MCAP, as `--record` writes it).
    pub file: PathBuf,
    /// Serve the page on this address.
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_ADDR)]
    pub addr: String,
}

/// The model a recording was made with (its `arm` metadata), else the DTU arm.
fn recorded_model(bytes: &[u8]) -> ArmModel {
    let from_meta = || -> Option<ArmModel> {
        let summary = mcap::Summary::read(bytes).ok()??;
        summary.metadata_indexes.iter().find_map(|i| {
            let m = mcap::read::metadata(bytes, i).ok()?;
            let text = m.metadata.get("model_toml")?;
            crate::model_file::parse_model(text, "the recording").ok()
        })
    };
    from_meta().unwrap_or_else(ArmModel::dtu)
}

/// The page's events of a recording, as the JSON document `/recording` serves:
/// `{"start": ms, "end": ms, "events": [...]}`, events in stamp order.
///
/// # Errors
/// The file is not MCAP or has none of the topics the page shows.
pub fn recording_json(bytes: &[u8], file: &Path) -> Result<String> {
    if !bytes.starts_with(mcap::MAGIC) {
        bail!(
            "{} is not an MCAP file (it does not start with MCAP's magic bytes); give a file written by --record",
            file.display()
        );
    }
    // Read through `recover`, whose reader bounds every length and checks every chunk's
    // CRC before using it: a damaged file (one flipped bit) shows what is sound in it, and
    // its damage is named, instead of aborting on an allocation sized from a damaged length.
    let (rec, sound) = crate::record::recover::recover_stream(
        std::io::Cursor::new(bytes),
        std::io::Cursor::new(Vec::new()),
    )
    .with_context(|| format!("{} is not a readable MCAP file", file.display()))?;
    for why in rec.damage.iter().chain(&rec.damaged) {
        eprintln!("{}: damaged: {why}; showing the rest", file.display());
    }
    let bytes = &sound.into_inner()[..];
    let model = recorded_model(bytes);
    let stream = mcap::MessageStream::new(bytes)
        .with_context(|| format!("{} is not an MCAP file", file.display()))?;
    let mut events: Vec<(u64, String)> = Vec::new();
    for m in stream {
        let m = m.with_context(|| format!("{} is damaged", file.display()))?;
        if let Some(e) = event_json(&model, &m.channel.topic, m.log_time, None, &m.data) {
            events.push((m.log_time, e));
        }
    }
    if events.is_empty() {
        bail!(
            "{} has no /joint_states, /tf or camera messages this page can show; record one with --record",
            file.display()
        );
    }
    events.sort_by_key(|(t, _)| *t);
    let start = events.first().map_or(0, |e| e.0);
    let end = events.last().map_or(0, |e| e.0);
    let body: Vec<&str> = events.iter().map(|(_, e)| e.as_str()).collect();
    Ok(format!(
        "{{\"start\":{},\"end\":{},\"events\":[{}]}}",
        start as f64 / 1e6,
        end as f64 / 1e6,
        body.join(",")
    ))
}

/// Run `arm-cli view FILE.mcap`: serve the page playing the recording until Ctrl-C.
///
/// # Errors
/// The file cannot be read or shown; the address is bad or taken.
pub fn view(args: &ViewArgs) -> Result<()> {
    let bytes = crate::files::read_bytes(&args.file, crate::files::MAX_RECORDING_BYTES)
        .with_context(|| format!("cannot read {}", args.file.display()))?;
    let json = recording_json(&bytes, &args.file)?;
    let pages = Arc::new(Pages::default());
    pages.latch("info", live::events::info_event("replay").into());
    let addr = http::serve(&args.addr, http::Mode::Replay(Arc::new(json)), pages)?;
    println!("http://{addr}/");
    eprintln!(
        "playing {} at http://{addr}/; Ctrl-C stops",
        args.file.display()
    );
    // The process's one Ctrl-C handler (so that nothing lingers after Ctrl-C).
    let stop = crate::tasks::run_circle::interrupt_flag();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    Ok(())
}
