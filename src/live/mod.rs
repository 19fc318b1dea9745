//! Live views of a run: a web page served by arm-cli itself and a Foxglove WebSocket server,
//! both fed by the recorder's tap.
//!
//! The control loop hands each encoded message to a [`LiveTap`] (a bounded channel: when the
//! viewers fall behind, messages are dropped, the loop never waits). A hub thread takes them
//! off the channel, logs them unchanged on the Foxglove channels (same topics, schemas and
//! CDR bytes as the recording) and turns the ones the page shows into JSON events, which it
//! offers to each page's event stream (again bounded, again dropping for a slow page).
//!
//! Ports: the page on `ADDR` (default `127.0.0.1:8090`), the Foxglove WebSocket on the next
//! port (default 8091).

pub mod events;
pub mod foxglove;
pub mod http;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};

use arm_core::ArmModel;

pub use events::event_json;

/// Messages the tap holds for the hub before it drops (4 s of a 100 Hz run's 4 topics).
pub const TAP_CAPACITY: usize = 1600;
/// Events a page's stream holds before the hub drops for it.
pub const PAGE_CAPACITY: usize = 800;

/// One message as the recorder encoded it.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The topic.
    pub topic: &'static str,
    /// The ROS 2 type, e.g. `sensor_msgs/msg/JointState`.
    pub schema_name: &'static str,
    /// The `ros2msg` schema text.
    pub schema: fn() -> String,
    /// Header stamp = log time, ns since the epoch.
    pub stamp_ns: u64,
    /// When the control loop handed it over, ns since the epoch (for the page's latency).
    pub wall_ns: u64,
    /// The CDR bytes.
    pub data: Arc<[u8]>,
}

/// The control loop's end of the live views: [`LiveTap::send`] never blocks.
#[derive(Debug, Clone)]
pub struct LiveTap {
    tx: SyncSender<Frame>,
    dropped: Arc<AtomicU64>,
    pages: Option<Arc<Pages>>,
}

impl LiveTap {
    /// A tap and the hub's end of it.
    #[must_use]
    pub fn channel(capacity: usize) -> (Self, Receiver<Frame>) {
        let (tx, rx) = sync_channel(capacity);
        (
            LiveTap {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
                pages: None,
            },
            rx,
        )
    }

    /// Offer a frame; dropped (and counted) when the hub is behind or gone.
    pub fn send(&self, frame: Frame) {
        match self.tx.try_send(frame) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Frames dropped so far.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The pages this tap feeds (for their [`HandInbox`]), when served by [`Live`].
    #[must_use]
    pub fn pages(&self) -> Option<Arc<Pages>> {
        self.pages.clone()
    }
}

/// Where a page's hand goes: the tip positions a user drags the simulated arm's tip to in
/// the 3-D view (`POST /hand`). Closed, and every push refused, unless the run opens it
/// (`teach --hand page` on the simulated arm): nothing from a page moves an arm otherwise.
#[derive(Debug, Default)]
pub struct HandInbox {
    open: AtomicBool,
    latest: Mutex<Option<(u64, [f64; 3])>>,
    pushes: AtomicU64,
}

impl HandInbox {
    /// Whether pushes are taken.
    #[must_use]
    pub fn is_open(&self) -> bool {
        self.open.load(Ordering::SeqCst)
    }

    /// Take a pushed tip position (m, base frame).
    ///
    /// # Errors
    /// Closed, or a position that is not finite or further than 2 m from the base.
    pub fn push(&self, p: [f64; 3]) -> Result<(), &'static str> {
        if !self.is_open() {
            return Err(
                "this run takes no hand from the page; `arm-cli teach --hand page --live` on the simulated arm does",
            );
        }
        if p.iter().any(|x| !x.is_finite() || x.abs() > 2.0) {
            return Err("the tip position must be three finite numbers within 2 m, in m");
        }
        let n = self.pushes.fetch_add(1, Ordering::SeqCst) + 1;
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner) = Some((n, p));
        Ok(())
    }

    /// The last pushed position and its number (from 1), if any.
    #[must_use]
    pub fn latest(&self) -> Option<(u64, [f64; 3])> {
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// The pages' event streams: latched events (sent first to every new page) and one bounded
/// queue per page.
#[derive(Debug, Default)]
pub struct Pages {
    inner: Mutex<PagesInner>,
    hand: HandInbox,
}

#[derive(Debug, Default)]
struct PagesInner {
    /// In the order first latched (the page's `info` comes first).
    latched: Vec<(String, Arc<str>)>,
    clients: Vec<SyncSender<Arc<str>>>,
}

impl Pages {
    /// Keep `event` for pages that open later, under `key` (replacing the last one).
    pub fn latch(&self, key: &str, event: Arc<str>) {
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        match g.latched.iter_mut().find(|(k, _)| k == key) {
            Some(slot) => slot.1 = event,
            None => g.latched.push((key.to_owned(), event)),
        }
    }

    /// Offer `event` to every page; a page whose queue is full misses it, a closed page is
    /// forgotten.
    pub fn broadcast(&self, event: &Arc<str>) {
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        g.clients.retain(|c| {
            !matches!(
                c.try_send(event.clone()),
                Err(TrySendError::Disconnected(_))
            )
        });
    }

    /// A new page's stream: the latched events, then what is broadcast.
    #[must_use]
    pub fn subscribe(&self) -> Receiver<Arc<str>> {
        let (tx, rx) = sync_channel(PAGE_CAPACITY);
        let mut g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        for (_, e) in &g.latched {
            // The queue is new and larger than the latched set.
            let _ = tx.try_send(e.clone());
        }
        g.clients.push(tx);
        rx
    }

    /// The page's hand.
    #[must_use]
    pub fn hand(&self) -> &HandInbox {
        &self.hand
    }

    /// Open the page's hand: pushes are taken from now on, and pages are told (a latched
    /// `{"k": "hand", "open": true}` event) so that they offer the tip to drag.
    pub fn open_hand(&self) {
        self.hand.open.store(true, Ordering::SeqCst);
        let e: Arc<str> = Arc::from(r#"{"k":"hand","open":true}"#);
        self.latch("hand", e.clone());
        self.broadcast(&e);
    }

    /// Pages connected now.
    #[must_use]
    pub fn count(&self) -> usize {
        let g = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        g.clients.len()
    }
}

/// The running live views of one process.
#[derive(Debug)]
pub struct Live {
    tap: LiveTap,
    /// Where the page is served.
    pub page_addr: SocketAddr,
    /// Where the Foxglove WebSocket listens.
    pub foxglove_addr: SocketAddr,
}

impl Live {
    /// Serve the page on `addr` and Foxglove on the next port, for a run of `model`.
    ///
    /// # Errors
    /// The address does not parse or a port is taken.
    pub fn start(addr: &str, model: &ArmModel) -> anyhow::Result<Self> {
        let pages = Arc::new(Pages::default());
        let page_addr = http::serve(addr, http::Mode::Live, pages.clone())?;
        let fox_addr = SocketAddr::new(page_addr.ip(), page_addr.port().wrapping_add(1));
        let fox = foxglove::FoxgloveSink::start(fox_addr)?;
        pages.latch("info", events::info_event("live").into());
        let (mut tap, rx) = LiveTap::channel(TAP_CAPACITY);
        tap.pages = Some(pages.clone());
        let model = *model;
        std::thread::Builder::new()
            .name("live-hub".to_owned())
            .spawn(move || hub(&rx, &model, &pages, &fox))?;
        Ok(Live {
            tap,
            page_addr,
            foxglove_addr: fox_addr,
        })
    }

    /// The control loop's end.
    #[must_use]
    pub fn tap(&self) -> LiveTap {
        self.tap.clone()
    }
}

/// Topics a page needs on connecting, whatever came before.
fn latched(topic: &str) -> bool {
    topic == crate::record::topics::TF_STATIC || topic == crate::record::topics::ROBOT_DESCRIPTION
}

fn hub(rx: &Receiver<Frame>, model: &ArmModel, pages: &Pages, fox: &foxglove::FoxgloveSink) {
    while let Ok(frame) = rx.recv() {
        fox.log(&frame, latched(frame.topic));
        let Some(event) = event_json(
            model,
            frame.topic,
            frame.stamp_ns,
            Some(frame.wall_ns),
            &frame.data,
        ) else {
            continue;
        };
        let event: Arc<str> = event.into();
        if latched(frame.topic) {
            pages.latch(frame.topic, event.clone());
        }
        pages.broadcast(&event);
    }
}

/// The run's recorder: into `record` (when given) and to the live views on `live` (an
/// address, as `--live` takes it); None when neither is asked for.
///
/// # Errors
/// The file cannot be created; the live address is bad or taken.
pub fn recorder(
    record: Option<&std::path::Path>,
    replace: bool,
    live: Option<&str>,
    model: &arm_core::ArmModel,
    info: &crate::record::RunInfo,
    start_ns: u64,
) -> anyhow::Result<Option<crate::record::Recorder>> {
    let tap = match live {
        Some(addr) => {
            let live = Live::start(addr, model)?;
            eprintln!(
                "live: http://{}/ (page), ws://{} (Foxglove WebSocket)",
                live.page_addr, live.foxglove_addr
            );
            Some(live.tap())
        }
        None => None,
    };
    if record.is_none() && tap.is_none() {
        return Ok(None);
    }
    Ok(Some(crate::record::Recorder::open_run(
        record, replace, tap, model, info, start_ns,
    )?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Frame {
        Frame {
            topic: crate::record::topics::JOINT_STATES,
            schema_name: "sensor_msgs/msg/JointState",
            schema: String::new,
            stamp_ns: 1,
            wall_ns: 1,
            data: Arc::from(&[0u8][..]),
        }
    }

    #[test]
    fn the_hand_takes_nothing_until_opened_then_only_sound_positions() {
        let pages = Pages::default();
        assert!(pages.hand().push([0.1, 0.0, 0.1]).is_err());
        assert_eq!(pages.hand().latest(), None);
        let rx = pages.subscribe();
        pages.open_hand();
        assert_eq!(&*rx.try_recv().unwrap(), r#"{"k":"hand","open":true}"#);
        pages.hand().push([0.1, 0.0, 0.1]).unwrap();
        for bad in [
            [f64::NAN, 0.0, 0.0],
            [0.0, f64::INFINITY, 0.0],
            [0.0, 0.0, 3.0],
        ] {
            assert!(pages.hand().push(bad).is_err(), "{bad:?}");
        }
        pages.hand().push([0.12, 0.01, 0.1]).unwrap();
        assert_eq!(pages.hand().latest(), Some((2, [0.12, 0.01, 0.1])));
    }

    #[test]
    fn a_full_tap_drops_and_counts_instead_of_waiting() {
        let (tap, rx) = LiveTap::channel(2);
        for _ in 0..5 {
            tap.send(frame());
        }
        assert_eq!(tap.dropped(), 3);
        assert_eq!(rx.try_iter().count(), 2);
        drop(rx);
        tap.send(frame());
        assert_eq!(tap.dropped(), 4);
    }

    #[test]
    fn a_slow_page_misses_events_gets_the_latched_first_and_a_closed_one_is_forgotten() {
        let pages = Pages::default();
        pages.latch("info", Arc::from("i0"));
        pages.latch("/tf_static", Arc::from("s"));
        pages.latch("info", Arc::from("i1"));
        let rx = pages.subscribe();
        let gone = pages.subscribe();
        drop(gone);
        for k in 0..2 * PAGE_CAPACITY {
            pages.broadcast(&Arc::from(k.to_string()));
        }
        assert_eq!(pages.count(), 1);
        let got: Vec<Arc<str>> = rx.try_iter().collect();
        assert_eq!(got.len(), PAGE_CAPACITY);
        assert_eq!((&*got[0], &*got[1], &*got[2]), ("i1", "s", "0"));
    }
}
