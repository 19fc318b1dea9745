//! One module per `arm-cli` subcommand group: argument structs (clap) and `run` functions.

pub mod circle;
pub mod detect;
pub mod kin;
pub mod model;
pub mod urdf;
pub mod motion;
pub mod hw;
pub mod probe;
pub mod report;
pub mod vision;
