//! The app's tasks: the circle (problems 3-10 run on an arm, optionally recorded to MCAP)
//! and the probe (problem 11b: look, detect, back-project, touch), with model files.

use std::path::PathBuf;

use arm::model_file::{load_model, write_model};
#[cfg(feature = "vision")]
use arm::tasks::probe::{ProbeReport, ProbeTask, probe};
use arm::tasks::run_circle::{RunSummary, execute};
use arm::tasks::spec::{CircleTask, Outputs, TargetSpec, ValidCircle};
use arm_core::ArmModel;
use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use serde::Serialize;
use serde::de::DeserializeOwned;

#[cfg(feature = "vision")]
use crate::convert::new_array;
use crate::convert::small_array;
use crate::errors::{ArmError, bad_arg};
use crate::model::{PyArmModel, model_or_dtu};

create_exception!(
    armcore,
    ModelFileError,
    ArmError,
    "A model file could not be read or is invalid; the message names the field."
);

fn task_err(e: anyhow::Error) -> PyErr {
    ArmError::new_err(format!("{e:#}"))
}

/// A task from Python: `None` (the default), a dict of its fields (nested dicts for the
/// tables), or the path (str or `os.PathLike`) of a TOML file. Unknown fields are refused, naming them.
fn task_from<T: DeserializeOwned + serde::Serialize + Default>(
    task: Option<&Bound<'_, PyAny>>,
) -> PyResult<T> {
    let Some(task) = task else {
        return Ok(T::default());
    };
    if task.is_instance_of::<PyString>() || task.hasattr("__fspath__")? {
        let path = task.py().import("os")?.call_method1("fspath", (task,))?;
        let p = PathBuf::from(path.extract::<String>()?);
        return arm::tasks::spec::load(&p).map_err(|e| bad_arg("task", format!("{e:#}")));
    }
    if !task.is_instance_of::<PyDict>() {
        return Err(bad_arg(
            "task",
            "pass a dict of the task's fields or a TOML file's path",
        ));
    }
    let value = json_of(task, "")?;
    serde_json::from_value(value).map_err(|e| bad_arg("task", e))
}

/// A Python value of a task dict as JSON: dicts, lists, tuples and numpy arrays, numbers
/// (numpy's too), strings, bools, None. A value that is no number, or a number that is
/// not finite, is refused naming its field (`path`).
pub(crate) fn json_of(v: &Bound<'_, PyAny>, path: &str) -> PyResult<serde_json::Value> {
    use serde_json::Value;
    let field = |p: &str| {
        if p.is_empty() {
            "the task".to_owned()
        } else {
            p.to_owned()
        }
    };
    if v.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut m = serde_json::Map::new();
        for (k, x) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                bad_arg("task", format!("{}: field names are strings", field(path)))
            })?;
            let sub = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            m.insert(key, json_of(&x, &sub)?);
        }
        return Ok(Value::Object(m));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract()?));
    }
    if v.is_instance_of::<pyo3::types::PyBool>() {
        return Ok(Value::Bool(v.extract()?));
    }
    // numpy arrays and scalars: their Python values.
    if v.hasattr("tolist")?
        && !v.is_instance_of::<pyo3::types::PyInt>()
        && !v.is_instance_of::<pyo3::types::PyFloat>()
    {
        return json_of(&v.call_method0("tolist")?, path);
    }
    if v.is_instance_of::<pyo3::types::PyList>() || v.is_instance_of::<pyo3::types::PyTuple>() {
        return v
            .try_iter()?
            .enumerate()
            .map(|(i, x)| json_of(&x?, &format!("{}[{i}]", field(path))))
            .collect::<PyResult<_>>()
            .map(Value::Array);
    }
    if v.is_instance_of::<pyo3::types::PyInt>() {
        if let Ok(i) = v.extract::<i64>() {
            return Ok(Value::from(i));
        }
    }
    match v.extract::<f64>() {
        Ok(x) if x.is_finite() => Ok(Value::from(x)),
        Ok(x) => Err(bad_arg(
            "task",
            format!("{} is {x}; give a finite number", field(path)),
        )),
        Err(_) => Err(bad_arg(
            "task",
            format!(
                "{} is of type {}, which a task cannot hold; give a number, a string, a list or a dict",
                field(path),
                v.get_type().name()?
            ),
        )),
    }
}

/// A value as a Python object (through JSON): dicts, lists, numbers, strings.
pub(crate) fn to_py<'py>(py: Python<'py>, value: &impl Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| ArmError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

fn summary_dict<'py>(
    py: Python<'py>,
    s: &RunSummary,
    task: &ValidCircle,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("task", to_py(py, task.task())?)?;
    set_fields!(d, s; target, cycles, planned_cycles, interrupted, trajectory_time_s, wall_time_s);
    d.set_item(
        "max_joint_error_rad",
        small_array(py, &[4], &s.max_joint_error_rad)?,
    )?;
    d.set_item(
        "rms_joint_error_rad",
        small_array(py, &[4], &s.rms_joint_error_rad)?,
    )?;
    set_fields!(
        d,
        s;
        max_tip_error_mm,
        rms_tip_error_mm,
        max_circle_error_mm,
        lead_ms,
        tracking_gain,
        final_correction_rad,
        recording,
    );
    Ok(d)
}

/// Where a task from Python runs: the model, the arm (the one on `port`, else the
/// simulated arm, on the simulator's virtual clock), and what it writes: the recording
/// `record` when given. It runs fast.
struct Runner {
    model: ArmModel,
    spec: TargetSpec,
    out: Outputs,
}

impl Runner {
    /// `command_line` names the run in the recording.
    fn new(
        model: Option<&Bound<'_, PyArmModel>>,
        record: Option<String>,
        overwrite: bool,
        port: Option<String>,
        calibration: Option<String>,
        protocol: u8,
        command_line: &str,
    ) -> PyResult<Self> {
        let spec = TargetSpec {
            port,
            calibration: calibration.map(PathBuf::from),
            protocol,
            ..TargetSpec::default()
        };
        spec.validate().map_err(|e| bad_arg("protocol", e))?;
        let out = Outputs {
            fast: true,
            record: record.map(PathBuf::from),
            force: overwrite,
            plots: None,
            command_line: command_line.to_owned(),
            live: None,
        };
        Ok(Runner {
            model: model_or_dtu(model),
            spec,
            out,
        })
    }

    /// Run `task` (model, arm, outputs) without the GIL; its errors as `ArmError`.
    fn run<R: Send>(
        &self,
        py: Python<'_>,
        task: impl FnOnce(&ArmModel, &TargetSpec, &Outputs) -> anyhow::Result<R> + Send,
    ) -> PyResult<R> {
        py.detach(|| task(&self.model, &self.spec, &self.out))
            .map_err(task_err)
    }
}

/// A task that does not validate, as a `ValueError` naming `task`.
fn bad_task(e: impl std::fmt::Display) -> PyErr {
    bad_arg("task", format!("{e:#}"))
}

/// Run the circle task (problems 3-10) on the simulated arm (or the arm on `port`), on the
/// simulator's virtual clock, recording to the MCAP file `record` when given (an existing file is refused unless
/// `overwrite`). `task` is a
/// dict of the task's settings (as `arm-cli circle --task FILE` reads: knots, interpolant,
/// samples, payload_n, pitch_rad, centre_mm, radius_mm, points, timing={...},
/// tracking={...}) or a TOML file's path; the default is the assignment's. Returns a dict:
/// task (every setting, as run), target, cycles, planned_cycles, interrupted,
/// trajectory_time_s, wall_time_s, max/rms_joint_error_rad (4,), max/rms_tip_error_mm,
/// max_circle_error_mm, lead_ms, tracking_gain, final_correction_rad, recording.
#[pyfunction]
#[pyo3(signature = (*, task=None, record=None, overwrite=false, port=None, calibration=None, protocol=1, model=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "keyword arguments of the Python API"
)]
pub fn run_circle<'py>(
    py: Python<'py>,
    task: Option<&Bound<'py, PyAny>>,
    record: Option<String>,
    overwrite: bool,
    port: Option<String>,
    calibration: Option<String>,
    protocol: u8,
    model: Option<&Bound<'py, PyArmModel>>,
) -> PyResult<Bound<'py, PyDict>> {
    let task = task_from::<CircleTask>(task)?
        .validate()
        .map_err(bad_task)?;
    let runner = Runner::new(
        model,
        record,
        overwrite,
        port,
        calibration,
        protocol,
        "armcore.run_circle()",
    )?;
    let s = runner.run(py, |m, spec, out| execute(m, &task, spec, out))?;
    summary_dict(py, &s, &task)
}

#[cfg(feature = "vision")]
/// Run the probe task (problem 11b) on a seeded synthetic scene with the simulated arm
/// (or the arm on `port`): plan views, detect and back-project the red candies, touch
/// each, recording to the MCAP file `record` when given (camera images, annotations,
/// joints and frames; an existing file is refused unless `overwrite`). `task` is a dict of the probe task's settings (seed, candies,
/// red_fraction, table_z, camera_height, approach, hold, sector={...}; SI units) or a TOML
/// file's path; `seed` and `candies` override it. Returns a dict: task (as run), seed,
/// candies, reds, views, located (K, 3) m, touches (T, 3) target m, touch_tips (T, 3) m,
/// hits (T,) bool, touch_errors_mm (T,), missed (M, 3) m, wrong, max_error_mm,
/// mean_error_mm.
#[pyfunction]
#[pyo3(signature = (*, task=None, seed=None, candies=None, record=None, overwrite=false, port=None, calibration=None, protocol=1, model=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "keyword arguments of the Python API"
)]
pub fn run_probe<'py>(
    py: Python<'py>,
    task: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
    candies: Option<usize>,
    record: Option<String>,
    overwrite: bool,
    port: Option<String>,
    calibration: Option<String>,
    protocol: u8,
    model: Option<&Bound<'py, PyArmModel>>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut t = task_from::<ProbeTask>(task)?;
    if let Some(s) = seed {
        t.seed = s;
    }
    if let Some(c) = candies {
        t.candies = c;
    }
    let t = t.validate().map_err(bad_task)?;
    let runner = Runner::new(
        model,
        record,
        overwrite,
        port,
        calibration,
        protocol,
        "armcore.run_probe()",
    )?;
    let r = runner.run(py, |m, spec, out| probe(m, &t, spec, out, None))?;
    probe_dict(py, &r, &t)
}

#[cfg(feature = "vision")]
fn probe_dict<'py>(
    py: Python<'py>,
    r: &ProbeReport,
    task: &ProbeTask,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("task", to_py(py, task)?)?;
    set_fields!(d, r; seed, candies, reds, views);
    let k = r.located.len();
    d.set_item(
        "located",
        new_array(
            py,
            &[k, 3],
            r.located.iter().flat_map(|l| l.position).collect(),
        )?,
    )?;
    let t = r.touches.len();
    d.set_item(
        "touches",
        new_array(
            py,
            &[t, 3],
            r.touches.iter().flat_map(|x| x.target).collect(),
        )?,
    )?;
    d.set_item(
        "touch_tips",
        new_array(py, &[t, 3], r.touches.iter().flat_map(|x| x.tip).collect())?,
    )?;
    d.set_item(
        "hits",
        r.touches.iter().map(|x| x.hit).collect::<Vec<bool>>(),
    )?;
    d.set_item(
        "touch_errors_mm",
        new_array(py, &[t], r.touches.iter().map(|x| x.error_mm).collect())?,
    )?;
    let mm = r.missed.len();
    d.set_item(
        "missed",
        new_array(py, &[mm, 3], r.missed.iter().flat_map(|x| x.1).collect())?,
    )?;
    set_fields!(d, r; wrong, max_error_mm, mean_error_mm);
    Ok(d)
}

/// Load a model file (TOML, unit-suffixed keys; see `arm-cli model`), or the built-in
/// DTU arm for `None`.
#[pyfunction]
#[pyo3(signature = (path=None))]
pub fn load_model_file(path: Option<String>) -> PyResult<PyArmModel> {
    let p = path.map(PathBuf::from);
    load_model(p.as_deref())
        .map(|inner| PyArmModel { inner })
        .map_err(|e| ModelFileError::new_err(e.to_string()))
}

/// The TOML text of a model file for `model` (default: the DTU arm).
#[pyfunction]
#[pyo3(signature = (model=None, *, name=None))]
pub fn model_file_text(model: Option<&Bound<'_, PyArmModel>>, name: Option<String>) -> String {
    write_model(&model_or_dtu(model), name.as_deref())
}

/// Validate `task` (a dict or a TOML file's path, as `task_from` reads it) as a `T`, then
/// run it with `runner`; its output as Python objects.
fn run_named<'py, T>(
    py: Python<'py>,
    task: Option<&Bound<'py, PyAny>>,
    runner: &Runner,
) -> PyResult<Bound<'py, PyAny>>
where
    T: arm::session::Task + Sync,
    T::Output: Send,
{
    let t = task_from::<T>(task)?;
    arm::session::Task::validate(&t, &runner.model).map_err(bad_task)?;
    let r = runner.run(py, |m, spec, out| arm::session::run_task(m, &t, spec, out))?;
    to_py(py, &r)
}

/// The tasks [`run_task`] runs by name (one line each: the Python list of tasks).
const TASKS: &str = "move, circle, teach, replay, follow, trace, rings";

/// Run the task `name` (one of "move", "circle", "teach", "replay", "follow", "trace",
/// "rings") as its `arm-cli`
/// command runs it, on the simulated arm (or the arm on `port`) on the simulator's virtual
/// clock, recording to the MCAP file `record` when given (an existing file only with `overwrite`). `task` is a dict of the task's
/// settings (the fields of its TOML file) or a TOML file's path; the default is the
/// task's. Returns the task's report as a dict (the fields of `arm-cli NAME --json`).
#[pyfunction]
#[pyo3(signature = (name, *, task=None, record=None, overwrite=false, port=None, calibration=None, protocol=1, model=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "keyword arguments of the Python API"
)]
pub fn run_task<'py>(
    py: Python<'py>,
    name: &str,
    task: Option<&Bound<'py, PyAny>>,
    record: Option<String>,
    overwrite: bool,
    port: Option<String>,
    calibration: Option<String>,
    protocol: u8,
    model: Option<&Bound<'py, PyArmModel>>,
) -> PyResult<Bound<'py, PyAny>> {
    let cmd = format!("armcore.run_task({name:?})");
    let runner = Runner::new(model, record, overwrite, port, calibration, protocol, &cmd)?;
    match name {
        "move" => run_named::<arm::tasks::spec::MoveTask>(py, task, &runner),
        "circle" => run_named::<CircleTask>(py, task, &runner),
        "teach" => run_named::<arm::tasks::teach::TeachTask>(py, task, &runner),
        "replay" => run_named::<arm::tasks::replay::ReplayTask>(py, task, &runner),
        "follow" => run_named::<arm::tasks::follow::FollowTask>(py, task, &runner),
        #[cfg(feature = "vision")]
        "trace" => run_named::<arm::tasks::trace::TraceTask>(py, task, &runner),
        #[cfg(feature = "vision")]
        "rings" => run_named::<arm::tasks::rings::RingsTask>(py, task, &runner),
        _ => Err(bad_arg(
            "name",
            format!(
                "{name:?} is no task; use one of {TASKS} (trace and rings need the vision part)"
            ),
        )),
    }
}

/// Register the functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_types!(m, ModelFileError);
    add_functions!(m, run_circle, run_task, load_model_file, model_file_text);
    #[cfg(feature = "vision")]
    m.add_function(wrap_pyfunction!(run_probe, m)?)?;
    Ok(())
}
