//! arm-vision's integration tests (one binary): detection cases, camera geometry,
//! calibration, capture, the 200-scene statistics and the real photos.

mod calibration;
mod colours;
mod common;
mod detection;
mod geometry;
mod photos;
mod statistics;
mod surfaces;
