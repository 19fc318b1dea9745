//! One module per `arm-cli` subcommand group: argument structs (clap) and `run` functions.

pub mod circle;
pub mod detect;
pub mod hw;
pub mod kin;
pub mod model;
pub mod motion;
pub mod probe;
pub mod report;
pub mod urdf;
pub mod vision;
