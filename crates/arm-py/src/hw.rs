//! The bus and the arm: `armcore.Bus` (raw Dynamixel access) and `armcore.Arm` (joints via
//! a calibration, torque, goals, state, the trajectory follower), each on the in-process
//! simulator or a serial port. Both are context managers; leaving an `Arm` block turns the
//! torque off.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use arm_core::Joints;
use arm_hw::arm::{ArmError as HwArmError, Calibration, DynArm, FollowOptions};
use arm_hw::bus::GroupRead;
use arm_hw::protocol::BulkReadEntry;
use arm_hw::sim::SimTransport;
use arm_hw::transport::Transport;
use arm_hw::{Bus, Error as BusErr, Protocol};
use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::convert::{one_row, rows, small_array};
use crate::errors::{ArmError, JointLimitError, bad_arg};

create_exception!(
    armcore,
    BusError,
    ArmError,
    "A Dynamixel bus failure (transport, corrupt or unexpected reply)."
);
create_exception!(
    armcore,
    BusTimeout,
    BusError,
    "A servo did not answer in time; `id` is the servo asked."
);
create_exception!(
    armcore,
    ServoError,
    ArmError,
    "A servo reported a hardware error (overload, overheating, voltage); `id`, `bits`."
);
create_exception!(
    armcore,
    CalibrationError,
    ArmError,
    "The calibration (file) is invalid or does not match the servos."
);

type DynTransport = Box<dyn Transport + Send>;

fn protocol_of(p: u8) -> PyResult<Protocol> {
    match p {
        1 => Ok(Protocol::V1),
        2 => Ok(Protocol::V2),
        _ => Err(bad_arg(
            "protocol",
            format!("{p} is not a Dynamixel protocol; use 1 (AX-12A) or 2 (X-series)"),
        )),
    }
}

fn bus_err(e: BusErr) -> PyErr {
    let msg = e.to_string();
    match e {
        BusErr::Timeout { id, .. } => {
            let err = BusTimeout::new_err(msg);
            Python::attach(|py| {
                let _ = err.value(py).setattr("id", id);
            });
            err
        }
        BusErr::Servo { .. } => ServoError::new_err(msg),
        _ => BusError::new_err(msg),
    }
}

fn arm_err(e: HwArmError) -> PyErr {
    let msg = e.to_string();
    match e {
        HwArmError::Bus(b) => bus_err(b),
        HwArmError::MissingServo { id, .. } => {
            let err = BusTimeout::new_err(msg);
            Python::attach(|py| {
                let _ = err.value(py).setattr("id", id);
            });
            err
        }
        HwArmError::ServoAlarm { id, bits, .. } => {
            let err = ServoError::new_err(msg);
            Python::attach(|py| {
                let v = err.value(py);
                let _ = v.setattr("id", id);
                let _ = v.setattr("bits", bits);
            });
            err
        }
        HwArmError::JointLimit {
            joint,
            value,
            min,
            max,
            ..
        } => {
            let err = JointLimitError::new_err(msg);
            Python::attach(|py| {
                let v = err.value(py);
                let _ = v.setattr("joint", joint);
                let _ = v.setattr("value", value);
                let _ = v.setattr("min", min);
                let _ = v.setattr("max", max);
            });
            err
        }
        HwArmError::NotFinite { .. } | HwArmError::Options { .. } => {
            pyo3::exceptions::PyValueError::new_err(msg)
        }
        HwArmError::WrongModel { .. }
        | HwArmError::Calibration { .. }
        | HwArmError::File { .. } => CalibrationError::new_err(msg),
        _ => ArmError::new_err(msg),
    }
}

/// Servo ids of a group operation: at least one, none repeated, none the broadcast id.
fn check_ids(ids: &[u8]) -> PyResult<()> {
    if ids.is_empty() {
        return Err(bad_arg("ids", "is empty; name at least one servo"));
    }
    if ids.iter().any(|&id| id > 252) {
        return Err(bad_arg(
            "ids",
            "must be servo ids 0..=252 (253-255 are reserved)",
        ));
    }
    for (k, id) in ids.iter().enumerate() {
        if ids[..k].contains(id) {
            return Err(bad_arg("ids", "name a servo twice; give each once"));
        }
    }
    Ok(())
}

/// A dict id -> bytes of a sync write: the ids, the bytes servo after servo, the length.
fn group_data(data: &Bound<'_, PyDict>) -> PyResult<(Vec<u8>, Vec<u8>, usize)> {
    let mut ids = Vec::with_capacity(data.len());
    let mut flat = Vec::new();
    let mut len = None;
    for (k, v) in data.iter() {
        let id: u8 = k
            .extract()
            .map_err(|_| bad_arg("data", "keys must be servo ids (int 0..=252)"))?;
        let bytes: Vec<u8> = v
            .extract()
            .map_err(|_| bad_arg("data", "values must be bytes"))?;
        match len {
            None => len = Some(bytes.len()),
            Some(l) if l != bytes.len() => {
                return Err(bad_arg("data", "values must all have the same length"));
            }
            Some(_) => {}
        }
        ids.push(id);
        flat.extend_from_slice(&bytes);
    }
    let len = len.ok_or_else(|| bad_arg("data", "is empty; map servo ids to bytes"))?;
    if len == 0 {
        return Err(bad_arg(
            "data",
            "values are empty; pass at least one byte each",
        ));
    }
    check_ids(&ids)?;
    Ok((ids, flat, len))
}

fn poisoned() -> PyErr {
    ArmError::new_err("the device was left in a bad state by an earlier failure; open it again")
}

/// A Dynamixel bus: the in-process simulator (`Bus.simulated()`) or a serial port
/// (`Bus.open(port, baud, protocol)`).
#[pyclass(name = "Bus", module = "armcore._armcore")]
pub struct PyBus {
    inner: Mutex<Option<Bus<DynTransport>>>,
}

impl PyBus {
    fn with<R>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Bus<DynTransport>) -> Result<R, BusErr> + Send,
    ) -> PyResult<R>
    where
        R: Send,
    {
        // The lock is taken with the GIL released (see `PyArm::with`).
        py.detach(|| locked(&self.inner, f))
            .map_err(|e| e.into_py("bus", bus_err))
    }
}

#[pymethods]
impl PyBus {
    /// The simulated course arm's four servos (IDs 1-4) on `protocol` 1 (AX-12A) or 2
    /// (XL430), in-process on a virtual clock.
    #[staticmethod]
    #[pyo3(signature = (protocol=1))]
    fn simulated(protocol: u8) -> PyResult<Self> {
        let p = protocol_of(protocol)?;
        let t: DynTransport = Box::new(SimTransport::course_arm(p));
        Ok(PyBus {
            inner: Mutex::new(Some(Bus::new(t, p))),
        })
    }

    /// A serial port (e.g. "/dev/ttyUSB0") at `baud` speaking `protocol`.
    #[staticmethod]
    #[pyo3(signature = (port, baud=1_000_000, protocol=1))]
    fn open(py: Python<'_>, port: &str, baud: u32, protocol: u8) -> PyResult<Self> {
        let p = protocol_of(protocol)?;
        if !arm_hw::tables::Model::ALL
            .iter()
            .any(|m| m.protocol() == p && m.supports_baud(baud))
        {
            return Err(bad_arg(
                "baud",
                format!(
                    "{baud} bps is not a rate of any Protocol {protocol} servo; the course arm runs at 1000000 (a factory-fresh XL430: 57600)"
                ),
            ));
        }
        let t = py
            .detach(|| arm_hw::transport::SerialTransport::open(port, baud))
            .map_err(|e| bus_err(BusErr::from(e)))?;
        let t: DynTransport = Box::new(t);
        Ok(PyBus {
            inner: Mutex::new(Some(Bus::new(t, p))),
        })
    }

    /// Ping servo `id`: a dict with id, model_number, firmware (None where the protocol
    /// does not say). Raises `BusTimeout` when it does not answer.
    fn ping<'py>(&self, py: Python<'py>, id: u8) -> PyResult<Bound<'py, PyDict>> {
        let p = self.with(py, |b| b.ping(id))?;
        let d = PyDict::new(py);
        d.set_item("id", p.id)?;
        d.set_item("model_number", p.model_number)?;
        d.set_item("firmware", p.firmware)?;
        Ok(d)
    }

    /// Servos that answer among `ids` (default 0..=252): a list of dicts with id,
    /// protocol, baud, model_number.
    #[pyo3(signature = (ids=None))]
    fn scan<'py>(
        &self,
        py: Python<'py>,
        ids: Option<Vec<u8>>,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let ids: Vec<u8> = ids.unwrap_or_else(|| (0..=252).collect());
        let found = self.with(py, move |b| b.scan(ids))?;
        found
            .into_iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("id", f.id)?;
                d.set_item("protocol", if f.protocol == Protocol::V1 { 1 } else { 2 })?;
                d.set_item("baud", f.baud)?;
                d.set_item("model_number", f.model_number)?;
                Ok(d)
            })
            .collect()
    }

    /// Read `length` bytes of servo `id`'s control table from `address`: bytes.
    fn read<'py>(
        &self,
        py: Python<'py>,
        id: u8,
        address: u16,
        length: usize,
    ) -> PyResult<Bound<'py, PyBytes>> {
        if length == 0 || length > 1024 {
            return Err(bad_arg("length", "must be between 1 and 1024 bytes"));
        }
        let data = self.with(py, move |b| {
            let mut buf = vec![0u8; length];
            b.read(id, address, &mut buf).map(|()| buf)
        })?;
        Ok(PyBytes::new(py, &data))
    }

    /// Write `data` (bytes) to servo `id`'s control table at `address`.
    fn write(&self, py: Python<'_>, id: u8, address: u16, data: Vec<u8>) -> PyResult<()> {
        if data.is_empty() {
            return Err(bad_arg("data", "is empty; pass at least one byte"));
        }
        self.with(py, move |b| b.write(id, address, &data))
    }

    /// Sync write: the same range of several servos' control tables in one packet (no
    /// reply). `data` maps servo id to bytes, all of the same length, written at `address`.
    fn sync_write(&self, py: Python<'_>, address: u16, data: &Bound<'_, PyDict>) -> PyResult<()> {
        let (ids, flat, len) = group_data(data)?;
        self.with(py, move |b| b.sync_write(address, len, &ids, &flat))
    }

    /// Read `length` bytes at `address` from each servo of `ids`: a dict id -> bytes.
    /// `mode` is "auto" (the fastest the protocol offers: fast sync read on 2, one read
    /// each on 1), "each", "sync" or "fast" (the last two Protocol 2.0 only).
    #[pyo3(signature = (address, length, ids, mode="auto"))]
    fn read_group<'py>(
        &self,
        py: Python<'py>,
        address: u16,
        length: usize,
        ids: Vec<u8>,
        mode: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mode = match mode {
            "auto" => GroupRead::Auto,
            "each" => GroupRead::Each,
            "sync" => GroupRead::Sync,
            "fast" => GroupRead::FastSync,
            _ => {
                return Err(bad_arg(
                    "mode",
                    "must be \"auto\", \"each\", \"sync\" or \"fast\"",
                ));
            }
        };
        if length == 0 || length > 1024 {
            return Err(bad_arg("length", "must be between 1 and 1024 bytes"));
        }
        check_ids(&ids)?;
        let ids2 = ids.clone();
        let out = self.with(py, move |b| {
            let mut buf = vec![0u8; ids2.len() * length];
            b.read_group(address, length, &ids2, &mut buf, mode)
                .map(|()| buf)
        })?;
        let d = PyDict::new(py);
        for (id, chunk) in ids.iter().zip(out.chunks_exact(length)) {
            d.set_item(id, PyBytes::new(py, chunk))?;
        }
        Ok(d)
    }

    /// Bulk read (Protocol 2.0): a different range from each servo, `entries` a list of
    /// (id, address, length); a list of bytes in the same order. With `fast`, one packet
    /// answers for all (fast bulk read).
    #[pyo3(signature = (entries, fast=false))]
    fn bulk_read<'py>(
        &self,
        py: Python<'py>,
        entries: Vec<(u8, u16, u16)>,
        fast: bool,
    ) -> PyResult<Vec<Bound<'py, PyBytes>>> {
        if entries.is_empty() {
            return Err(bad_arg(
                "entries",
                "is empty; give (id, address, length) tuples",
            ));
        }
        if entries.iter().any(|e| e.2 == 0 || e.2 > 1024) {
            return Err(bad_arg(
                "entries",
                "lengths must be between 1 and 1024 bytes",
            ));
        }
        check_ids(&entries.iter().map(|e| e.0).collect::<Vec<_>>())?;
        let list: Vec<BulkReadEntry> = entries
            .iter()
            .map(|&(id, address, len)| BulkReadEntry { id, address, len })
            .collect();
        let total: usize = entries.iter().map(|e| usize::from(e.2)).sum();
        let out = self.with(py, move |b| {
            let mut buf = vec![0u8; total];
            b.bulk_read(&list, &mut buf, fast).map(|()| buf)
        })?;
        let mut rest = &out[..];
        let mut parts = Vec::with_capacity(entries.len());
        for e in &entries {
            let (chunk, tail) = rest.split_at(usize::from(e.2));
            parts.push(PyBytes::new(py, chunk));
            rest = tail;
        }
        Ok(parts)
    }

    /// Registered write: stage `data` at `address` on servo `id`, applied by `action`.
    fn reg_write(&self, py: Python<'_>, id: u8, address: u16, data: Vec<u8>) -> PyResult<()> {
        if data.is_empty() {
            return Err(bad_arg("data", "is empty; pass at least one byte"));
        }
        self.with(py, move |b| b.reg_write(id, address, &data))
    }

    /// Apply the registered writes of servo `id` (254, the default, is every servo).
    #[pyo3(signature = (id=254))]
    fn action(&self, py: Python<'_>, id: u8) -> PyResult<()> {
        self.with(py, move |b| b.action(id))
    }

    /// Reboot servo `id` (Protocol 2.0).
    fn reboot(&self, py: Python<'_>, id: u8) -> PyResult<()> {
        self.with(py, move |b| b.reboot(id))
    }

    /// Close the port (the simulator is dropped).
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.inner.lock().map(|mut g| g.take()).is_ok())
            .then_some(())
            .ok_or_else(poisoned)
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, py: Python<'_>, _args: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<bool> {
        self.close(py)?;
        Ok(false)
    }
}

/// The arm: four servos through a calibration (IDs, directions, centres, limits). Angles
/// in rad, rates in rad/s. Leaving a `with` block turns the torque off.
#[pyclass(name = "Arm", module = "armcore._armcore")]
pub struct PyArm {
    inner: Mutex<Option<DynArm>>,
    simulated: bool,
}

impl PyArm {
    /// Run `f` on the arm with the GIL released; the lock is taken with the GIL released
    /// too (a thread that waited for the lock holding the GIL would keep the thread inside
    /// from ever taking the GIL back: two Python threads on one arm froze).
    fn with<R: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut DynArm) -> Result<R, HwArmError> + Send,
    ) -> PyResult<R> {
        py.detach(|| locked(&self.inner, f))
            .map_err(|e| e.into_py("arm", arm_err))
    }

    /// [`PyArm::with`] for a call that may take long (a motion, a wait): it runs on a
    /// worker thread while this one checks for Ctrl-C every 20 ms; on a signal the
    /// motion is stopped through the flag given to `f` (the follower's stop flag) and the
    /// signal's exception (`KeyboardInterrupt`) is raised once the call has returned.
    fn with_interruptible<R: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut DynArm, Arc<AtomicBool>) -> Result<R, HwArmError> + Send,
    ) -> PyResult<R> {
        let stop = Arc::new(AtomicBool::new(false));
        let (signal, out) = py.detach(|| {
            std::thread::scope(|s| {
                let flag = Arc::clone(&stop);
                let worker = s.spawn(move || locked(&self.inner, move |a| f(a, flag)));
                let mut signal: Option<PyErr> = None;
                while !worker.is_finished() {
                    std::thread::sleep(Duration::from_millis(20));
                    if signal.is_none() {
                        if let Err(e) = Python::attach(|py| py.check_signals()) {
                            stop.store(true, Ordering::Relaxed);
                            signal = Some(e);
                        }
                    }
                }
                (signal, worker.join())
            })
        });
        match (signal, out) {
            (Some(e), _) => Err(e),
            (None, Ok(r)) => r.map_err(|e| e.into_py("arm", arm_err)),
            (None, Err(_)) => Err(poisoned()),
        }
    }
}

/// Why a call on a shared device did not run or failed.
enum Locked<E> {
    Poisoned,
    Closed,
    Failed(E),
}

impl<E> Locked<E> {
    fn into_py(self, what: &str, err: impl FnOnce(E) -> PyErr) -> PyErr {
        match self {
            Locked::Poisoned => poisoned(),
            Locked::Closed => ArmError::new_err(format!("the {what} is closed")),
            Locked::Failed(e) => err(e),
        }
    }
}

/// `f` on the device behind `m`, called without the GIL.
fn locked<T, R, E>(
    m: &Mutex<Option<T>>,
    f: impl FnOnce(&mut T) -> Result<R, E>,
) -> Result<R, Locked<E>> {
    let mut g = m.lock().map_err(|_| Locked::Poisoned)?;
    let dev = g.as_mut().ok_or(Locked::Closed)?;
    f(dev).map_err(Locked::Failed)
}

fn joints_arg(q: &Bound<'_, PyAny>, name: &str) -> PyResult<Joints> {
    Ok(Joints::from(one_row::<4>(
        q,
        name,
        "expected shape (4,), rad",
    )?))
}

fn load_calibration(path: Option<&str>, protocol: u8) -> PyResult<Calibration> {
    match path {
        Some(p) => Calibration::load(std::path::Path::new(p)).map_err(arm_err),
        None => Ok(Calibration::course(protocol_of(protocol)?)),
    }
}

#[pymethods]
impl PyArm {
    /// The simulated course arm in-process (AX-12A on protocol 1, XL430 on 2), virtual clock.
    #[staticmethod]
    #[pyo3(signature = (protocol=1))]
    fn simulated(py: Python<'_>, protocol: u8) -> PyResult<Self> {
        let p = protocol_of(protocol)?;
        let cal = Calibration::course(p);
        let arm = py
            .detach(|| {
                let t: DynTransport = Box::new(SimTransport::course_arm(p));
                DynArm::new(Bus::new(t, p), cal)
            })
            .map_err(arm_err)?;
        Ok(PyArm {
            inner: Mutex::new(Some(arm)),
            simulated: true,
        })
    }

    /// The arm on serial `port` (or the calibration file's port), with the calibration
    /// file `calibration` (TOML) or the course default for `protocol`. Without any port
    /// it is the simulated arm.
    #[staticmethod]
    #[pyo3(signature = (port=None, *, calibration=None, protocol=1))]
    fn open(
        py: Python<'_>,
        port: Option<&str>,
        calibration: Option<&str>,
        protocol: u8,
    ) -> PyResult<Self> {
        let cal = load_calibration(calibration, protocol)?;
        let simulated = port.is_none() && cal.port.is_none();
        let (arm, _warnings) = py
            .detach(|| DynArm::open_or_simulate(&cal, port))
            .map_err(arm_err)?;
        Ok(PyArm {
            inner: Mutex::new(Some(arm)),
            simulated,
        })
    }

    /// `True` for the in-process simulator.
    #[getter]
    fn is_simulated(&self) -> bool {
        self.simulated
    }

    /// Joint angles, (4,) rad.
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.with(py, |a| a.positions())?;
        small_array(py, &[4], q.as_slice())
    }

    /// The full state: dict of q (4,) rad, qd (4,) rad/s, load (4,) fraction of stall,
    /// temperature_c (4,), voltage_v (4,).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.with(py, |a| a.state())?;
        let d = PyDict::new(py);
        d.set_item("q", small_array(py, &[4], s.q.as_slice())?)?;
        d.set_item("qd", small_array(py, &[4], s.qd.as_slice())?)?;
        d.set_item("load", small_array(py, &[4], s.load.as_slice())?)?;
        d.set_item("temperature_c", small_array(py, &[4], &s.temperature_c)?)?;
        d.set_item("voltage_v", small_array(py, &[4], &s.voltage_v)?)?;
        Ok(d)
    }

    /// Turn the torque on (the servos hold their positions).
    fn torque_on(&self, py: Python<'_>) -> PyResult<()> {
        self.with(py, |a| a.torque_on())
    }

    /// Write the calibration's joint limits into the servos' own position limits (EEPROM:
    /// only the cells that differ; X-series: with the torque off). `torque_on` never does,
    /// so this is the caller's consent.
    fn write_servo_limits(&self, py: Python<'_>) -> PyResult<()> {
        self.with(py, |a| a.write_servo_limits())
    }

    /// Turn the torque off (the arm goes limp).
    fn torque_off(&self, py: Python<'_>) -> PyResult<()> {
        self.with(py, |a| a.torque_off())
    }

    /// Send goal angles `q` ((4,) rad), checked against the limits first
    /// (`JointLimitError`, nothing sent).
    fn command(&self, py: Python<'_>, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let q = joints_arg(q, "q")?;
        self.with(py, move |a| a.command(&q))
    }

    /// Wait `seconds` (virtual time on the simulator, real time on a port).
    fn wait(&self, py: Python<'_>, seconds: f64) -> PyResult<()> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(bad_arg("seconds", "must be a finite, non-negative number"));
        }
        self.with_interruptible(py, move |a, stop| {
            // In slices, so that Ctrl-C ends a long wait on a real arm within 50 ms.
            let end = a.now() + seconds;
            while !stop.load(Ordering::Relaxed) && a.now() < end {
                a.wait((end - a.now()).clamp(0.0, 0.05))?;
            }
            Ok(())
        })
    }

    /// The bus clock, s.
    fn now(&self, py: Python<'_>) -> PyResult<f64> {
        self.with(py, |a| Ok(a.now()))
    }

    /// Move to `q` ((4,) rad) along a smooth path in `duration` seconds, at `rate_hz`:
    /// returns the follower's report (dict).
    #[pyo3(signature = (q, duration, *, rate_hz=50.0))]
    fn move_to<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        duration: f64,
        rate_hz: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let q = joints_arg(q, "q")?;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(bad_arg("duration", "must be a positive number of seconds"));
        }
        let mut opts = FollowOptions::new(rate_hz, duration);
        let rep = self.with_interruptible(py, move |a, stop| {
            opts.stop = Some(stop);
            a.move_to(&q, duration, Some(&opts)).map_err(|e| e.error)
        })?;
        report(py, &rep)
    }

    /// Follow a joint trajectory at `rate_hz`: goals are sent at that rate and the state
    /// read back. `trajectory` is either samples ((M, 4) rad, taken at `rate_hz`, the first
    /// at t = 0) or a function of time t (s) returning the (4,) joint angles, sampled at
    /// `rate_hz` over `duration` seconds before anything moves (every sample is checked
    /// against the limits first). Returns the report (dict: cycles, failed_cycles, overruns,
    /// max/rms following error (4,) rad, elapsed_s).
    #[pyo3(signature = (trajectory, rate_hz, *, duration=None))]
    fn follow<'py>(
        &self,
        py: Python<'py>,
        trajectory: &Bound<'py, PyAny>,
        rate_hz: f64,
        duration: Option<f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(bad_arg("rate_hz", "must be a positive rate in Hz"));
        }
        let qs: Vec<Joints> = if trajectory.is_callable() {
            let duration = duration.ok_or_else(|| {
                bad_arg(
                    "duration",
                    "is needed with a function of time: give it in seconds",
                )
            })?;
            if !(duration.is_finite() && duration >= 0.0 && duration * rate_hz <= 1e6) {
                return Err(bad_arg(
                    "duration",
                    "must be >= 0 s and at most a million cycles at rate_hz",
                ));
            }
            let n = (duration * rate_hz).round() as usize;
            (0..=n)
                .map(|k| {
                    let t = k as f64 / rate_hz;
                    let q = trajectory.call1((t,))?;
                    joints_arg(&q, "trajectory").map_err(|e| {
                        bad_arg("trajectory", format!("at t = {t} s: {}", e.value(py)))
                    })
                })
                .collect::<PyResult<_>>()?
        } else {
            if duration.is_some() {
                return Err(bad_arg(
                    "duration",
                    "goes with a function of time; samples set their own",
                ));
            }
            let r = rows::<4>(trajectory, "trajectory")?;
            if !r.batched || r.n < 1 {
                return Err(bad_arg(
                    "trajectory",
                    "expected samples of shape (M, 4) with M >= 1, rad, or a function of time",
                ));
            }
            (0..r.n).map(|i| Joints::from(r.row::<4>(i))).collect()
        };
        let mut opts = FollowOptions::new(rate_hz, (qs.len() - 1) as f64 / rate_hz);
        let rep = self.with_interruptible(py, move |a, stop| {
            opts.stop = Some(stop);
            let traj = |t: f64| {
                let k = ((t * rate_hz).round().max(0.0) as usize).min(qs.len() - 1);
                qs[k]
            };
            a.follow(traj, &opts, |_| {}).map_err(|e| e.error)
        })?;
        report(py, &rep)
    }

    /// Go gently to the calibration's rest pose (`rest=True`, unless a servo's health
    /// fault is latched: then no move), turn the torque off and release the port.
    #[pyo3(signature = (rest = true))]
    fn close(&self, py: Python<'_>, rest: bool) -> PyResult<()> {
        py.detach(|| {
            let Ok(mut g) = self.inner.lock() else {
                return Err(Locked::Poisoned);
            };
            match g.take() {
                Some(mut a) => a
                    .release(rest, arm_hw::arm::OnAlarm::ServoOff)
                    .and_then(|_| a.torque_off())
                    .map_err(Locked::Failed),
                None => Ok(()),
            }
        })
        .map_err(|e| e.into_py("arm", arm_err))
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    /// Leaving `with`: the rest pose, then torque off, after a clean exit; after an
    /// exception (Ctrl-C's `KeyboardInterrupt` too) the torque goes off where the arm is.
    #[pyo3(signature = (*exc))]
    fn __exit__(&self, py: Python<'_>, exc: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<bool> {
        let clean = exc.get_item(0).map_or(true, |e| e.is_none());
        self.close(py, clean)?;
        Ok(false)
    }
}

fn report<'py>(py: Python<'py>, r: &arm_hw::arm::FollowReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    set_fields!(d, r; cycles, planned_cycles, failed_cycles, overruns);
    d.set_item(
        "max_following_error",
        small_array(py, &[4], r.max_following_error.as_slice())?,
    )?;
    d.set_item(
        "rms_following_error",
        small_array(py, &[4], r.rms_following_error.as_slice())?,
    )?;
    set_fields!(d, r; elapsed_s);
    d.set_item("stopped", r.stopped.map(|s| format!("{s:?}")))?;
    Ok(d)
}

/// Register the classes and exceptions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_types!(m, BusError, BusTimeout, ServoError, CalibrationError);
    m.add_class::<PyBus>()?;
    m.add_class::<PyArm>()?;
    Ok(())
}
