//! `arm-cli`: the command line of the arm toolkit. Parsing only; the work lives in the
//! `arm` library (`src/cmd/*`).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Plan, simulate, drive and check the 4-joint DTU 34753 robot arm.
#[derive(Parser, Debug)]
#[command(name = "arm-cli", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// After a run with --live, keep serving the page this many seconds (0: exit at once)
    /// [default: until Ctrl-C].
    #[arg(long, global = true, value_name = "S")]
    linger: Option<f64>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Problems 3-10 on the circle: configurations, tip errors, conditioning, torques.
    Circle(arm::cmd::circle::CircleArgs),
    /// Forward kinematics of one configuration.
    Fk(arm::cmd::kin::FkArgs),
    /// Inverse kinematics of a tip position and stylus pitch (every branch).
    Ik(arm::cmd::kin::IkArgs),
    /// Geometric Jacobian (stylus or camera) at one configuration.
    Jacobian(arm::cmd::kin::JacobianArgs),
    /// Show the effective arm model or check a model file (TOML).
    Model(arm::cmd::model::ModelArgs),
    /// Print a task's settings as a TOML file to start from (`task show circle > circle.toml`).
    Task(arm::cmd::task::TaskArgs),
    /// Write the arm model as URDF (joints, limits, inertials, stylus tip and camera frames).
    Urdf(arm::cmd::urdf::UrdfArgs),
    /// Move the stylus tip to X Y Z (mm) with a pitch (rad), through IK and a quintic.
    Move(arm::cmd::motion::MoveArgs),
    /// Move the arm to its home pose (every servo at its centre).
    Home(arm::cmd::motion::HomeArgs),
    /// Teach by hand: the torque off, the arm moved by hand (simulated: a scripted hand),
    /// its joints recorded in episodes.
    Teach(arm::cmd::teach::TeachArgs),
    /// Replay a taught episode (or any recording's path): smoothed, checked, followed.
    Replay(arm::cmd::teach::ReplayArgs),
    /// Leader and follower: one arm moved by hand (torque off), the other follows it
    /// within its limits; latency and tracking measured.
    Follow(arm::cmd::follow::FollowArgs),
    /// Problem 11b: find the red candies with the camera and touch each (simulated arm).
    #[cfg(feature = "vision")]
    Probe(arm::cmd::probe::ProbeArgs),
    /// Follow a line drawn on the table with the stylus (camera, simulated arm).
    #[cfg(feature = "vision")]
    Trace(arm::cmd::trace::TraceArgs),
    /// Find the circles drawn on the table and touch each centre (camera, simulated arm).
    #[cfg(feature = "vision")]
    Rings(arm::cmd::rings::RingsArgs),
    /// Write the assignment's answers (problems 1-10, 11b) as Markdown with figures.
    #[cfg(feature = "vision")]
    Report(arm::cmd::report::ReportArgs),
    /// Find the red candies in a photo (and, with --q, where they lie on the table).
    #[cfg(feature = "vision")]
    Detect(arm::cmd::detect::DetectArgs),
    /// Find the servos on a bus (port or simulated), over baud rates and both protocols.
    Scan(arm::cmd::hw::ScanArgs),
    /// The simulated servo bus (`sim serve`: on a pseudo-terminal for any Dynamixel client).
    Sim(arm::cmd::hw::SimArgs),
    /// Measure the arm's calibration (`calibrate joints`).
    Calibrate(arm::cmd::hw::CalibrateArgs),
    /// Rewrite a recording whose writer was killed as a complete MCAP file.
    ///
    /// Exit status: 0 when everything was kept (a complete file, or a killed run's file up to
    /// its unfinished last chunk); 3 when damage lost more (damaged records left out, or the
    /// reading stopped at damage before the file's end): what could be saved is written all
    /// the same; 1 when nothing was written.
    Recover(arm::cmd::recover::RecoverArgs),
    /// Set up servos one at a time (ID, baud rate, return delay, limits) from the profile.
    ///
    /// Each joint's set-up (the search, the writes, the centring move) ends within 10 s of
    /// bus time, whatever the bus does; a bus where no servo answers as one should (silent,
    /// garbage, echoes, late or partial replies) ends in an error that says so.
    Setup(arm::cmd::setup::SetupArgs),
    /// Why does my arm not work: every check of the bus and the servos, with fixes.
    Doctor(arm::cmd::doctor::DoctorArgs),
    /// Clear latched servo alarms (AX-12A: torque on again; X-series: reboot).
    ClearAlarms(arm::cmd::doctor::RecoverArgs),
    /// The serial adapters, which has the arm, the latency timer, a udev rule.
    Ports(arm::cmd::ports::PortsArgs),
    /// The named arm profiles (list, or --new NAME).
    Arms(arm::cmd::arms::ArmsArgs),
    /// Play a recording (MCAP) in the live page: play, pause, seek, speed.
    View(arm::cmd::live::ViewArgs),
    /// Export recordings (`export lerobot`: a LeRobotDataset v3.0 for policy training).
    #[cfg(feature = "lerobot")]
    Export(arm::cmd::export::ExportArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let linger = cli.linger;
    let result = match cli.command {
        Command::Scan(a) => arm::cmd::hw::scan(&a),
        Command::Sim(a) => arm::cmd::hw::sim(&a),
        Command::Calibrate(a) => arm::cmd::hw::calibrate(&a),
        Command::Recover(a) => match arm::cmd::recover::run(&a) {
            Ok(true) => return ExitCode::from(arm::cmd::recover::DAMAGED_EXIT),
            r => r.map(drop),
        },
        Command::Setup(a) => arm::cmd::setup::run(&a),
        Command::Doctor(a) => arm::cmd::doctor::run(&a),
        Command::ClearAlarms(a) => arm::cmd::doctor::recover(&a),
        Command::Ports(a) => arm::cmd::ports::run(&a),
        Command::Arms(a) => arm::cmd::arms::run(&a),
        Command::Circle(a) => arm::cmd::circle::run(&a),
        Command::Fk(a) => arm::cmd::kin::fk(&a),
        Command::Ik(a) => arm::cmd::kin::ik(&a),
        Command::Jacobian(a) => arm::cmd::kin::jacobian(&a),
        Command::Model(a) => arm::cmd::model::run(&a),
        Command::Task(a) => arm::cmd::task::run(&a),
        Command::Urdf(a) => arm::cmd::urdf::run(&a),
        Command::Move(a) => arm::cmd::motion::run_move_cmd(&a),
        Command::Home(a) => arm::cmd::motion::run_home(&a),
        Command::Teach(a) => arm::cmd::teach::run_teach(&a),
        Command::Replay(a) => arm::cmd::teach::run_replay(&a),
        #[cfg(feature = "vision")]
        Command::Probe(a) => arm::cmd::probe::run(&a),
        #[cfg(feature = "vision")]
        Command::Trace(a) => arm::cmd::trace::run(&a),
        Command::Follow(a) => arm::cmd::follow::run(&a),
        #[cfg(feature = "vision")]
        Command::Rings(a) => arm::cmd::rings::run(&a),
        #[cfg(feature = "vision")]
        Command::Report(a) => arm::cmd::report::run(&a),
        #[cfg(feature = "vision")]
        Command::Detect(a) => arm::cmd::detect::run(&a),
        Command::View(a) => arm::cmd::live::view(&a),
        #[cfg(feature = "lerobot")]
        Command::Export(a) => arm::cmd::export::run(&a),
    };
    if let Err(e) = &result {
        // Said before the page lingers, so that the failure is not hidden behind it.
        eprintln!("arm-cli: {}", arm::cmd::error_line(e));
    }
    arm::live::linger(linger);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(_) => ExitCode::FAILURE,
    }
}
