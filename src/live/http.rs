//! The page's HTTP server: the page itself (every asset inside the binary), its event stream
//! (Server-Sent Events, which browsers reconnect by themselves) and, when playing a file, the
//! recording's events. One thread per connection, std only: a handful of viewers is the use.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use anyhow::Context;

use super::Pages;

const INDEX: &str = include_str!("web/index.html");
const APP_JS: &str = include_str!("web/app.js");

/// Connections served at once (past their request head); more get 503.
const MAX_CONNECTIONS: usize = 64;
/// Connections still sending their request head, at most; more are closed at once. Far
/// more than MAX_CONNECTIONS, so that clients that never finish their head (slowloris) do
/// not take the places of those that do.
pub(crate) const MAX_PENDING: usize = 512;
/// A request head larger than this gets 431.
const MAX_HEAD: usize = 16 * 1024;
/// The whole request head must arrive within this, however slowly it trickles in.
const HEAD_DEADLINE: Duration = Duration::from_secs(5);
/// The largest body of a `POST /hand`, bytes.
const MAX_HAND_BODY: usize = 512;
/// How often an idle event stream sends a comment (finds closed pages).
const KEEPALIVE: Duration = Duration::from_secs(2);
/// Events written in one go at most.
const BATCH: usize = 64;

/// What the server plays.
#[derive(Debug, Clone)]
pub enum Mode {
    /// A run, through the hub's event streams.
    Live,
    /// A recording: its events as one JSON document at `/recording`.
    Replay(Arc<String>),
}

/// Bind `addr` and serve in the background; returns the address bound (port 0 picks one).
///
/// # Errors
/// The address does not parse or cannot be bound.
pub fn serve(addr: &str, mode: Mode, pages: Arc<Pages>) -> anyhow::Result<SocketAddr> {
    let sock = addr
        .to_socket_addrs()
        .with_context(|| format!("address {addr}: give HOST:PORT, e.g. 127.0.0.1:8090"))?
        .next()
        .with_context(|| format!("address {addr}: the host has no address"))?;
    let listener = TcpListener::bind(sock).with_context(|| {
        format!("cannot serve the live page on {sock}; is the port taken? choose another address")
    })?;
    let bound = listener.local_addr()?;
    let open = Arc::new(AtomicUsize::new(0));
    let pending = Arc::new(AtomicUsize::new(0));
    std::thread::Builder::new()
        .name("live-http".to_owned())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                if pending.fetch_add(1, Ordering::SeqCst) >= MAX_PENDING {
                    pending.fetch_sub(1, Ordering::SeqCst);
                    continue;
                }
                let (mode, pages, open, done) =
                    (mode.clone(), pages.clone(), open.clone(), pending.clone());
                let spawned = std::thread::Builder::new()
                    .name("live-conn".to_owned())
                    .spawn(move || {
                        let head = read_head(&stream);
                        done.fetch_sub(1, Ordering::SeqCst);
                        let _ = match head {
                            Ok(Head::Hand(body)) => hand(stream, &body, &pages),
                            Ok(Head::Get(path)) => {
                                let n = open.fetch_add(1, Ordering::SeqCst);
                                let r = if n >= MAX_CONNECTIONS {
                                    respond(
                                        stream,
                                        "503 Service Unavailable",
                                        "text/plain",
                                        b"busy",
                                    )
                                } else {
                                    handle(stream, &path, &mode, &pages)
                                };
                                open.fetch_sub(1, Ordering::SeqCst);
                                r
                            }
                            Ok(Head::NotGet) => {
                                respond(stream, "405 Method Not Allowed", "text/plain", b"GET only")
                            }
                            Ok(Head::TooLarge) => refuse(
                                stream,
                                "431 Request Header Fields Too Large",
                                b"request head over 16 KB",
                            ),
                            Ok(Head::Late) => {
                                refuse(stream, "408 Request Timeout", b"request head too slow")
                            }
                            Ok(Head::Closed) | Err(_) => Ok(()),
                        };
                    });
                if spawned.is_err() {
                    pending.fetch_sub(1, Ordering::SeqCst);
                }
            }
        })?;
    Ok(bound)
}

/// What a connection's request head was.
enum Head {
    /// A `GET` of this path (query cut off).
    Get(String),
    /// A `POST /hand` with the `X-Arm-Hand` header (a header no cross-site form can send,
    /// so another site's page cannot push), and its body (at most [`MAX_HAND_BODY`]).
    Hand(Vec<u8>),
    /// Another method.
    NotGet,
    /// Over [`MAX_HEAD`] bytes.
    TooLarge,
    /// Not complete within [`HEAD_DEADLINE`].
    Late,
    /// The client went away first.
    Closed,
}

/// A request head as read off the wire, before it is parsed.
pub(crate) enum RawHead {
    /// Every byte read (the head and whatever came after it in the same reads), and where
    /// the head ends.
    Whole(Vec<u8>, usize),
    /// Over [`MAX_HEAD`] bytes.
    TooLarge,
    /// Not complete within [`HEAD_DEADLINE`].
    Late,
    /// The client went away first.
    Closed,
}

/// Read a request head, at most [`MAX_HEAD`] bytes within [`HEAD_DEADLINE`] in all (a
/// deadline on the whole head, however slowly it trickles in, not on each byte).
pub(crate) fn read_raw_head(stream: &TcpStream) -> std::io::Result<RawHead> {
    let deadline = Instant::now() + HEAD_DEADLINE;
    let mut head = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        let end = head
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .map(|k| k + 4)
            .or_else(|| head.windows(2).position(|w| w == b"\n\n").map(|k| k + 2));
        if let Some(end) = end {
            return Ok(RawHead::Whole(head, end));
        }
        if head.len() > MAX_HEAD {
            return Ok(RawHead::TooLarge);
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(RawHead::Late);
        }
        stream.set_read_timeout(Some(left))?;
        match (&*stream).read(&mut chunk) {
            Ok(0) => return Ok(RawHead::Closed),
            Ok(n) => head.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                return Ok(RawHead::Late);
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

/// Read and parse a request head ([`read_raw_head`]).
fn read_head(stream: &TcpStream) -> std::io::Result<Head> {
    Ok(match read_raw_head(stream)? {
        RawHead::Whole(head, end) => {
            let first = String::from_utf8_lossy(&head[..end]);
            let first = first.lines().next().unwrap_or("");
            let mut parts = first.split_whitespace();
            match (parts.next(), parts.next()) {
                (Some("GET"), Some(path)) => {
                    Head::Get(path.split('?').next().unwrap_or("/").to_owned())
                }
                (Some("POST"), Some("/hand")) => hand_body(stream, &head, end)?,
                _ => Head::NotGet,
            }
        }
        RawHead::TooLarge => Head::TooLarge,
        RawHead::Late => Head::Late,
        RawHead::Closed => Head::Closed,
    })
}

/// The body of a `POST /hand` whose head is `head[..end]`: `Content-Length` bytes (at most
/// [`MAX_HAND_BODY`]), some already read after the head; the `X-Arm-Hand` header required.
fn hand_body(stream: &TcpStream, head: &[u8], end: usize) -> std::io::Result<Head> {
    let text = String::from_utf8_lossy(&head[..end]).to_ascii_lowercase();
    let header = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name).map(|v| v.trim().to_owned()))
    };
    if header("x-arm-hand:").is_none() {
        return Ok(Head::NotGet);
    }
    let Some(len) = header("content-length:").and_then(|v| v.parse::<usize>().ok()) else {
        return Ok(Head::TooLarge);
    };
    if len > MAX_HAND_BODY {
        return Ok(Head::TooLarge);
    }
    let mut body = head[end..].to_vec();
    let deadline = Instant::now() + HEAD_DEADLINE;
    let mut chunk = [0u8; 512];
    while body.len() < len {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(Head::Late);
        }
        stream.set_read_timeout(Some(left))?;
        match (&*stream).read(&mut chunk) {
            Ok(0) => return Ok(Head::Closed),
            Ok(n) => body.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                return Ok(Head::Late);
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    body.truncate(len);
    Ok(Head::Hand(body))
}

/// Answer a `POST /hand`: `{"x": m, "y": m, "z": m}` into the pages' [`super::HandInbox`].
fn hand(stream: TcpStream, body: &[u8], pages: &Pages) -> std::io::Result<()> {
    #[derive(serde::Deserialize)]
    struct Push {
        x: f64,
        y: f64,
        z: f64,
    }
    match serde_json::from_slice::<Push>(body) {
        Err(_) => respond(
            stream,
            "400 Bad Request",
            "text/plain",
            b"give {\"x\": m, \"y\": m, \"z\": m}, the tip position in the base frame",
        ),
        Ok(p) => match pages.hand().push([p.x, p.y, p.z]) {
            Ok(()) => respond(stream, "204 No Content", "text/plain", b""),
            Err(why) if pages.hand().is_open() => {
                respond(stream, "400 Bad Request", "text/plain", why.as_bytes())
            }
            Err(why) => respond(stream, "403 Forbidden", "text/plain", why.as_bytes()),
        },
    }
}

/// Answer a request whose head was not read whole, then take (and drop) what the client
/// still sends for a moment, so that closing does not reset the connection before the
/// client has read the answer.
pub(crate) fn refuse(s: TcpStream, status: &str, body: &[u8]) -> std::io::Result<()> {
    let reader = s.try_clone()?;
    respond(s, status, "text/plain", body)?;
    reader.shutdown(std::net::Shutdown::Write)?;
    let until = Instant::now() + Duration::from_secs(1);
    let mut sink = [0u8; 4096];
    let mut taken = 0;
    while taken < 1 << 20 {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        reader.set_read_timeout(Some(left))?;
        match (&reader).read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(n) => taken += n,
        }
    }
    Ok(())
}

pub(crate) fn respond(
    mut s: TcpStream,
    status: &str,
    kind: &str,
    body: &[u8],
) -> std::io::Result<()> {
    write!(
        s,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    s.write_all(body)?;
    s.flush()
}

fn handle(stream: TcpStream, path: &str, mode: &Mode, pages: &Pages) -> std::io::Result<()> {
    match (path, mode) {
        ("/" | "/index.html", _) => respond(
            stream,
            "200 OK",
            "text/html; charset=utf-8",
            INDEX.as_bytes(),
        ),
        ("/app.js", _) => respond(
            stream,
            "200 OK",
            "text/javascript; charset=utf-8",
            APP_JS.as_bytes(),
        ),
        ("/events", _) => events(stream, pages),
        ("/recording", Mode::Replay(json)) => {
            respond(stream, "200 OK", "application/json", json.as_bytes())
        }
        ("/favicon.ico", _) => respond(stream, "204 No Content", "text/plain", b""),
        _ => respond(stream, "404 Not Found", "text/plain", b"not found"),
    }
}

/// One page's event stream, until the page goes away.
fn events(mut s: TcpStream, pages: &Pages) -> std::io::Result<()> {
    s.set_nodelay(true)?;
    s.write_all(
        b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nConnection: keep-alive\r\n\r\nretry: 500\n\n",
    )?;
    let rx = pages.subscribe();
    let mut buf = Vec::with_capacity(64 * 1024);
    loop {
        buf.clear();
        match rx.recv_timeout(KEEPALIVE) {
            Ok(e) => {
                push(&mut buf, &e);
                for e in rx.try_iter().take(BATCH) {
                    push(&mut buf, &e);
                }
            }
            Err(RecvTimeoutError::Timeout) => buf.extend_from_slice(b": idle\n\n"),
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        }
        s.write_all(&buf)?;
    }
}

fn push(buf: &mut Vec<u8>, event: &str) {
    buf.extend_from_slice(b"data: ");
    buf.extend_from_slice(event.as_bytes());
    buf.extend_from_slice(b"\n\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn server() -> SocketAddr {
        serve("127.0.0.1:0", Mode::Live, Arc::new(Pages::default())).unwrap()
    }

    fn answer(mut s: TcpStream) -> String {
        s.set_read_timeout(Some(Duration::from_secs(8))).unwrap();
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        String::from_utf8_lossy(&out).into_owned()
    }

    fn get(addr: SocketAddr) -> String {
        let mut s = TcpStream::connect(addr).unwrap();
        s.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        answer(s)
    }

    #[test]
    fn two_hundred_half_open_connections_do_not_lock_the_page_out() {
        let addr = server();
        let slow: Vec<TcpStream> = (0..200)
            .map(|_| {
                let mut s = TcpStream::connect(addr).unwrap();
                s.write_all(b"GET / HTTP/1.1\r\nX-Slow: ").unwrap();
                s
            })
            .collect();
        std::thread::sleep(Duration::from_millis(200));
        let t = Instant::now();
        for _ in 0..3 {
            let page = get(addr);
            assert!(page.starts_with("HTTP/1.1 200"), "{page:.80}");
        }
        assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
        drop(slow);
    }

    #[test]
    fn a_head_that_trickles_in_is_dropped_at_the_deadline() {
        let addr = server();
        let s = TcpStream::connect(addr).unwrap();
        let mut w = s.try_clone().unwrap();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stopped = stop.clone();
        let t = Instant::now();
        let writer = std::thread::spawn(move || {
            for b in b"GET / HTTP/1.1\r\nX: abcdefgh" {
                if stopped.load(Ordering::SeqCst) || w.write_all(&[*b]).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(500));
            }
        });
        let a = answer(s);
        let took = t.elapsed();
        stop.store(true, Ordering::SeqCst);
        assert!(a.starts_with("HTTP/1.1 408"), "{a:.80}");
        assert!(
            took >= HEAD_DEADLINE - Duration::from_millis(100),
            "{took:?}"
        );
        assert!(took < HEAD_DEADLINE + Duration::from_secs(2), "{took:?}");
        writer.join().unwrap();
    }

    #[test]
    fn a_head_over_16_kb_gets_431_not_a_reset() {
        let addr = server();
        let mut s = TcpStream::connect(addr).unwrap();
        let mut head = b"GET / HTTP/1.1\r\nX-Big: ".to_vec();
        head.extend(std::iter::repeat_n(b'a', 20 * 1024));
        head.extend_from_slice(b"\r\n\r\n");
        s.write_all(&head).unwrap();
        let a = answer(s);
        assert!(a.starts_with("HTTP/1.1 431"), "{a:.80}");
    }
}
