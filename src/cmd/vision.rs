//! The commands that need OpenCV (`probe`, `report`, `detect`) run in the sibling binary
//! `arm-cli-vision`, so that `arm-cli` itself does not load OpenCV's shared libraries
//! (Debian's pull in about 140, which costs a tenth of a second at every start).

use anyhow::{Context, Result};

/// The sibling binary's name.
pub const VISION_BIN: &str = "arm-cli-vision";

/// Hand the whole command line over to `arm-cli-vision` (same folder as this binary):
/// on Unix the process is replaced (signals and the exit code behave as if it were one
/// program), elsewhere it is run and waited for.
pub fn delegate() -> Result<()> {
    let exe = std::env::current_exe().context("cannot find arm-cli's own path")?;
    let name = if cfg!(windows) {
        format!("{VISION_BIN}.exe")
    } else {
        VISION_BIN.to_owned()
    };
    let sibling = exe.with_file_name(name);
    if !sibling.exists() {
        anyhow::bail!(
            "{} is missing; build the whole package (cargo build --bins) so that it sits beside arm-cli",
            sibling.display()
        );
    }
    let mut cmd = std::process::Command::new(&sibling);
    cmd.args(std::env::args_os().skip(1));
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt as _;
        let err = cmd.exec();
        Err(err).with_context(|| format!("cannot run {}", sibling.display()))
    }
    #[cfg(not(unix))]
    {
        let status = cmd
            .status()
            .with_context(|| format!("cannot run {}", sibling.display()))?;
        std::process::exit(status.code().unwrap_or(1));
    }
}
