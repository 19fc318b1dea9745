//! `arm-cli ports`: the serial adapters, which of them has the arm, the FTDI latency
//! timer and a udev rule; and `--port auto` / `ARM_PORT` for every command.

use anyhow::{Result, bail};
use arm_hw::arm::Calibration;
use arm_hw::ports::{self, PortInfo};

use crate::cmd::args::ProfileArgs;

/// The environment variable naming the default port.
pub const PORT_ENV: &str = "ARM_PORT";

/// `arm-cli ports`.
#[derive(clap::Args, Debug)]
pub struct PortsArgs {
    /// The arm: a profile, a calibration file, or the protocol of the course arm.
    #[command(flatten)]
    pub profile: ProfileArgs,
    /// Set the latency timer of FTDI adapters to 1 ms (needs write access to sysfs).
    #[arg(long)]
    pub fix_latency: bool,
    /// Print a udev rule for the adapter that has the arm (stable name, 1 ms latency timer).
    #[arg(long)]
    pub udev_rule: bool,
    /// Install that rule as /etc/udev/rules.d/99-armkit.rules (needs root).
    #[arg(long)]
    pub install_udev: bool,
    /// The stable name the rule gives the adapter (/dev/NAME).
    #[arg(long, default_value = "arm")]
    pub link: String,
}

/// The adapters that answer with `cal`'s servo IDs, with the IDs that answered.
fn with_arm(cal: &Calibration) -> Vec<(PortInfo, Result<Vec<u8>, String>)> {
    ports::list()
        .into_iter()
        .map(|p| {
            let r = ports::answering(&p.path, cal.baud, cal.protocol, &cal.ids())
                .map_err(|e| e.to_string());
            (p, r)
        })
        .collect()
}

/// The port to use: `auto` picks the adapter whose servos answer with the arm's IDs (and
/// says which); nothing given falls back to `$ARM_PORT`, then the profile's port.
///
/// # Errors
/// `auto` finds no adapter, or several, with the arm.
pub fn resolve(port: Option<&str>, cal: &Calibration) -> Result<Option<String>> {
    let given = port
        .map(str::to_owned)
        .or_else(|| std::env::var(PORT_ENV).ok().filter(|s| !s.is_empty()))
        .or_else(|| cal.port.clone());
    if given.as_deref() != Some("auto") {
        return Ok(given);
    }
    let all = with_arm(cal);
    let hits: Vec<&PortInfo> = all
        .iter()
        .filter(|(_, r)| r.as_ref().is_ok_and(|ids| !ids.is_empty()))
        .map(|(p, _)| p)
        .collect();
    match hits.as_slice() {
        [one] => {
            eprintln!("--port auto: the arm answers on {}", one.path);
            Ok(Some(one.path.clone()))
        }
        [] => bail!(
            "--port auto: no serial adapter answers with servo IDs {:?} at {} bps ({} adapter(s) tried); `arm-cli ports` shows them, `arm-cli doctor --port DEV` tells why",
            cal.ids(),
            cal.baud,
            all.len()
        ),
        more => bail!(
            "--port auto: servos answer on {} adapters ({}); pick one with --port",
            more.len(),
            more.iter()
                .map(|p| p.path.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn usb(p: &PortInfo) -> String {
    match (p.vid, p.pid) {
        (Some(v), Some(d)) => format!(
            "USB {v:04x}:{d:04x} {} {} serial {}",
            p.manufacturer.as_deref().unwrap_or("-"),
            p.product.as_deref().unwrap_or("-"),
            p.serial.as_deref().unwrap_or("-")
        ),
        _ => "not USB".to_owned(),
    }
}

/// Run `arm-cli ports`.
///
/// # Errors
/// An invalid profile; the udev rule cannot be installed.
pub fn run(args: &PortsArgs) -> Result<()> {
    let cal = args.profile.calibration()?;
    let all = with_arm(&cal);
    if all.is_empty() {
        println!(
            "no serial ports found; plug the USB adapter in (U2D2, USB2Dynamixel), then `ls /dev/ttyUSB* /dev/ttyACM*`"
        );
        return Ok(());
    }
    let mut arm_port = None;
    for (p, answer) in &all {
        let servos = match answer {
            Ok(ids) if ids.is_empty() => "no servo of the arm answers".to_owned(),
            Ok(ids) => {
                arm_port.get_or_insert(p.clone());
                format!("servo IDs {ids:?} answer")
            }
            Err(e) if e.contains("Permission denied") => format!(
                "no permission: `sudo usermod -aG dialout $USER`, then log out and in ({e})"
            ),
            Err(e) => format!("cannot open: {e}"),
        };
        let lt = arm_hw::transport::ftdi_latency_timer_ms(&p.path)
            .map_or_else(String::new, |ms| format!(", latency timer {ms} ms"));
        println!("{}  {}{lt}  {servos}", p.path, usb(p));
        if args.fix_latency && p.is_ftdi() {
            match ports::set_latency_timer(&p.path, 1) {
                Ok(()) => println!(
                    "  latency timer set to 1 ms (until unplugged; the udev rule makes it stick)"
                ),
                Err(e) => println!("  {e}"),
            }
        }
    }
    if args.udev_rule || args.install_udev {
        let Some(p) = arm_port.or_else(|| all.first().map(|(p, _)| p.clone())) else {
            bail!("no adapter to write a rule for");
        };
        let rule = ports::udev_rule(&p, &args.link);
        if args.install_udev {
            let f = "/etc/udev/rules.d/99-armkit.rules";
            std::fs::write(f, &rule).map_err(|e| {
                anyhow::anyhow!(
                    "cannot write {f}: {e}; run `arm-cli ports --udev-rule | sudo tee {f}` instead"
                )
            })?;
            println!(
                "installed {f}; run `sudo udevadm control --reload-rules && sudo udevadm trigger`, then use --port /dev/{}",
                args.link
            );
        } else {
            print!("{rule}");
        }
    }
    Ok(())
}
