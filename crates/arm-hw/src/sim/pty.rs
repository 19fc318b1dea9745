//! Serve a simulated bus on a pseudo-terminal, so any Dynamixel client (ROBOTIS
//! DynamixelSDK, Dynamixel Wizard, this crate's serial transport) can open it like a USB
//! adapter.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt};
use nix::sys::termios::{FlushArg, SetArg, cfmakeraw, tcflush, tcgetattr, tcsetattr};

use super::{ServoBus, SimStats};

/// Failures of the pseudo-terminal server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PtyError {
    /// Creating or configuring the pseudo-terminal failed.
    #[error("cannot create a pseudo-terminal ({op}): {source}; is /dev/ptmx available?")]
    Setup {
        /// The step.
        op: &'static str,
        /// Why.
        source: nix::Error,
    },
    /// Reading or writing it failed.
    #[error("pseudo-terminal I/O failed: {0}")]
    Io(#[from] std::io::Error),
}

/// Something the server reports while it runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ServeEvent {
    /// The first Protocol 2.0 packet without byte stuffing was received (and accepted).
    UnstuffedPacket,
}

/// A simulated bus served on a pseudo-terminal.
#[derive(Debug)]
pub struct PtyServer {
    master: PtyMaster,
    // Kept open so that the master never sees a hang-up between clients.
    slave: File,
    path: String,
    bus: ServoBus,
    start: Instant,
    dropped: u64,
    latency_timer_s: f64,
}

impl PtyServer {
    /// Create the pseudo-terminal (raw mode) for `bus`.
    ///
    /// # Errors
    /// [`PtyError::Setup`].
    pub fn open(mut bus: ServoBus) -> Result<Self, PtyError> {
        let setup = |op| move |source| PtyError::Setup { op, source };
        let master =
            posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).map_err(setup("posix_openpt"))?;
        grantpt(&master).map_err(setup("grantpt"))?;
        unlockpt(&master).map_err(setup("unlockpt"))?;
        let path = ptsname_r(&master).map_err(setup("ptsname"))?;
        // O_NOCTTY: a server started without a terminal (under `setsid`) must not take the
        // pseudo-terminal as its controlling terminal (and die of SIGHUP with it).
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(nix::libc::O_NOCTTY)
            .open(&path)?;
        let mut t = tcgetattr(slave.as_fd()).map_err(setup("tcgetattr"))?;
        cfmakeraw(&mut t);
        tcsetattr(slave.as_fd(), SetArg::TCSANOW, &t).map_err(setup("tcsetattr"))?;
        // Never block on a client: replies that do not fit are dropped (see `send`).
        fcntl(
            &master,
            FcntlArg::F_SETFL(OFlag::O_NONBLOCK | OFlag::O_RDWR),
        )
        .map_err(setup("fcntl O_NONBLOCK"))?;
        // A client's write may reach us in pieces; a long silence also ends a packet (a new
        // header ends one at once).
        bus.set_idle_reset(0.05);
        Ok(PtyServer {
            master,
            slave,
            path,
            bus,
            start: Instant::now(),
            dropped: 0,
            latency_timer_s: 0.0,
        })
    }

    /// The device path clients open (`/dev/pts/N`).
    #[must_use]
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Hold every reply until the next tick of a USB adapter's latency timer of `ms`
    /// milliseconds (16 is the FTDI default; 0, the default here, sends at once).
    pub fn set_latency_timer_ms(&mut self, ms: f64) {
        self.latency_timer_s = if ms.is_finite() { ms.max(0.0) } else { 0.0 } / 1000.0;
    }

    /// The simulated servos.
    pub fn bus(&mut self) -> &mut ServoBus {
        &mut self.bus
    }

    /// How many times replies that no client read filled the pseudo-terminal and were
    /// discarded to make room.
    #[must_use]
    pub fn discarded_unread(&self) -> u64 {
        self.dropped
    }

    /// Write `bytes` to the client without ever blocking: when the pseudo-terminal is full
    /// of replies nobody read, those stale replies are discarded for the new ones; what
    /// still does not fit is dropped.
    fn send(&mut self, bytes: &[u8]) -> Result<(), PtyError> {
        let mut rest = bytes;
        let mut flushed = false;
        while !rest.is_empty() {
            match self.master.write(rest) {
                Ok(0) => break,
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock && !flushed => {
                    flushed = true;
                    self.dropped += 1;
                    if tcflush(self.slave.as_fd(), FlushArg::TCIFLUSH).is_err() {
                        break;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }

    /// Serve until `stop` is set; `on_event` hears about notable events. Returns the
    /// simulator's counters.
    ///
    /// # Errors
    /// [`PtyError::Io`].
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        on_event: impl FnMut(ServeEvent),
    ) -> Result<SimStats, PtyError> {
        self.run_watched(stop, on_event, |_| {})
    }

    /// [`PtyServer::run`], showing the bus to `on_tick` after each packet and at least every
    /// 20 ms (to watch the simulated arm move, or change it: plug servos in and out).
    ///
    /// # Errors
    /// [`PtyError::Io`].
    pub fn run_watched(
        &mut self,
        stop: &AtomicBool,
        mut on_event: impl FnMut(ServeEvent),
        mut on_tick: impl FnMut(&mut ServoBus),
    ) -> Result<SimStats, PtyError> {
        let mut buf = [0u8; 4096];
        let mut out = Vec::new();
        let mut reply = Vec::new();
        let mut warned = false;
        while !stop.load(Ordering::Relaxed) {
            let ready = {
                let mut fds = [PollFd::new(self.master.as_fd(), PollFlags::POLLIN)];
                match poll(&mut fds, PollTimeout::from(20u16)) {
                    Ok(n) => {
                        n > 0
                            && fds[0]
                                .revents()
                                .is_some_and(|r| r.contains(PollFlags::POLLIN))
                    }
                    Err(nix::Error::EINTR) => false,
                    Err(e) => return Err(PtyError::Io(e.into())),
                }
            };
            let t = self.start.elapsed().as_secs_f64();
            if !ready {
                self.bus.advance(t);
                on_tick(&mut self.bus);
                continue;
            }
            let n = match self.master.read(&mut buf) {
                Ok(n) => n,
                Err(e)
                    if e.kind() == std::io::ErrorKind::Interrupted
                        || e.kind() == std::io::ErrorKind::WouldBlock =>
                {
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            if n == 0 {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            // The pseudo-terminal has no baud rate: listen at the servos' own.
            let baud = self
                .bus
                .servos()
                .first()
                .map_or(1_000_000, super::SimServo::baud);
            out.clear();
            self.bus.receive(&buf[..n], t, baud, &mut out);
            if !warned && self.bus.stats().unstuffed_packets > 0 {
                warned = true;
                on_event(ServeEvent::UnstuffedPacket);
            }
            if !out.is_empty() {
                let last = out.last().map_or(t, |&(at, _)| at);
                let due = super::latency_tick(last, self.latency_timer_s);
                // Wait for the replies' wire time (a backlog of requests can make that long),
                // in slices, so that a stop request is seen within one.
                loop {
                    let wait = due - self.start.elapsed().as_secs_f64();
                    if wait <= 0.0 || stop.load(Ordering::Relaxed) {
                        break;
                    }
                    std::thread::sleep(Duration::from_secs_f64(wait.min(0.01)));
                }
                reply.clear();
                reply.extend(out.iter().map(|&(_, b)| b));
                self.send(&reply)?;
            }
            on_tick(&mut self.bus);
        }
        Ok(self.bus.stats())
    }
}
