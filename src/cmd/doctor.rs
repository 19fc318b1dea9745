//! `arm-cli doctor` (why does my arm not work) and `arm-cli clear-alarms` (clear latched
//! servo alarms).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use arm_hw::Transport;
use arm_hw::arm::Calibration;
use arm_hw::bus::Bus;
use arm_hw::doctor::{self, Finding, Severity};
use arm_hw::sim::ServoBus;
use arm_hw::transport::SerialTransport;

use crate::cmd::args::ProfileArgs;
use crate::cmd::hw::HabitArgs;

/// Where the arm is, for doctor, clear-alarms and setup.
#[derive(clap::Args, Debug, Clone)]
pub struct ArmArgs {
    /// Serial port (`auto`: the adapter that answers; default: $ARM_PORT, then the profile's).
    #[arg(long, conflicts_with = "sim")]
    pub port: Option<String>,
    /// The simulated course arm in-process (for setup: factory-fresh servos, which the tool
    /// plugs in one at a time itself).
    #[arg(long)]
    pub sim: bool,
    /// The arm: a profile, a calibration file, or the protocol of the course arm.
    #[command(flatten)]
    pub profile: ProfileArgs,
    /// With --sim: the simulated servos' habits.
    #[command(flatten)]
    pub habits: HabitArgs,
}

/// `arm-cli doctor`.
#[derive(clap::Args, Debug)]
pub struct DoctorArgs {
    /// The arm.
    #[command(flatten)]
    pub arm: ArmArgs,
    /// Pings for the error rate and round-trip time.
    #[arg(long, default_value_t = 1000)]
    pub pings: usize,
    /// Do not turn the torque on (it holds the present pose to check directions against gravity).
    #[arg(long)]
    pub no_torque: bool,
}

/// The bus of `args` at the profile's baud rate, its name, and findings about the port.
fn open(
    args: &ArmArgs,
    cal: &Calibration,
    out: &mut Vec<Finding>,
) -> Result<(Box<dyn Transport>, String, Option<u32>)> {
    if args.sim {
        let t =
            args.habits
                .transport(cal.protocol, ServoBus::course_arm(cal.protocol), cal.baud)?;
        return Ok((Box::new(t), "the simulated arm".to_owned(), None));
    }
    let Some(port) = crate::cmd::ports::resolve(args.port.as_deref(), cal)? else {
        bail!("say where the arm is: --port DEV (or `auto`, or set ARM_PORT), or --sim");
    };
    if !std::path::Path::new(&port).exists() {
        bail!("{port} does not exist; `arm-cli ports` lists the serial adapters (plugged in?)");
    }
    let t = match SerialTransport::open(&port, cal.baud) {
        Ok(t) => t,
        Err(e) if e.to_string().contains("Permission denied") => bail!(
            "no permission to open {port}: `sudo usermod -aG dialout $USER`, then log out and in ({e})"
        ),
        Err(e) => return Err(e.into()),
    };
    out.push(Finding {
        severity: Severity::Ok,
        topic: "port".to_owned(),
        what: format!("{port} opened at {} bps", cal.baud),
        fix: String::new(),
    });
    let lt = arm_hw::transport::ftdi_latency_timer_ms(&port);
    Ok((Box::new(t), port, lt))
}

/// Run `arm-cli doctor`: print every finding with its fix; fail if any is a problem.
///
/// # Errors
/// The port cannot be opened; problems were found.
pub fn run(args: &DoctorArgs) -> Result<()> {
    let t0 = Instant::now();
    let cal = args.arm.profile.calibration()?;
    let mut findings = Vec::new();
    let (t, name, latency_timer_ms) = open(&args.arm, &cal, &mut findings)?;
    println!(
        "doctor: {name}, {} at {} bps, servo IDs {:?}",
        cal.protocol,
        cal.baud,
        cal.ids()
    );
    let opts = doctor::Options {
        pings: args.pings,
        latency_timer_ms,
        torque_checks: !args.no_torque,
    };
    let (report, _) = doctor::examine(Bus::new(t, cal.protocol), &cal, &opts)?;
    findings.extend(report.findings.iter().cloned());
    for f in &findings {
        let tag = match f.severity {
            Severity::Ok => "ok     ",
            Severity::Warning => "WARNING",
            Severity::Problem => "PROBLEM",
        };
        println!("{tag}  {:<13} {}", f.topic, f.what);
        if !f.fix.is_empty() {
            println!("         {:<13} fix: {}", "", f.fix);
        }
    }
    let problems = findings
        .iter()
        .filter(|f| f.severity == Severity::Problem)
        .count();
    let warnings = findings
        .iter()
        .filter(|f| f.severity == Severity::Warning)
        .count();
    println!(
        "{problems} problem(s), {warnings} warning(s); loop rate {:.0} Hz; took {:.2} s",
        report.loop_rate_hz,
        t0.elapsed().as_secs_f64()
    );
    if problems > 0 {
        bail!(
            "{problems} problem(s) found; fix them as shown above and run `arm-cli doctor` again"
        );
    }
    Ok(())
}

/// `arm-cli clear-alarms`.
#[derive(clap::Args, Debug)]
pub struct RecoverArgs {
    /// The arm.
    #[command(flatten)]
    pub arm: ArmArgs,
}

/// Run `arm-cli clear-alarms`: clear latched overload/overheating alarms (AX-12A: torque on
/// again; X-series: reboot). The arm is left with torque off.
///
/// # Errors
/// The arm cannot be reached.
pub fn recover(args: &RecoverArgs) -> Result<()> {
    let cal = args.arm.profile.calibration()?;
    let (t, name, _) = open(&args.arm, &cal, &mut Vec::new())?;
    let mut bus = Bus::new(t, cal.protocol);
    let done = arm_hw::health::recover(&mut bus, &cal).with_context(|| {
        format!("cannot reach every servo on {name}; `arm-cli doctor` tells why")
    })?;
    if done.is_empty() {
        println!("no servo had a latched alarm; the torque is off");
    }
    for d in &done {
        println!("{d}");
    }
    let stuck = done.iter().filter(|d| d.still.is_some()).count();
    if stuck > 0 {
        bail!("{stuck} servo(s) still report an alarm (read again after clearing); see above");
    }
    Ok(())
}
