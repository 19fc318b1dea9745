//! Recordings exported as a LeRobotDataset v3.0 (`arm::lerobot`).

use std::path::PathBuf;

use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use crate::errors::{ArmError, bad_arg};
use crate::tasks::to_py;

create_exception!(
    armcore,
    ExportError,
    ArmError,
    "A recording could not be exported (missing or damaged file, recordings that do not go together, an output folder in use); the message says what to do."
);

/// A `str` or `os.PathLike` as a path, or a `ValueError` naming `name`.
fn path_of(v: &Bound<'_, PyAny>, name: &str) -> PyResult<PathBuf> {
    if !(v.is_instance_of::<PyString>() || v.hasattr("__fspath__")?) {
        return Err(bad_arg(name, "pass a str or os.PathLike path"));
    }
    let p = v.py().import("os")?.call_method1("fspath", (v,))?;
    p.extract::<String>()
        .map(PathBuf::from)
        .map_err(|_| bad_arg(name, "pass a str path (not bytes)"))
}

/// Export MCAP `recordings` (one path or a list, in episode order) as a LeRobotDataset
/// v3.0 in the folder `out_dir` (as `arm-cli export lerobot`): `fps` frames per second
/// (default: the recordings' own rate), `force` replaces a folder that is not empty,
/// `video=False` leaves the camera out. Returns a dict: out_dir, fps, episodes, frames,
/// tasks, bytes, video (the feature name or None), action_source (per episode:
/// "commands" or "state"), notes (what was left out and why).
#[pyfunction]
#[pyo3(signature = (out_dir, recordings, fps=None, *, force=false, video=true, robot_type="dtu_arm_ax12"))]
pub fn export_lerobot<'py>(
    py: Python<'py>,
    out_dir: &Bound<'py, PyAny>,
    recordings: &Bound<'py, PyAny>,
    fps: Option<i64>,
    force: bool,
    video: bool,
    robot_type: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let out = path_of(out_dir, "out_dir")?;
    let recs: Vec<PathBuf> =
        if recordings.is_instance_of::<PyList>() || recordings.is_instance_of::<PyTuple>() {
            recordings
                .try_iter()?
                .map(|r| path_of(&r?, "recordings"))
                .collect::<PyResult<_>>()?
        } else {
            vec![path_of(recordings, "recordings")?]
        };
    if recs.is_empty() {
        return Err(bad_arg("recordings", "give one or more MCAP files"));
    }
    let fps = match fps {
        None => None,
        Some(f) if (1..=i64::from(u32::MAX)).contains(&f) => Some(f as u32),
        Some(f) => {
            return Err(bad_arg(
                "fps",
                format!("must be a whole number of frames per second >= 1, not {f}"),
            ));
        }
    };
    let opts = arm::lerobot::ExportOptions {
        fps,
        force,
        video,
        robot_type: robot_type.to_owned(),
    };
    let result = py.detach(|| {
        std::panic::catch_unwind(|| arm::lerobot::export(&out, &recs, &opts)).unwrap_or_else(|_| {
            Err(anyhow::anyhow!(
                "the export failed unexpectedly (a bug: please report it)"
            ))
        })
    });
    let s = result.map_err(|e| ExportError::new_err(arm::cmd::error_line(&e)))?;
    Ok(to_py(py, &s)?.cast_into::<PyDict>()?)
}

/// Register the functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_types!(m, ExportError);
    add_functions!(m, export_lerobot);
    Ok(())
}
