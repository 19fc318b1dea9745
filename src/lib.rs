//! The arm toolkit's application layer: the tasks behind `arm-cli`.
#![warn(missing_docs)]

pub mod tasks;
