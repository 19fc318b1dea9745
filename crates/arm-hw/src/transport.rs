//! Moving bytes: the [`Transport`] trait and a serial-port implementation.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// A failure of the byte link itself.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// The serial port could not be opened or configured.
    #[error(
        "serial port {path}: {source}; check the path (ls /dev/ttyUSB* /dev/ttyACM*), that it is not in use, and that you are in the dialout group"
    )]
    Open {
        /// The port.
        path: String,
        /// Why.
        source: serialport::Error,
    },
    /// Reading or writing failed.
    #[error("serial I/O failed while {op}: {source}; is the adapter still plugged in?")]
    Io {
        /// What was being done.
        op: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// The baud rate is not usable.
    #[error("baud rate {baud} is not supported by this transport")]
    Baud {
        /// The rate asked for.
        baud: u32,
    },
}

/// A half-duplex byte link to a Dynamixel bus, with its own clock.
///
/// Times are durations since the transport was created, on its clock: the wall clock for a
/// serial port, a virtual clock for the simulated bus (so that waiting costs no real time).
pub trait Transport {
    /// Send every byte.
    ///
    /// # Errors
    /// [`TransportError::Io`].
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;

    /// Read what has arrived, waiting until at least one byte is there or the clock reaches
    /// `deadline`. Returns 0 at the deadline.
    ///
    /// # Errors
    /// [`TransportError::Io`].
    fn read(&mut self, buf: &mut [u8], deadline: Duration) -> Result<usize, TransportError>;

    /// Drop every byte received and not yet read.
    ///
    /// # Errors
    /// [`TransportError::Io`].
    fn discard_input(&mut self) -> Result<(), TransportError>;

    /// The link's baud rate, bit/s.
    fn baud(&self) -> u32;

    /// Change the baud rate.
    ///
    /// # Errors
    /// [`TransportError::Baud`], [`TransportError::Io`].
    fn set_baud(&mut self, baud: u32) -> Result<(), TransportError>;

    /// The transport's clock.
    fn now(&self) -> Duration;

    /// Wait until the clock reaches `t` (at once if it already has).
    fn sleep_until(&mut self, t: Duration);

    /// Extra delay before received bytes reach the host (USB adapters buffer them), added
    /// to every reply timeout.
    fn latency(&self) -> Duration {
        Duration::ZERO
    }
}

/// A box or a borrow of a transport is one (a borrow: to keep the transport after a
/// call that takes one by value and fails).
macro_rules! forward_transport {
    ($($ty:ty),*) => {$(
        impl<T: Transport + ?Sized> Transport for $ty {
            fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
                (**self).write_all(bytes)
            }
            fn read(&mut self, buf: &mut [u8], deadline: Duration) -> Result<usize, TransportError> {
                (**self).read(buf, deadline)
            }
            fn discard_input(&mut self) -> Result<(), TransportError> {
                (**self).discard_input()
            }
            fn baud(&self) -> u32 {
                (**self).baud()
            }
            fn set_baud(&mut self, baud: u32) -> Result<(), TransportError> {
                (**self).set_baud(baud)
            }
            fn now(&self) -> Duration {
                (**self).now()
            }
            fn sleep_until(&mut self, t: Duration) {
                (**self).sleep_until(t);
            }
            fn latency(&self) -> Duration {
                (**self).latency()
            }
        }
    )*};
}

forward_transport!(Box<T>, &mut T);

/// A serial port (USB2Dynamixel, U2D2, any USB-TTL adapter; also a pseudo-terminal).
pub struct SerialTransport {
    port: Box<dyn serialport::SerialPort>,
    path: String,
    baud: u32,
    epoch: Instant,
    latency: Duration,
    warnings: Vec<String>,
}

impl std::fmt::Debug for SerialTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialTransport")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .finish_non_exhaustive()
    }
}

impl SerialTransport {
    /// Open `path` at `baud` (8N1, no flow control).
    ///
    /// # Errors
    /// [`TransportError::Open`] with what to check.
    pub fn open(path: &str, baud: u32) -> Result<Self, TransportError> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(10))
            .open()
            .map_err(|source| TransportError::Open {
                path: path.to_owned(),
                source,
            })?;
        let mut warnings = Vec::new();
        let mut latency = Duration::from_millis(1);
        if is_pseudo_terminal(path) {
            // Its other end is a program (e.g. `arm-cli sim serve`) that the OS must schedule
            // for each reply: on a busy machine that takes milliseconds, not microseconds.
            latency = PTY_LATENCY;
        }
        if let Some(ms) = ftdi_latency_timer_ms(path) {
            latency = Duration::from_millis(u64::from(ms) + 1);
            if ms > 1 {
                warnings.push(ftdi_warning(path, ms));
            }
        }
        Ok(SerialTransport {
            port,
            path: path.to_owned(),
            baud,
            epoch: Instant::now(),
            latency,
            warnings,
        })
    }

    /// Warnings found while opening (e.g. a slow FTDI latency timer), each with its fix.
    #[must_use]
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The port's path.
    #[must_use]
    pub fn path(&self) -> &str {
        &self.path
    }
}

/// The reply allowance of a pseudo-terminal (a simulator's or a bridge's), on top of the
/// wire's timing. A pseudo-terminal cannot say what is behind it, so this assumes the worst
/// common case: a bridge to (or a simulation of) an FTDI adapter at its default 16 ms
/// latency timer, plus the scheduling of the program at the other end.
pub const PTY_LATENCY: Duration = Duration::from_millis(22);

/// Whether `path` is a pseudo-terminal (Linux `/dev/pts/N`, macOS `/dev/ttysNNN`), after
/// symbolic links.
#[must_use]
pub fn is_pseudo_terminal(path: &str) -> bool {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.into());
    let real = real.to_string_lossy();
    real.starts_with("/dev/pts/")
        || real
            .strip_prefix("/dev/ttys")
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// The FTDI latency timer of a USB serial adapter, ms (Linux only; `None` elsewhere or
/// for non-FTDI adapters).
#[must_use]
pub fn ftdi_latency_timer_ms(path: &str) -> Option<u32> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let real = std::fs::canonicalize(path).ok()?;
    let name = real.file_name()?.to_str()?.to_owned();
    let file = format!("/sys/bus/usb-serial/devices/{name}/latency_timer");
    std::fs::read_to_string(file).ok()?.trim().parse().ok()
}

/// The warning (with its fix) for an FTDI adapter whose latency timer is `ms`.
#[must_use]
pub fn ftdi_warning(path: &str, ms: u32) -> String {
    let name = std::fs::canonicalize(path)
        .ok()
        .and_then(|p| p.file_name().and_then(|n| n.to_str()).map(str::to_owned))
        .unwrap_or_else(|| "ttyUSB0".to_owned());
    format!(
        "{path}: the FTDI latency timer is {ms} ms, so every reply waits up to {ms} ms (the classic 15 ms reads). \
         Fix: echo 1 | sudo tee /sys/bus/usb-serial/devices/{name}/latency_timer \
         (or for good: a udev rule ACTION==\"add\", SUBSYSTEM==\"usb-serial\", DRIVER==\"ftdi_sio\", ATTR{{latency_timer}}=\"1\")"
    )
}

impl Transport for SerialTransport {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.port
            .write_all(bytes)
            .map_err(|source| TransportError::Io {
                op: "writing",
                source,
            })?;
        self.port.flush().map_err(|source| TransportError::Io {
            op: "flushing",
            source,
        })
    }

    fn read(&mut self, buf: &mut [u8], deadline: Duration) -> Result<usize, TransportError> {
        loop {
            let now = self.now();
            if now >= deadline {
                return Ok(0);
            }
            let wait = (deadline - now).max(Duration::from_micros(100));
            self.port
                .set_timeout(wait)
                .map_err(|e| TransportError::Io {
                    op: "setting the timeout",
                    source: e.into(),
                })?;
            match self.port.read(buf) {
                Ok(n) if n > 0 => return Ok(n),
                Ok(_) => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                            | std::io::ErrorKind::WouldBlock
                    ) => {}
                Err(source) => {
                    return Err(TransportError::Io {
                        op: "reading",
                        source,
                    });
                }
            }
        }
    }

    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(|e| TransportError::Io {
                op: "discarding input",
                source: e.into(),
            })
    }

    fn baud(&self) -> u32 {
        self.baud
    }

    fn set_baud(&mut self, baud: u32) -> Result<(), TransportError> {
        self.port
            .set_baud_rate(baud)
            .map_err(|_| TransportError::Baud { baud })?;
        self.baud = baud;
        Ok(())
    }

    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn sleep_until(&mut self, t: Duration) {
        let now = self.now();
        if t > now {
            std::thread::sleep(t - now);
        }
    }

    fn latency(&self) -> Duration {
        self.latency
    }
}
