//! The Foxglove WebSocket server (the `foxglove` crate): the recording's topics with their
//! `ros2msg` schemas and CDR bytes, so the Foxglove app shows a live run as it shows the
//! file. `/tf_static` and `/robot_description` are latched: a client that subscribes late
//! gets the last one at once.

use std::collections::HashMap;
use std::io::Write as _;
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use anyhow::Context as _;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema};

use super::Frame;
use super::http;

/// The last message of each latched channel.
type Latched = Arc<Mutex<HashMap<ChannelId, (Arc<RawChannel>, Arc<[u8]>, u64)>>>;

struct Latch(Latched);

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let last = {
            let g = self.0.lock().unwrap_or_else(PoisonError::into_inner);
            g.get(&channel.id()).cloned()
        };
        if let Some((ch, data, stamp)) = last {
            ch.log_with_meta_to_sink(
                &data,
                PartialMetadata {
                    log_time: Some(stamp),
                },
                client.sink_id(),
            );
        }
    }
}

/// A running Foxglove WebSocket server and its channels.
pub struct FoxgloveSink {
    ctx: Arc<Context>,
    channels: Mutex<HashMap<&'static str, Arc<RawChannel>>>,
    latched: Latched,
    addr: SocketAddr,
    _server: foxglove::WebSocketServerHandle,
}

impl std::fmt::Debug for FoxgloveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FoxgloveSink").finish_non_exhaustive()
    }
}

impl FoxgloveSink {
    /// Listen on `addr`.
    ///
    /// # Errors
    /// The port is taken.
    pub fn start(addr: SocketAddr) -> anyhow::Result<Self> {
        let ctx = Context::new();
        let latched: Latched = Arc::default();
        let taken = || {
            format!(
                "cannot start the Foxglove WebSocket server on {addr}; is the port taken? choose another --live ADDR"
            )
        };
        // The foxglove crate has no cap on its clients: it listens on a loopback port of
        // its own, and `addr` is served by a relay that admits MAX_WS_CLIENTS at once.
        let public = TcpListener::bind(addr).with_context(taken)?;
        let server = foxglove::WebSocketServer::new()
            .name(concat!("arm-cli ", env!("CARGO_PKG_VERSION")))
            .context(&ctx)
            .bind("127.0.0.1", 0)
            .listener(Arc::new(Latch(latched.clone())))
            .start_blocking()
            .with_context(taken)?;
        let bound = public.local_addr()?;
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        std::thread::Builder::new()
            .name("live-ws".to_owned())
            .spawn(move || relay(&public, inner))?;
        Ok(FoxgloveSink {
            ctx,
            channels: Mutex::new(HashMap::new()),
            latched,
            addr: bound,
            _server: server,
        })
    }

    /// The address clients connect to (port 0 given to [`FoxgloveSink::start`]: the one
    /// picked).
    #[must_use]
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    fn channel(&self, frame: &Frame) -> Option<Arc<RawChannel>> {
        let mut g = self.channels.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(c) = g.get(frame.topic) {
            return Some(c.clone());
        }
        let schema = Schema::new(frame.schema_name, "ros2msg", (frame.schema)().into_bytes());
        let c = ChannelBuilder::new(frame.topic)
            .message_encoding("cdr")
            .schema(schema)
            .context(&self.ctx)
            .build_raw()
            .ok()?;
        g.insert(frame.topic, c.clone());
        Some(c)
    }

    /// Log a frame on its topic's channel (created on first use); keep it for late
    /// subscribers when `latch`.
    pub fn log(&self, frame: &Frame, latch: bool) {
        let Some(ch) = self.channel(frame) else {
            return;
        };
        ch.log_with_meta(
            &frame.data,
            PartialMetadata {
                log_time: Some(frame.stamp_ns),
            },
        );
        if latch {
            let mut g = self.latched.lock().unwrap_or_else(PoisonError::into_inner);
            g.insert(ch.id(), (ch.clone(), frame.data.clone(), frame.stamp_ns));
        }
    }
}

/// WebSocket clients served at once; more get 503 (each one costs the server a backlog).
pub const MAX_WS_CLIENTS: usize = 16;
/// A client that takes nothing for this long is dropped (it would hold its place forever).
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);

/// Accept clients on `public` and relay each to the server at `inner`, at most
/// [`MAX_WS_CLIENTS`] at once. A client takes a place only once its whole handshake has
/// come, within the page's head deadline: clients that trickle their handshake in
/// (slowloris) wait among at most `MAX_PENDING` others and are dropped at the deadline,
/// never holding a place.
fn relay(public: &TcpListener, inner: SocketAddr) {
    let open = Arc::new(AtomicUsize::new(0));
    let pending = Arc::new(AtomicUsize::new(0));
    for client in public.incoming().flatten() {
        if pending.fetch_add(1, Ordering::SeqCst) >= http::MAX_PENDING {
            pending.fetch_sub(1, Ordering::SeqCst);
            continue;
        }
        let (open, waiting) = (open.clone(), pending.clone());
        let spawned = std::thread::Builder::new()
            .name("live-ws-conn".to_owned())
            .spawn(move || {
                let head = http::read_raw_head(&client);
                waiting.fetch_sub(1, Ordering::SeqCst);
                let _ = match head {
                    Ok(http::RawHead::Whole(bytes, _)) => {
                        if open.fetch_add(1, Ordering::SeqCst) >= MAX_WS_CLIENTS {
                            open.fetch_sub(1, Ordering::SeqCst);
                            busy(client)
                        } else {
                            let r = relay_one(client, inner, &bytes);
                            open.fetch_sub(1, Ordering::SeqCst);
                            r
                        }
                    }
                    Ok(http::RawHead::TooLarge) => http::refuse(
                        client,
                        "431 Request Header Fields Too Large",
                        b"request head over 16 KB",
                    ),
                    Ok(http::RawHead::Late) => {
                        http::refuse(client, "408 Request Timeout", b"handshake too slow")
                    }
                    Ok(http::RawHead::Closed) | Err(_) => Ok(()),
                };
            });
        if spawned.is_err() {
            pending.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

fn busy(mut client: TcpStream) -> std::io::Result<()> {
    client.set_write_timeout(Some(Duration::from_secs(1)))?;
    client.write_all(
        b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: 31\r\nConnection: close\r\n\r\ntoo many Foxglove clients; later",
    )?;
    client.shutdown(Shutdown::Write)
}

/// Relay `client`, whose first bytes `head` (its handshake) were read already, to the server
/// at `inner`.
fn relay_one(client: TcpStream, inner: SocketAddr, head: &[u8]) -> std::io::Result<()> {
    let mut server = TcpStream::connect(inner)?;
    server.write_all(head)?;
    // The head's deadline is over: a client that sends nothing more is not dropped for it.
    client.set_read_timeout(None)?;
    client.set_nodelay(true)?;
    server.set_nodelay(true)?;
    client.set_write_timeout(Some(WRITE_TIMEOUT))?;
    let (mut from_client, mut to_server) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::Builder::new()
        .name("live-ws-up".to_owned())
        .spawn(move || {
            let _ = std::io::copy(&mut from_client, &mut to_server);
            let _ = to_server.shutdown(Shutdown::Write);
        })?;
    let (mut from_server, mut to_client) = (server, client);
    let _ = std::io::copy(&mut from_server, &mut to_client);
    let _ = to_client.shutdown(Shutdown::Both);
    let _ = from_server.shutdown(Shutdown::Both);
    let _ = up.join();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read as _;

    const HANDSHAKE: &[u8] = b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";

    fn first_line(s: &mut TcpStream) -> String {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut buf = [0u8; 64];
        let mut got = Vec::new();
        while !got.contains(&b'\n') {
            match s.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
        String::from_utf8_lossy(&got)
            .lines()
            .next()
            .unwrap_or("")
            .to_owned()
    }

    #[test]
    fn websocket_clients_are_capped_and_a_freed_place_is_taken_again() {
        let sink = FoxgloveSink::start(SocketAddr::from(([127, 0, 0, 1], 0))).unwrap();
        let addr = sink.local_addr();
        let mut clients: Vec<TcpStream> = (0..MAX_WS_CLIENTS)
            .map(|_| {
                let mut c = TcpStream::connect(addr).unwrap();
                c.write_all(HANDSHAKE).unwrap();
                assert!(first_line(&mut c).starts_with("HTTP/1.1 101"));
                c
            })
            .collect();
        let mut over = TcpStream::connect(addr).unwrap();
        over.write_all(HANDSHAKE).unwrap();
        let line = first_line(&mut over);
        assert!(line.starts_with("HTTP/1.1 503"), "{line}");
        drop(clients.pop());
        std::thread::sleep(Duration::from_millis(300));
        let mut again = TcpStream::connect(addr).unwrap();
        again.write_all(HANDSHAKE).unwrap();
        let line = first_line(&mut again);
        assert!(line.starts_with("HTTP/1.1 101"), "{line}");
    }
}
