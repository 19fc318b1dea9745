//! The tasks behind the commands, as plain functions returning serialisable results.

pub mod circle;
