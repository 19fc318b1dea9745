//! Python exception classes and the mapping from Rust errors.
//!
//! Every domain failure has its own class under `armcore.ArmError`; bad arguments (shape,
//! dtype, NaN, out-of-domain values) raise `ValueError` whose message starts with the
//! argument's name.

use arm_core::error::PointError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

create_exception!(
    armcore,
    ArmError,
    PyException,
    "Base class of every armcore domain error."
);
create_exception!(
    armcore,
    UnreachableError,
    ArmError,
    "A target lies outside the arm's workspace; `miss` says by how much (m)."
);
create_exception!(
    armcore,
    JointLimitError,
    ArmError,
    "A configuration lies outside a joint's limits; `joint` (1-based), `value`, `min`, `max` (rad)."
);
create_exception!(
    armcore,
    SingularError,
    ArmError,
    "A Jacobian is (numerically) singular; `rcond` is its reciprocal condition number."
);
create_exception!(
    armcore,
    UnsupportedModelError,
    ArmError,
    "The model's structure does not fit the requested algorithm."
);
create_exception!(
    armcore,
    NumericalError,
    ArmError,
    "A numerical routine (SVD, Cholesky, integration) broke down."
);

/// Register the exception classes in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    add_types!(
        m,
        ArmError,
        UnreachableError,
        JointLimitError,
        SingularError,
        UnsupportedModelError,
        NumericalError,
    );
    Ok(())
}

/// A miss longer than any desk-sized arm could ever be: a length given in mm, not m.
const UNIT_SLIP_MISS_M: f64 = 2.0;

/// The unreachable error's text, with a hint when the miss says the target was given in
/// millimetres (the Python API takes metres).
fn unreachable_message(e: &arm_core::Error, miss: f64) -> String {
    if miss > UNIT_SLIP_MISS_M {
        format!("{e}; positions are in metres (150 mm is 0.15): was it given in mm?")
    } else {
        e.to_string()
    }
}

/// Build an exception instance of class `E` with a message and attributes.
fn with_attrs<E: pyo3::PyTypeInfo>(
    py: Python<'_>,
    msg: String,
    attrs: &[(&str, Py<PyAny>)],
) -> PyErr {
    let err = PyErr::new::<E, _>(msg);
    let value = err.value(py);
    for (k, v) in attrs {
        if let Err(e) = value.setattr(*k, v) {
            return e;
        }
    }
    err
}

fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> Py<PyAny> {
    use pyo3::IntoPyObjectExt;
    v.into_py_any(py).unwrap_or_else(|_| py.None())
}

/// Convert an arm-core error to the matching Python exception. `index` is the batch row
/// (or path point) where it happened, if any; it prefixes the message and is set as the
/// exception's `index` attribute.
pub fn to_py(py: Python<'_>, e: arm_core::Error, index: Option<usize>) -> PyErr {
    use arm_core::Error as E;
    let prefix = |msg: String| match index {
        Some(i) => format!("row {i}: {msg}"),
        None => msg,
    };
    let idx = obj(py, index);
    match e {
        E::NonFinite { what } => PyValueError::new_err(prefix(format!(
            "{what} is not finite (NaN or infinite): pass finite numbers"
        ))),
        E::InvalidInput { what, reason } => {
            PyValueError::new_err(prefix(format!("{what}: {reason}")))
        }
        E::Unreachable { miss } => with_attrs::<UnreachableError>(
            py,
            prefix(unreachable_message(&e, miss)),
            &[("miss", obj(py, miss)), ("index", idx)],
        ),
        E::JointLimit {
            joint,
            value,
            min,
            max,
        } => with_attrs::<JointLimitError>(
            py,
            prefix(e.to_string()),
            &[
                ("joint", obj(py, joint)),
                ("value", obj(py, value)),
                ("min", obj(py, min)),
                ("max", obj(py, max)),
                ("index", idx),
            ],
        ),
        E::Singular { rcond } => with_attrs::<SingularError>(
            py,
            prefix(e.to_string()),
            &[("rcond", obj(py, rcond)), ("index", idx)],
        ),
        E::UnsupportedModel { .. } => {
            with_attrs::<UnsupportedModelError>(py, prefix(e.to_string()), &[("index", idx)])
        }
        E::AtPoint { index: i, kind } => point_to_py(py, kind, i),
        _ => with_attrs::<NumericalError>(py, prefix(e.to_string()), &[("index", idx)]),
    }
}

/// Convert the error at one point of a path.
fn point_to_py(py: Python<'_>, kind: PointError, index: usize) -> PyErr {
    let e = match kind {
        PointError::Unreachable { miss } => arm_core::Error::Unreachable { miss },
        PointError::JointLimit {
            joint,
            value,
            min,
            max,
        } => arm_core::Error::JointLimit {
            joint,
            value,
            min,
            max,
        },
        PointError::Singular { rcond } => arm_core::Error::Singular { rcond },
        PointError::Other(what) => arm_core::Error::Numerical { what },
        _ => arm_core::Error::Numerical {
            what: "unknown error at a path point",
        },
    };
    let err = to_py(py, e, None);
    let value = err.value(py);
    let msg = format!("at path point {index}: {}", value);
    // Re-create with the point in the message, keeping the class and attributes.
    let _ = value.setattr("index", index);
    let _ = value.setattr("args", (msg,));
    err
}

/// `ValueError` naming the argument.
pub fn bad_arg(name: &str, what: impl core::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{name}: {what}"))
}
