//! `arm-cli arms`: the named arm profiles under the user's configuration directory.

use anyhow::{Result, bail};
use arm_hw::arm::Calibration;

use crate::cmd::hw::ProtocolArg;
use crate::profile;

/// `arm-cli arms`: list the arm profiles, or make one.
#[derive(clap::Args, Debug)]
pub struct ArmsArgs {
    /// Make a profile of this name with the course arm's defaults (then `arm-cli setup
    /// --arm NAME`, and `arm-cli calibrate joints --calibration FILE --out FILE` with the
    /// profile's file, which this prints).
    #[arg(long, value_name = "NAME")]
    pub new: Option<String>,
    /// With --new: the protocol (1: AX-12A, 2: XL430-W250).
    #[arg(long, value_enum, default_value = "1")]
    pub protocol: ProtocolArg,
    /// With --new: the arm's serial port (better: a stable name from `arm-cli ports --udev-rule`).
    #[arg(long)]
    pub port: Option<String>,
}

/// Run `arm-cli arms`.
///
/// # Errors
/// The profile exists already; the directory cannot be read or written.
pub fn run(args: &ArmsArgs) -> Result<()> {
    if let Some(name) = &args.new {
        let p = profile::path(name)?;
        if p.exists() {
            bail!(
                "the arm profile {name:?} exists already ({}); edit it, or pick another name",
                p.display()
            );
        }
        let mut cal = Calibration::course(args.protocol.into());
        cal.port.clone_from(&args.port);
        profile::save(&p, &cal)?;
        println!("made {} ({name})", p.display());
        println!(
            "next: `arm-cli setup --arm {name}`, then `arm-cli calibrate joints --calibration {f} --out {f}`",
            f = p.display()
        );
        return Ok(());
    }
    let all = profile::list()?;
    if all.is_empty() {
        println!(
            "no arm profiles in {}; make one with `arm-cli arms --new lab-3`",
            profile::dir()?.display()
        );
        return Ok(());
    }
    println!(
        "{:<16} {:<9} {:>8}  {:<14} port",
        "name", "protocol", "baud", "IDs"
    );
    for l in &all {
        match &l.calibration {
            Ok(c) => println!(
                "{:<16} {:<9} {:>8}  {:<14} {}",
                l.name,
                c.protocol.to_string(),
                c.baud,
                format!("{:?}", c.ids()),
                c.port.as_deref().unwrap_or("-")
            ),
            Err(e) => println!("{:<16} unreadable: {e}", l.name),
        }
    }
    Ok(())
}
