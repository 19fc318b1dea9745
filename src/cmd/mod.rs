//! One module per `arm-cli` subcommand group: argument structs (clap) and `run` functions.

pub mod args;
pub mod arms;
pub mod circle;
#[cfg(feature = "vision")]
pub mod detect;
pub mod doctor;
#[cfg(feature = "lerobot")]
pub mod export;
pub mod follow;
pub mod hw;
pub mod kin;
pub mod live;
pub mod model;
pub mod motion;
pub mod ports;
#[cfg(feature = "vision")]
pub mod probe;
pub mod recover;
#[cfg(feature = "vision")]
pub mod report;
#[cfg(feature = "vision")]
pub mod rings;
pub mod setup;
pub mod task;
pub mod teach;
#[cfg(feature = "vision")]
pub mod trace;
pub mod urdf;

/// An error and its causes on one line, `a: b: c`, leaving out a cause whose text the
/// message before it already contains (errors that print their source themselves).
#[must_use]
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = e.to_string();
    let mut last = line.clone();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !last.contains(&text) {
            line.push_str(": ");
            line.push_str(&text);
        }
        last = text;
    }
    line
}

#[cfg(test)]
mod tests {
    use super::error_line;
    use anyhow::Context;

    #[test]
    fn causes_already_in_the_message_are_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read x.toml: {source}")]
        struct Read {
            source: std::io::Error,
        }
        let e: anyhow::Result<()> = Err(Read { source: io }.into());
        let e = e.context("loading the arm").unwrap_err();
        assert_eq!(
            error_line(&e),
            "loading the arm: cannot read x.toml: no such file"
        );
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_line(&plain), "outer: inner");
    }
}
