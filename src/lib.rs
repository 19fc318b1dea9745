//! The arm toolkit's application layer: the commands behind `arm-cli` and the tasks they
//! run. `main.rs` only parses arguments.
#![warn(missing_docs)]

pub mod cmd;
pub mod files;
#[cfg(feature = "lerobot")]
pub mod lerobot;
pub mod live;
pub mod model_file;
pub mod plan;
pub mod plots;
pub mod profile;
pub mod record;
#[cfg(feature = "vision")]
pub mod report;
pub mod session;
pub mod tasks;
pub mod urdf;
