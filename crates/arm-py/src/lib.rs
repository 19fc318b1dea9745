//! Python bindings of the arm toolkit: the native module `armcore._armcore`.
//!
//! Thin wrappers: each function checks and converts its numpy arguments, releases the GIL
//! and calls the Rust crates. One configuration `(4,)` or a batch `(N, 4)` goes in, numpy
//! arrays come out; batches run in Rust, split over the cores when long. Bad arguments
//! raise `ValueError` naming the argument; domain errors raise one class each under
//! `armcore.ArmError`.
#![warn(missing_docs)]

/// Adds each named `#[pyfunction]` to the module `m`.
macro_rules! add_functions {
    ($m:expr, $($f:ident),+ $(,)?) => {
        $($m.add_function(pyo3::wrap_pyfunction!($f, $m)?)?;)+
    };
}

/// Adds each named class (an exception type) to the module `m` under its own name.
macro_rules! add_types {
    ($m:expr, $($t:ident),+ $(,)?) => {
        $($m.add(stringify!($t), $m.py().get_type::<$t>())?;)+
    };
}

/// Sets `d[field] = src.field` for each named field of `src`.
macro_rules! set_fields {
    ($d:expr, $src:expr; $($f:ident),+ $(,)?) => {
        $($d.set_item(stringify!($f), &$src.$f)?;)+
    };
}

mod convert;
mod dynamics;
mod errors;
mod export;
mod hw;
mod kin;
#[cfg(feature = "vision")]
mod marks;
mod model;
mod plan;
mod session;
mod tasks;
#[cfg(feature = "vision")]
mod vision;

use pyo3::prelude::*;

/// The native module.
#[pymodule]
fn _armcore(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    m.add_class::<model::PyArmModel>()?;
    kin::register(m)?;
    dynamics::register(m)?;
    plan::register(m)?;
    hw::register(m)?;
    #[cfg(feature = "vision")]
    vision::register(m)?;
    #[cfg(feature = "vision")]
    marks::register(m)?;
    tasks::register(m)?;
    session::register(m)?;
    export::register(m)?;
    Ok(())
}
