//! arm-hw's integration tests, one binary.

mod arm;
mod bus;
mod common;
mod props;
mod sim;
mod vectors;
