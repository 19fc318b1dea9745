//! End-to-end tests of the `arm-cli` binary (one test binary, modules below).

mod app;
mod docs;
#[cfg(feature = "lerobot")]
mod export;
mod follow;
mod hostile;
mod kinematics;
mod marks;
mod real;
mod soak;
mod tasks;
mod teach;
mod validation;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Run `arm-cli` with arguments.
pub fn arm_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_arm-cli"))
        .args(args)
        .output()
        .expect("arm-cli runs")
}

/// Run `arm-cli`, require success, parse its stdout as JSON.
pub fn arm_cli_json(args: &[&str]) -> serde_json::Value {
    let out = arm_cli(args);
    assert!(
        out.status.success(),
        "arm-cli {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// The project's `shared/` folder.
pub fn shared_dir() -> PathBuf {
    std::env::var("ARM_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"))
}

/// Parse `shared/vectors/NAME`.
pub fn vectors(name: &str) -> serde_json::Value {
    let p = shared_dir().join("vectors").join(name);
    serde_json::from_str(&std::fs::read_to_string(&p).expect("shared vectors readable"))
        .expect("valid JSON")
}
