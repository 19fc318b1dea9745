//! `arm-cli scan`, `arm-cli sim serve` and `arm-cli calibrate joints`: the servo bus from
//! the command line.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use arm_core::Joints;
use arm_hw::Transport;
use arm_hw::arm::{Arm, Calibration};
use arm_hw::bus::Bus;
use arm_hw::calibrate;
use arm_hw::protocol::Protocol;
#[cfg(unix)]
use arm_hw::sim::pty::{PtyServer, ServeEvent};
use arm_hw::sim::{Faults, Motion, Mount, ServoBus, SimTransport};

pub use crate::tasks::target::SimHabits;
use arm_hw::tables::Model;
use arm_hw::transport::SerialTransport;

/// A protocol on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProtocolArg {
    /// Protocol 1.0 (AX-12A).
    #[value(name = "1")]
    V1,
    /// Protocol 2.0 (X-series).
    #[value(name = "2")]
    V2,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Protocol {
        match p {
            ProtocolArg::V1 => Protocol::V1,
            ProtocolArg::V2 => Protocol::V2,
        }
    }
}

/// Protocols a scan tries.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanProtocols {
    /// Protocol 1.0 only.
    #[value(name = "1")]
    V1,
    /// Protocol 2.0 only.
    #[value(name = "2")]
    V2,
    /// Both.
    Both,
}

/// `arm-cli scan`: find the servos on a bus.
#[derive(clap::Args, Debug)]
pub struct ScanArgs {
    /// Serial port of the bus adapter (e.g. /dev/ttyUSB0, /dev/pts/3 from `sim serve`).
    #[arg(long, conflicts_with = "sim")]
    pub port: Option<String>,
    /// Scan the simulated course arm in-process instead (its protocol: 1 or 2).
    #[arg(long, value_enum)]
    pub sim: Option<ProtocolArg>,
    /// Protocols to try.
    #[arg(long, value_enum, default_value = "both")]
    pub protocol: ScanProtocols,
    /// Baud rates to try, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1000000")]
    pub baud: Vec<u32>,
    /// Highest ID to try (0..=252).
    #[arg(long, default_value_t = 252, value_parser = clap::value_parser!(u8).range(0..=252))]
    pub max_id: u8,
}

/// `arm-cli sim`: the simulated servo bus.
#[derive(clap::Args, Debug)]
pub struct SimArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: SimCommand,
}

/// Subcommands of `arm-cli sim`.
#[derive(clap::Subcommand, Debug)]
pub enum SimCommand {
    /// Serve the simulated arm on a pseudo-terminal; prints its path; Ctrl-C stops. While it
    /// serves, a line `plug K` on standard input plugs in only servo K (1-based, in bus
    /// order) and `plug all` every servo, as a person swaps cables during `arm-cli setup`;
    /// each is acknowledged on standard error (`plugged K`, `plugged all`).
    Serve(ServeArgs),
}

/// Fault injection options shared by the simulator commands.
#[derive(clap::Args, Debug, Clone)]
pub struct FaultArgs {
    /// Probability that a byte is lost.
    #[arg(long, default_value_t = 0.0)]
    pub drop_bytes: f64,
    /// Probability that a byte gets a bit flipped.
    #[arg(long, default_value_t = 0.0)]
    pub flip_bits: f64,
    /// Probability that a reply is 5 ms late.
    #[arg(long, default_value_t = 0.0)]
    pub late_replies: f64,
    /// Probability that a reply is not sent.
    #[arg(long, default_value_t = 0.0)]
    pub missing_replies: f64,
    /// Probability per status packet of an overload alarm.
    #[arg(long, default_value_t = 0.0)]
    pub overload: f64,
    /// Seed of the fault generator.
    #[arg(long, default_value_t = 34753)]
    pub seed: u64,
}

impl FaultArgs {
    fn faults(&self) -> Result<Faults> {
        for (name, p) in [
            ("--drop-bytes", self.drop_bytes),
            ("--flip-bits", self.flip_bits),
            ("--late-replies", self.late_replies),
            ("--missing-replies", self.missing_replies),
            ("--overload", self.overload),
        ] {
            if !(0.0..=1.0).contains(&p) {
                bail!("{name} is a probability: give a value in 0..=1, not {p}");
            }
        }
        Ok(Faults {
            drop_byte: self.drop_bytes,
            flip_bit: self.flip_bits,
            late_reply: self.late_replies,
            missing_reply: self.missing_replies,
            overload: self.overload,
            seed: self.seed,
            ..Faults::default()
        })
    }
}

/// `arm-cli sim serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// 1: four AX-12A (the course arm); 2: four XL430-W250. IDs 1-4 at 1 Mbps.
    #[arg(long, value_enum, default_value = "1")]
    pub protocol: ProtocolArg,
    /// Mount the servos off-centre and some reversed (to exercise calibration).
    #[arg(long)]
    pub mis_mounted: bool,
    /// Fault injection.
    #[command(flatten)]
    pub faults: FaultArgs,
    /// The real servos' habits.
    #[command(flatten)]
    pub habits: HabitArgs,
    /// Live views of the simulated arm.
    #[command(flatten)]
    pub live: crate::cmd::live::LiveArgs,
}

/// How an AX-12A moves in the simulator.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MotionArg {
    /// A stiff proportional loop, close to a perfect servo.
    #[default]
    Ideal,
    /// As the e-manual describes it: compliance margin, slope and punch, speed from a DC
    /// motor's torque and the supply voltage, Moving Speed 0 = full speed.
    Manual,
}

/// The real servos' habits, as options of the simulated bus.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct HabitArgs {
    /// Servos as they leave the factory instead of the set-up arm: N of them, every one
    /// ID 1 at its default baud rate (AX-12A 1 Mbps, XL430-W250 57600), on a bench.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=16))]
    pub factory_fresh: Option<u8>,
    /// Only servo K (1-based, in bus order) plugged in, as for `arm-cli setup`.
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u8).range(1..=16))]
    pub plug: Option<u8>,
    /// The USB adapter's latency timer, ms: replies wait for its next tick (16 is an FTDI
    /// adapter's default, 1 the usual fix; default 0 = none).
    #[arg(long, value_name = "MS")]
    pub latency_timer_ms: Option<f64>,
    /// How the AX-12A moves (ideal by default).
    #[arg(long, value_enum)]
    pub motion: Option<MotionArg>,
    /// Supply voltage, V (default 12).
    #[arg(long, value_name = "V")]
    pub supply_v: Option<f64>,
    /// Source resistance of the supply and its cable, ohm: the voltage at the servos sags
    /// by it times the current they draw (default 0).
    #[arg(long, value_name = "OHMS")]
    pub supply_ohms: Option<f64>,
    /// A heating fault on servo ID: it warms by --heat-rate deg C per second until it
    /// overheats.
    #[arg(long, value_name = "ID")]
    pub heat_servo: Option<u8>,
    /// Warming of --heat-servo, deg C per second.
    #[arg(long, default_value_t = 1.0)]
    pub heat_rate: f64,
    /// Every habit at the real servo's and adapter's default: manual AX-12A motion, a 16 ms
    /// latency timer and a 0.3 ohm supply (each unless given on its own).
    #[arg(long)]
    pub realistic: bool,
}

/// An FTDI adapter's latency timer out of the box, ms.
pub const FTDI_DEFAULT_LATENCY_TIMER_MS: f64 = 16.0;

impl HabitArgs {
    /// The habits these options name (`--realistic` fills in what is not given).
    #[must_use]
    pub fn habits(&self) -> SimHabits {
        let realistic = self.realistic;
        SimHabits {
            factory_fresh: self.factory_fresh,
            plug: self.plug,
            latency_timer_ms: self.latency_timer(),
            motion: match self.motion.unwrap_or(if realistic {
                MotionArg::Manual
            } else {
                MotionArg::Ideal
            }) {
                MotionArg::Ideal => Motion::Ideal,
                MotionArg::Manual => Motion::Manual,
            },
            supply_v: self.supply_v.unwrap_or(12.0),
            supply_ohms: self
                .supply_ohms
                .unwrap_or(if realistic { 0.3 } else { 0.0 }),
            heat: self.heat_servo.map(|id| (id, self.heat_rate)),
        }
    }

    /// The latency timer to simulate, ms.
    #[must_use]
    pub fn latency_timer(&self) -> f64 {
        self.latency_timer_ms.unwrap_or(if self.realistic {
            FTDI_DEFAULT_LATENCY_TIMER_MS
        } else {
            0.0
        })
    }

    /// As [`SimHabits::bus`].
    ///
    /// # Errors
    /// As [`SimHabits::bus`].
    pub fn bus(&self, protocol: Protocol, arm: ServoBus) -> Result<ServoBus> {
        self.habits().bus(protocol, arm)
    }

    /// As [`SimHabits::transport`].
    ///
    /// # Errors
    /// As [`SimHabits::bus`].
    pub fn transport(&self, protocol: Protocol, arm: ServoBus, baud: u32) -> Result<SimTransport> {
        self.habits().transport(protocol, arm, baud)
    }
}

/// `arm-cli calibrate`: measure the arm.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// What to calibrate.
    #[command(subcommand)]
    pub command: CalibrateCommand,
}

/// Subcommands of `arm-cli calibrate`.
#[derive(clap::Subcommand, Debug)]
pub enum CalibrateCommand {
    /// Joint centres, directions and limits, by moving the arm by hand to marked poses.
    Joints(JointsArgs),
    /// Check the calibration: move each joint a few degrees and confirm its direction,
    /// then the zero pose (in the simulator: against the true joint angles).
    Check(CheckArgs),
}

/// The arm `calibrate` works on.
#[derive(clap::Args, Debug)]
pub struct CalibrateOn {
    /// Serial port of the arm.
    #[arg(long, conflicts_with = "sim")]
    pub port: Option<String>,
    /// The simulated arm in-process: the tool moves it "by hand" itself, and `check` is
    /// verified against its true joint angles.
    #[arg(long)]
    pub sim: bool,
    /// With --sim: the arm is mis-mounted (as `sim serve --mis-mounted`); `joints` must find
    /// its offsets.
    #[arg(long, requires = "sim")]
    pub mis_mounted: bool,
}

/// `arm-cli calibrate check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// The arm: its port, or the simulated one.
    #[command(flatten)]
    pub on: CalibrateOn,
    /// With --sim: flip this joint's direction in the calibration (a wrong calibration).
    #[arg(long, requires = "sim", value_parser = clap::value_parser!(u8).range(1..=4))]
    pub flip_joint: Option<u8>,
    /// The arm to check: a profile, a calibration file, or the protocol of the course arm.
    #[command(flatten)]
    pub profile: crate::cmd::args::ProfileArgs,
    /// How far each joint moves, deg.
    #[arg(long, default_value_t = 8.0)]
    pub degrees: f64,
}

/// `arm-cli calibrate joints`.
#[derive(clap::Args, Debug)]
pub struct JointsArgs {
    /// The arm: its port, or the simulated one.
    #[command(flatten)]
    pub on: CalibrateOn,
    /// Protocol (when no --calibration file is given).
    #[arg(long, value_enum, default_value = "1")]
    pub protocol: ProtocolArg,
    /// Baud rate (when no --calibration file is given).
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// Start from this calibration (IDs, models, speed limits) instead of the default.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Where to write the result.
    #[arg(long, default_value = "arm-calibration.toml")]
    pub out: PathBuf,
    /// Skip the sweep that measures the joint limits (keep the current limits).
    #[arg(long)]
    pub no_sweep: bool,
}

/// Run `arm-cli scan`.
///
/// # Errors
/// The port cannot be opened; neither --port nor --sim given.
pub fn scan(args: &ScanArgs) -> Result<()> {
    let protocols: &[Protocol] = match args.protocol {
        ScanProtocols::V1 => &[Protocol::V1],
        ScanProtocols::V2 => &[Protocol::V2],
        ScanProtocols::Both => &[Protocol::V1, Protocol::V2],
    };
    let transport: Box<dyn Transport> = match (&args.port, args.sim) {
        (Some(path), _) => {
            let first = args.baud.first().copied().unwrap_or(1_000_000);
            let t = SerialTransport::open(path, first)?;
            for w in t.warnings() {
                eprintln!("warning: {w}");
            }
            Box::new(t)
        }
        (None, Some(p)) => Box::new(SimTransport::course_arm(p.into())),
        (None, None) => bail!(
            "say where to scan: --port DEV (e.g. /dev/ttyUSB0), or --sim 1 / --sim 2 for the simulated arm"
        ),
    };
    let (found, _) = arm_hw::bus::scan_all(transport, &args.baud, protocols, 0..=args.max_id)?;
    for f in &found {
        let model = f
            .model
            .map_or_else(|| "unknown model".to_owned(), |m| m.name().to_owned());
        println!(
            "{}  {:>7} bps  ID {:>3}  {model} (model number {})",
            f.protocol, f.baud, f.id, f.model_number
        );
    }
    if found.is_empty() {
        bail!(
            "no servo answered; check power (12 V), the cable, the baud rate (--baud 57600,1000000) and the protocol"
        );
    }
    Ok(())
}

/// The fixed mis-mount of `--mis-mounted`: centres off by some ticks, joints 2 and 3 reversed.
#[must_use]
pub fn mis_mount(model: Model) -> Mount {
    let c = f64::from(model.centre_ticks());
    let k = f64::from(model.position_range_ticks().1 + 1) / 1024.0;
    Mount {
        centre_ticks: [c + 31.0 * k, c - 17.0 * k, c + 44.0 * k, c - 9.0 * k],
        directions: [1.0, -1.0, -1.0, 1.0],
        ..Mount::course(model)
    }
}

fn model_of(p: Protocol) -> Model {
    match p {
        Protocol::V1 => Model::Ax12a,
        Protocol::V2 => Model::Xl430W250,
    }
}

/// Run `arm-cli sim ...`.
///
/// # Errors
/// The pseudo-terminal cannot be created; bad options.
pub fn sim(args: &SimArgs) -> Result<()> {
    match &args.command {
        SimCommand::Serve(a) => serve(a),
    }
}

#[cfg(not(unix))]
fn serve(_args: &ServeArgs) -> Result<()> {
    anyhow::bail!(
        "sim serve needs a pseudo-terminal, which this system lacks (Linux and macOS have one); \
         use --sim 1 / --sim 2 for the in-process simulated arm instead"
    )
}

#[cfg(unix)]
fn serve(args: &ServeArgs) -> Result<()> {
    let protocol: Protocol = args.protocol.into();
    let model = model_of(protocol);
    let arm = if args.mis_mounted {
        ServoBus::arm(protocol, mis_mount(model))
    } else {
        ServoBus::course_arm(protocol)
    };
    let mut bus = args.habits.bus(protocol, arm)?;
    bus.set_faults(args.faults.faults()?);
    let what = match args.habits.factory_fresh {
        Some(n) => format!(
            "{n} factory-fresh {model} (Protocol {}.0, all ID 1 at {} bps)",
            protocol.number(),
            model.baud_bps(model.roles().baud_rate.default)
        ),
        None => format!(
            "four {model} (Protocol {}.0, IDs 1-4, 1000000 bps)",
            protocol.number()
        ),
    };
    let mut server = PtyServer::open(bus)?;
    server.set_latency_timer_ms(args.habits.latency_timer());
    println!("{}", server.path());
    std::io::stdout().flush()?;
    eprintln!("serving {what} on {}; Ctrl-C stops", server.path());
    // The process's one Ctrl-C handler (so that nothing lingers after Ctrl-C).
    let stop = crate::tasks::run_circle::interrupt_flag();
    let mut watch = crate::cmd::live::bus_watcher(&args.live)?;
    let plugs = plug_commands();
    let stats = server.run_watched(
        &stop,
        |e| {
        if e == ServeEvent::UnstuffedPacket {
            eprintln!(
                "warning: a client sent a Protocol 2.0 packet without byte stuffing (ROBOTIS's Python SDK 4.1.0 does this); accepted, but data containing FF FF FD may be misread by real servos"
            );
            }
        },
        |bus| {
            while let Ok(line) = plugs.try_recv() {
                plug(bus, &line);
            }
            if let Some(w) = watch.as_mut() {
                w(bus);
            }
        },
    )?;
    eprintln!(
        "stopped: {} packets, {} replies, {} corrupt, {} unstuffed",
        stats.packets, stats.replies, stats.corrupt_packets, stats.unstuffed_packets
    );
    Ok(())
}

/// Lines of standard input, read on a thread (the serving loop must not block on them).
#[cfg(unix)]
fn plug_commands() -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// Carry out one `plug K` / `plug all` line of `sim serve`'s standard input.
#[cfg(unix)]
fn plug(bus: &mut ServoBus, line: &str) {
    let n = bus.servos().len();
    let mut words = line.split_whitespace();
    match (words.next(), words.next(), words.next()) {
        (None, ..) => {}
        (Some("plug"), Some("all"), None) => {
            bus.plug_only(None);
            eprintln!("plugged all");
        }
        (Some("plug"), Some(k), None) => match k.parse::<usize>() {
            Ok(k) if (1..=n).contains(&k) => {
                bus.plug_only(Some(k - 1));
                eprintln!("plugged {k}");
            }
            _ => eprintln!("warning: `plug {k}`: give a servo 1..={n} or `all`"),
        },
        _ => eprintln!("warning: {line:?}: the commands are `plug K` (1..={n}) and `plug all`"),
    }
}

/// Run `arm-cli calibrate ...`.
///
/// # Errors
/// The arm cannot be reached; the poses do not make sense; the file cannot be written.
pub fn calibrate(args: &CalibrateArgs) -> Result<()> {
    match &args.command {
        CalibrateCommand::Joints(a) => calibrate_joints(a),
        CalibrateCommand::Check(a) => calibrate_check(a),
    }
}

/// Ask the user to do something and press Enter; `command` names the command for the
/// error when standard input is closed.
///
/// # Errors
/// Standard input is closed.
pub fn wait_enter(command: &str, prompt: &str) -> Result<()> {
    eprint!("{prompt} Press Enter when ready. ");
    std::io::stderr().flush()?;
    let mut line = String::new();
    let n = std::io::stdin().lock().read_line(&mut line)?;
    if n == 0 {
        bail!("standard input closed: run `arm-cli {command}` in a terminal (or use --sim)");
    }
    Ok(())
}

fn calibrate_joints(args: &JointsArgs) -> Result<()> {
    let base = match &args.calibration {
        Some(p) => Calibration::load(p)?,
        None => {
            let mut c = Calibration::course(args.protocol.into());
            c.baud = args.baud;
            c
        }
    };
    let cal = if args.on.sim {
        calibrate_simulated(args, &base)?
    } else {
        calibrate_on_port(args, &base)?
    };
    println!("joint  id  centre_ticks  q_centre  direction  min      max");
    for (j, c) in cal.joints.iter().enumerate() {
        println!(
            "{:>5}  {:>2}  {:>12.1}  {:>8.4}  {:>9}  {:>7.4}  {:>7.4}",
            j + 1,
            c.id,
            c.centre_ticks,
            c.q_centre,
            c.direction,
            c.min,
            c.max
        );
    }
    cal.save(&args.out)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Widen each joint's raw range `lo..=hi` to take in the reading `r`.
fn widen(lo: &mut [i32; 4], hi: &mut [i32; 4], r: &[i32; 4]) {
    for j in 0..4 {
        lo[j] = lo[j].min(r[j]);
        hi[j] = hi[j].max(r[j]);
    }
}

/// The simulated course arm driven with `cal`, its servos mounted as the course's (or
/// mis-mounted, to be found by calibration).
fn simulated_arm(cal: &Calibration, mis_mounted: bool) -> Result<Arm<SimTransport>> {
    let model = cal.joints[0].model;
    let mount = if mis_mounted {
        mis_mount(model)
    } else {
        Mount::course(model)
    };
    let sim = ServoBus::arm(cal.protocol, mount);
    Ok(Arm::new(
        Bus::new(SimTransport::new(sim, cal.baud), cal.protocol),
        cal.clone(),
    )?)
}

/// Calibration on the simulated arm (mis-mounted with `--mis-mounted`): the poses and the
/// sweep are made by moving the simulated servos by hand.
fn calibrate_simulated(args: &JointsArgs, base: &Calibration) -> Result<Calibration> {
    let mut arm = simulated_arm(base, args.on.mis_mounted)?;
    arm.torque_off()?;
    let mut readings = [[0i32; 4]; 2];
    for (k, p) in calibrate::poses().iter().enumerate() {
        eprintln!(
            "pose {}: {} (simulated: moved by hand)",
            p.name, p.instruction
        );
        arm.sim().move_by_hand(&p.q);
        readings[k] = arm.raw_positions()?;
        eprintln!("  servo readings {:?}", readings[k]);
    }
    let sweep = if args.no_sweep {
        None
    } else {
        let lo = Joints::from_fn(|j, _| base.joints[j].min);
        let hi = Joints::from_fn(|j, _| base.joints[j].max);
        let (mut a, mut b) = ([i32::MAX; 4], [i32::MIN; 4]);
        for q in [lo, hi] {
            arm.sim().move_by_hand(&q);
            widen(&mut a, &mut b, &arm.raw_positions()?);
        }
        eprintln!("sweep (simulated): joints moved through their default limits");
        Some((a, b))
    };
    Ok(calibrate::solve(base, &readings, sweep)?)
}

/// Calibration of the arm on the port: the user moves it by hand to the poses and through
/// the sweep, with a live table of the angles.
fn calibrate_on_port(args: &JointsArgs, base: &Calibration) -> Result<Calibration> {
    let Some(port) = args.on.port.as_deref().or(base.port.as_deref()) else {
        bail!(
            "say where the arm is: --port DEV (e.g. /dev/ttyUSB0), or --sim for the simulated arm"
        );
    };
    let t = SerialTransport::open(port, base.baud)?;
    for w in t.warnings() {
        eprintln!("warning: {w}");
    }
    let mut arm = Arm::new(Bus::new(t, base.protocol), base.clone())?;
    arm.torque_off()?;
    eprintln!("torque is off: the arm can be moved by hand (hold it, it will not hold itself).");
    let poses = calibrate::poses();
    let mut readings = [[0i32; 4]; 2];
    for (k, p) in poses.iter().enumerate() {
        wait_enter(
            "calibrate joints",
            &format!("Pose {} of {}: {}", k + 1, poses.len(), p.instruction),
        )?;
        readings[k] = arm.raw_positions()?;
        eprintln!("  servo readings {:?}", readings[k]);
    }
    let sweep = if args.no_sweep {
        None
    } else {
        // The angles of the live table come from the poses' centres and directions.
        let posed = calibrate::solve(base, &readings, None)?;
        Some(live_sweep(&mut arm, &posed))
    };
    let mut cal = calibrate::solve(base, &readings, sweep)?;
    cal.port = Some(port.to_owned());
    Ok(cal)
}

/// The sweep by hand: the raw range of each joint until the user presses Enter, with a live
/// table of the angles (from `posed`).
fn live_sweep<T: Transport>(arm: &mut Arm<T>, posed: &Calibration) -> ([i32; 4], [i32; 4]) {
    eprintln!(
        "Now move each joint slowly through its whole safe range (clear of the table and the arm itself). Press Enter when done."
    );
    let done = Arc::new(AtomicBool::new(false));
    let d = done.clone();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::stdin().lock().read_line(&mut line);
        d.store(true, Ordering::Relaxed);
    });
    let (mut a, mut b) = ([i32::MAX; 4], [i32::MIN; 4]);
    let mut shown = std::time::Instant::now();
    while !done.load(Ordering::Relaxed) {
        if let Ok(r) = arm.raw_positions() {
            widen(&mut a, &mut b, &r);
            if shown.elapsed() > Duration::from_millis(100) {
                shown = std::time::Instant::now();
                eprint!("\r{}", sweep_row(posed, &r, &a, &b));
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!();
    (a, b)
}

/// One line of the sweep's live table: each joint's angle now, and the least and most
/// reached, deg.
#[must_use]
pub fn sweep_row(cal: &Calibration, now: &[i32; 4], lo: &[i32; 4], hi: &[i32; 4]) -> String {
    let deg = |j: usize, t: i32| cal.angle(j, f64::from(t)).to_degrees();
    (0..4)
        .map(|j| {
            let (x, y) = (deg(j, lo[j]), deg(j, hi[j]));
            format!(
                "j{} {:>7.1} [{:>6.1}, {:>6.1}]",
                j + 1,
                deg(j, now[j]),
                x.min(y),
                x.max(y)
            )
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

fn ask_yes(prompt: &str) -> Result<bool> {
    crate::cmd::args::ask(prompt, "run `calibrate check` in a terminal (or use --sim)")
}

fn check_calibration(args: &CheckArgs) -> Result<Calibration> {
    let mut cal = args.profile.calibration()?;
    if let Some(j) = args.flip_joint {
        let c = &mut cal.joints[usize::from(j) - 1];
        c.direction = -c.direction;
    }
    if !(args.degrees.is_finite() && (1.0..=30.0).contains(&args.degrees)) {
        bail!("--degrees must be 1..=30");
    }
    Ok(cal)
}

fn calibrate_check(args: &CheckArgs) -> Result<()> {
    let cal = check_calibration(args)?;
    let delta = args.degrees.to_radians();
    let home = Joints::new(0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0);
    let mut wrong = Vec::new();
    if args.on.sim {
        let mut arm = simulated_arm(&cal, args.on.mis_mounted)?;
        arm.torque_on()?;
        for j in 0..4 {
            let before = arm.sim().joint_angles().context("the simulated arm")?;
            let mut truth = 0.0;
            let n = calibrate::nudge(&mut arm, j, delta, |a, _| {
                truth = a.sim().joint_angles().map_or(0.0, |q| q[j] - before[j]);
            })?;
            let ok = truth.signum() == n.commanded.signum();
            println!(
                "joint {}: commanded {:+.1} deg, the arm turned {:+.1} deg: {}",
                j + 1,
                n.commanded.to_degrees(),
                truth.to_degrees(),
                if ok {
                    "direction right"
                } else {
                    "DIRECTION WRONG"
                }
            );
            if !ok {
                wrong.push(format!("joint {}: the direction is wrong", j + 1));
            }
        }
        arm.move_to(&home, 1.5, None).map_err(|e| e.error)?;
        arm.wait(0.5)?;
        let q = arm.sim().joint_angles().context("the simulated arm")?;
        for j in 0..4 {
            let off = (q[j] - home[j]).to_degrees();
            if off.abs() > 3.0 {
                wrong.push(format!("joint {}: the zero is off by {off:+.1} deg", j + 1));
            }
        }
        arm.torque_off()?;
    } else {
        let Some(port) = crate::cmd::ports::resolve(args.on.port.as_deref(), &cal)? else {
            bail!("say where the arm is: --port DEV (or `auto`, or set ARM_PORT), or --sim");
        };
        let mut arm = Arm::open(&cal, Some(&port))?;
        eprintln!(
            "The arm will move each joint by {:.0} deg and back: keep clear.",
            args.degrees
        );
        arm.torque_on()?;
        for j in 0..4 {
            let mut answer = Ok(true);
            calibrate::nudge(&mut arm, j, delta, |_, n| {
                let sense = if n.commanded > 0.0 {
                    ""
                } else {
                    "the opposite of: "
                };
                answer = ask_yes(&format!(
                    "joint {} turned by {:.0} deg: did it turn as {sense}{}?",
                    j + 1,
                    n.commanded.abs().to_degrees(),
                    calibrate::positive_direction(j)
                ));
            })?;
            if !answer? {
                wrong.push(format!("joint {}: the direction is wrong", j + 1));
            }
        }
        arm.move_to(&home, 3.0, None).map_err(|e| e.error)?;
        if !ask_yes(
            "Is the arm straight up now (every link vertical, the stylus pointing up, facing forward)?",
        )? {
            wrong.push("the zero pose is off".to_owned());
        }
        arm.torque_off()?;
    }
    if !wrong.is_empty() {
        bail!(
            "the calibration is wrong: {}; redo `arm-cli calibrate joints` (or flip `direction` of that joint in the profile) and check again",
            wrong.join("; ")
        );
    }
    println!("calibration checked: every direction and the zero pose are right");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_habits_are_the_ideal_course_arm() {
        let h = HabitArgs::default();
        let bus = h
            .bus(Protocol::V1, ServoBus::course_arm(Protocol::V1))
            .unwrap();
        assert_eq!(bus.supply().volts, 12.0);
        assert_eq!(bus.supply().ohms, 0.0);
        assert_eq!(h.latency_timer(), 0.0);
        assert!(bus.servos().iter().all(|s| s.motion() == Motion::Ideal));
        let r = HabitArgs {
            realistic: true,
            ..HabitArgs::default()
        };
        assert_eq!(r.latency_timer(), FTDI_DEFAULT_LATENCY_TIMER_MS);
        let bus = r
            .bus(Protocol::V1, ServoBus::course_arm(Protocol::V1))
            .unwrap();
        assert!(bus.servos().iter().all(|s| s.motion() == Motion::Manual));
        assert!(bus.supply().ohms > 0.0);
    }
}
