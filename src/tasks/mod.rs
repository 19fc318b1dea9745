//! The tasks behind the commands, as plain functions over validated task values
//! ([`spec`]) returning serialisable results. Nothing here knows the command line.

pub mod circle;
pub mod drive;
pub mod figures;
pub mod follow;
pub mod hand;
pub mod motion;
pub mod plan;
#[cfg(feature = "vision")]
pub mod probe;
pub mod replay;
#[cfg(feature = "vision")]
pub mod rings;
pub mod run_circle;
pub mod spec;
pub mod target;
pub mod teach;
#[cfg(feature = "vision")]
pub mod trace;
