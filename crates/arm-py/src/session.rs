//! `armcore.Session`: the app's run session ([`arm::session::Session`]) from Python, with
//! the task kit: move the tip, touch the table, look through the camera, record and serve
//! the live view. Results come back through serde (the Rust types' fields).

use std::path::PathBuf;

use crate::convert::{one_row, small_array};
use crate::errors::{ArmError, bad_arg};
use crate::model::{PyArmModel, model_or_dtu, pose_into};
use crate::tasks::to_py;
use arm::session::Session;
use arm::tasks::spec::{Outputs, TargetSpec};
use arm_core::Joints;
use nalgebra::Vector3;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

fn err(e: anyhow::Error) -> PyErr {
    ArmError::new_err(format!("{e:#}"))
}

/// One run on the simulated arm: its moves are planned and checked (limits, speed, the
/// table) before anything moves, recorded to `record` and served live when asked; at the
/// end (`close`, or the end of a `with` block) the arm goes to its rest pose.
#[pyclass(name = "Session", module = "armcore._armcore", unsendable)]
pub struct PySession {
    inner: Option<Session>,
}

impl PySession {
    fn session(&mut self) -> PyResult<&mut Session> {
        self.inner
            .as_mut()
            .ok_or_else(|| ArmError::new_err("the session is closed; open a new one"))
    }
}

fn joints_out<'py>(py: Python<'py>, q: &Joints) -> PyResult<Bound<'py, PyAny>> {
    small_array(py, &[4], q.as_slice())
}

#[pymethods]
impl PySession {
    /// A session on the simulated arm. `record`: an MCAP file to record into; `live`:
    /// `True` (or an address `HOST:PORT`) serves the live page; `seed`: the scene of
    /// candies the camera sees; `candies`: how many (0: an empty table); `fast`: the
    /// simulator's virtual clock as fast as the CPU allows (False: real time). An existing
    /// `record` file is refused unless `overwrite`; the recording is written as `record` +
    /// `.partial` and renamed when the session closes.
    #[staticmethod]
    #[pyo3(signature = (*, record=None, overwrite=false, live=None, seed=11, fast=true, model=None, candies=20))]
    fn simulated(
        record: Option<PathBuf>,
        overwrite: bool,
        live: Option<&Bound<'_, PyAny>>,
        seed: u64,
        fast: bool,
        model: Option<&Bound<'_, PyArmModel>>,
        candies: usize,
    ) -> PyResult<Self> {
        let live = match live {
            None => None,
            Some(v) if v.extract::<bool>().is_ok() => v
                .extract::<bool>()?
                .then(|| arm::cmd::live::DEFAULT_ADDR.to_owned()),
            Some(v) => Some(v.extract::<String>().map_err(|_| {
                bad_arg(
                    "live",
                    "pass True, False or an address such as '127.0.0.1:8090'",
                )
            })?),
        };
        let out = Outputs {
            fast,
            record,
            force: overwrite,
            plots: None,
            command_line: "armcore.Session.simulated()".to_owned(),
            live,
        };
        let model = model_or_dtu(model);
        #[allow(unused_mut, reason = "the scene is set only with the vision part")]
        let mut session = Session::open(
            &model,
            &TargetSpec::default(),
            &out,
            "session",
            String::new(),
        )
        .map_err(err)?;
        #[cfg(feature = "vision")]
        if candies > 0 {
            let scene = arm::tasks::probe::ProbeTask {
                seed,
                candies,
                ..arm::tasks::probe::ProbeTask::default()
            };
            let scene = scene
                .validate()
                .map_err(|e| bad_arg("candies", format!("{e:#}")))?;
            session.set_scene(arm::tasks::probe::random_scene(&scene).map_err(err)?);
        }
        #[cfg(not(feature = "vision"))]
        let _ = (seed, candies);
        Ok(PySession {
            inner: Some(session),
        })
    }

    /// Move to the configuration `q` (4,) rad; returns the measured configuration (4,).
    fn move_to<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let q = Joints::from(one_row::<4>(q, "q", "q must be one configuration (4,)")?);
        let m = self.session()?.move_to(&q).map_err(err)?;
        joints_out(py, &m)
    }

    /// Move the stylus tip to `point` (3,) m with the stylus at `pitch` rad (0 horizontal,
    /// -pi/2 down); returns the measured configuration (4,). Refused, with the reason,
    /// when out of reach, outside the limits or through the table (nothing moves).
    #[pyo3(signature = (point, pitch=0.0))]
    fn move_tip<'py>(
        &mut self,
        py: Python<'py>,
        point: &Bound<'py, PyAny>,
        pitch: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let p = Vector3::from(one_row::<3>(point, "point", "point must be (3,) m")?);
        if !pitch.is_finite() {
            return Err(bad_arg("pitch", "must be a finite angle in rad"));
        }
        let m = self.session()?.move_tip(&p, pitch).map_err(err)?;
        joints_out(py, &m)
    }

    /// Touch the table at `table_xy` (2,) m and lift again; returns a dict: pitch_rad,
    /// tip_m (the measured tip at the touch), error_mm.
    fn touch<'py>(
        &mut self,
        py: Python<'py>,
        table_xy: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let xy = one_row::<2>(table_xy, "table_xy", "table_xy must be (2,) m")?;
        let t = self.session()?.touch(xy).map_err(err)?;
        to_py(py, &t)
    }

    /// The camera's optical frame at the measured pose, (4, 4) (OpenCV convention).
    fn camera_pose<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let p = self.session()?.camera_pose().map_err(err)?;
        let mut out = [0.0; 16];
        pose_into(&p, &mut out);
        small_array(py, &[4, 4], &out)
    }

    /// The camera image at the present pose, (H, W, 3) uint8 BGR (rendered from the
    /// session's scene).
    #[cfg(feature = "vision")]
    fn look<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let img = self.session()?.look().map_err(err)?;
        crate::vision::image_to_numpy(py, img)
    }

    /// Draw pen marks on the simulated table (what `look` shows besides the candies): a
    /// list of dicts, each `{"line": {"points_m": (N, 2), "width_m": w}}` or
    /// `{"ring": {"centre_m": (2,), "radius_m": r, "width_m": w}}` (m). Replaces the marks
    /// drawn before.
    #[cfg(feature = "vision")]
    fn draw(&mut self, marks: &Bound<'_, PyAny>) -> PyResult<()> {
        let value = crate::tasks::json_of(marks, "marks")?;
        let marks: Vec<arm_vision::marks::Mark> =
            serde_json::from_value(value).map_err(|e| bad_arg("marks", e))?;
        self.session()?
            .set_marks(marks)
            .map_err(|e| bad_arg("marks", format!("{e:#}")))
    }

    /// Trace the table path `points` ((N, 2) m, in order) with the stylus touching the
    /// table at `speed` m/s (constant, ramped at the ends): above the start, down, along,
    /// up again. Returns a dict: pitch_rad, tips_m (the measured tip of every cycle along
    /// the path, a list of (x, y, z) m).
    #[cfg(feature = "vision")]
    #[pyo3(signature = (points, speed=0.02))]
    fn trace<'py>(
        &mut self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
        speed: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !(speed.is_finite() && (0.001..=0.1).contains(&speed)) {
            return Err(bad_arg("speed", "must be between 0.001 and 0.1 m/s"));
        }
        let r = crate::convert::rows::<2>(points, "points")?;
        let pts: Vec<nalgebra::Point2<f64>> = (0..r.n)
            .map(|i| nalgebra::Point2::from(r.row::<2>(i)))
            .collect();
        let s = self.session()?;
        let from = s.goal().map_err(err)?;
        let z = s.table_z;
        let t = arm::tasks::trace::trace_on(
            s,
            &pts,
            z,
            speed,
            &arm::tasks::spec::Tracking::default(),
            &from,
        )
        .map_err(err)?;
        to_py(py, &t)
    }

    /// The measured configuration (4,) rad.
    fn positions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.session()?.read().map_err(err)?;
        joints_out(py, &m.position)
    }

    /// End the run: close the recording, the arm to its rest pose, torque off. Closing
    /// twice does nothing.
    fn close(&mut self) -> PyResult<()> {
        match self.inner.take() {
            Some(s) => s.end(Ok(())).map_err(err),
            None => Ok(()),
        }
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_exc))]
    fn __exit__(&mut self, _exc: &Bound<'_, PyTuple>) -> PyResult<bool> {
        self.close()?;
        Ok(false)
    }
}

/// Register the class.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySession>()
}
